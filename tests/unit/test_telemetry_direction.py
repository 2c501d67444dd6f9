"""Data flows one way: the GCS's telemetry takes no input, the monitor sends nothing a mission could act on."""

import ast

import pytest

from tests.conftest import ROOT

# Zenoh calls that would let the monitor write into the network (or answer queries).
WRITES = {
    "put",
    "delete",
    "declare_publisher",
    "declare_queryable",
    "declare_querier",
    "declare_token",
    "reply",
    "declare_advanced_publisher",
}
# Calls that would feed the mission from the network.
READS = {"declare_subscriber", "declare_advanced_subscriber", "get"}


QUEUES = {"inbox", "control", "_q"}  # local queues (Handoff): their put() is not Zenoh's


def calls(path):
    tree = ast.parse((ROOT / path).read_text())
    return {
        node.func.attr
        for node in ast.walk(tree)
        if isinstance(node, ast.Call)
        and isinstance(node.func, ast.Attribute)
        and not (isinstance(node.func.value, ast.Attribute) and node.func.value.attr in QUEUES)
    }


@pytest.mark.parametrize("path", ["gcs/telemetry/monitor.py", "gcs/telemetry/monitor_view.py"])
def test_the_monitor_only_reads(path):
    assert calls(path) & WRITES == set()


@pytest.mark.parametrize(
    "path",
    sorted(str(p.relative_to(ROOT)) for p in (ROOT / "gcs/telemetry").glob("*.py") if not p.name.startswith("monitor"))
    + ["sim_backend/emulator_truth.py"],
)
def test_the_publishers_take_no_input(path):
    found = calls(path) & READS
    # ``get`` is also dict.get: only Zenoh's session/liveliness get would be input; none is called on them here.
    assert found <= {"get"}, found
    source = (ROOT / path).read_text()
    assert "session.get(" not in source and "liveliness().get(" not in source
