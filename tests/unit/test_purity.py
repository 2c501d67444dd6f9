"""The control core and the plants import only numpy, osqp and the standard library."""

import ast
import sys

import pytest

from tests.conftest import ROOT

PURE = [
    # The whole core folder: whatever is added to it is covered.
    *sorted(str(p.relative_to(ROOT)) for p in (ROOT / "gcs/core").rglob("*.py")),
    # Every plant module but the emulator's and the HIL world's adapters (hil_sensors.py is pure), which
    # own sockets, processes and clocks, the
    # compiler adapter (numba), an accelerator like I/O: plant_kernel.py is its pure physics, and
    # experiments.py, which runs a validated config (gcs.config, gcs.build) on the plants.
    *sorted(
        str(p.relative_to(ROOT))
        for p in (ROOT / "sim_backend").glob("*.py")
        if not p.name.startswith(("emulator", "hil_")) or p.name == "hil_sensors.py"
        if p.name not in ("plant_jit.py", "experiments.py")
    ),
]
ACCELERATORS = {"sim_backend.plant_jit"}  # adapters pure code may call: same results, pure fallback
ALLOWED_THIRD_PARTY = {"numpy", "osqp"}
# scipy.sparse only as osqp's matrix format, and only in the OSQP adapter.
SCIPY_SPARSE_OK = {"gcs/core/control/allocation_osqp.py"}
FORBIDDEN_STDLIB = {"socket", "asyncio", "selectors", "subprocess", "threading", "multiprocessing", "http", "urllib"}
FIRST_PARTY = {"gcs", "sim_backend", "vehicle_bridge"}
# Allowed first-party modules inside pure code (adapters such as gcs.config/cli/report are not).
PURE_MODULES = {p.removesuffix(".py").replace("/", ".").removesuffix(".__init__") for p in PURE}


def imports(path):
    tree = ast.parse((ROOT / path).read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, node
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            yield node.module, node


@pytest.mark.parametrize("path", PURE)
def test_pure_module_imports(path):
    for name, _ in imports(path):
        top = name.split(".")[0]
        if top in FIRST_PARTY:
            assert name in PURE_MODULES | ACCELERATORS or name in {"gcs", "gcs.core.control"}, (
                f"{path} imports adapter {name}"
            )
        elif name == "scipy.sparse":
            assert path in SCIPY_SPARSE_OK, f"{path} imports scipy.sparse"
        elif top in sys.stdlib_module_names:
            assert top not in FORBIDDEN_STDLIB, f"{path} imports {name}: I/O belongs in adapters"
        else:
            assert top in ALLOWED_THIRD_PARTY, f"{path} imports {name}"


@pytest.mark.parametrize("path", PURE)
def test_pure_module_reads_no_clock(path):
    """Time comes in as an argument; perf_counter is allowed only to report solve times."""
    tree = ast.parse((ROOT / path).read_text())
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name)
            and node.value.id in ("time", "datetime")
        ):
            assert node.attr == "perf_counter", f"{path} reads the clock: {node.value.id}.{node.attr}"
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "basicConfig":
            raise AssertionError(f"{path} configures logging")


def test_pure_list_covers_the_control_package():
    assert "gcs/core/control/allocation_osqp.py" in PURE and "sim_backend/plant.py" in PURE
    assert "gcs/core/mission.py" in PURE
    assert "sim_backend/px4_model.py" in PURE and "sim_backend/emulator.py" not in PURE
