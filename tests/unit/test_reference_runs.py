"""Stored reference runs: short closed-loop runs of this tree against those in tests/data/reference_runs.npz.

Each case is a config shortened to 3 s: on the full plant Exp. 2, Exp. 3's adaptive run (with the
contact estimator) and Exp. 4 (its mass step moved into the window); Exp. 3 on the box plant. A fresh
run must match the stored columns within ``RTOL`` (1e-9 relative, with a floor below), every text
column, event text and status exactly. An algebraically equal refactor moves results by round-off
only, far inside that; a change of behaviour moves them by much more.

When behaviour changes on purpose, regenerate the file in the same commit and say so there:

    python -m tests.unit.test_reference_runs --regenerate
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

import numpy as np
import pytest

from gcs.config import load_config

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests/data/reference_runs.npz"
DURATION_S = 3.0
RTOL = 1e-9
# Absolute floor, per column: RTOL times the column's largest magnitude, or times 1 in the column's
# unit (m, rad, deg, N, ...) if that is larger. A value crossing zero (a velocity, an error, a tilt)
# carries the round-off of the terms it is computed from, which are of the column's size, not of its
# own, and the closed loop amplifies round-off: a 1-ulp change of the initial box position moves the
# adaptive runs' logged values by up to 5e-10 (vehicle tilts, deg), a twelfth of this tolerance.
# Rows kept (the file stays small): every 20 ms of the full plant (logged at 100 Hz) and of the box
# plant (1 kHz). A real difference does not stay between two kept rows: it carries on to the next.
FULL_EVERY, BOX_EVERY = 2, 20

FULL_COLUMNS = (
    "t_s",
    "y_m",
    "z_m",
    "theta_rad",
    "vy_mps",
    "vz_mps",
    "omega_radps",
    "pos_err_m",
    "theta_err_deg",
    "req_0",
    "req_1",
    "req_2",
    "T1y_B_N",
    "T1z_B_N",
    "T2y_B_N",
    "T2z_B_N",
    "alloc_residual",
    "mass_hat_kg",
    "beta1_hat_kgm",
    "beta2_hat",
    "contact1_y_B_m",
    "contact1_z_B_m",
    "contact2_y_B_m",
    "contact2_z_B_m",
    "tension1_N",
    "tension2_N",
    "angle1_deg",
    "angle2_deg",
    "cone_violation1_deg",
    "cone_violation2_deg",
    "cable1_N",
    "cable2_N",
    *(f"v{j}_{q}" for j in range(1, 5) for q in ("y_m", "z_m", "phi_deg", "thrust_norm")),
)
BOX_COLUMNS = (
    "t_s",
    "y_m",
    "z_m",
    "theta_rad",
    "vy_mps",
    "vz_mps",
    "omega_radps",
    "pos_err_m",
    "theta_err_deg",
    "req_0",
    "req_1",
    "req_2",
    "T1y_B_N",
    "T1z_B_N",
    "T2y_B_N",
    "T2z_B_N",
    "alloc_residual",
    "mass_hat_kg",
    "beta1_hat_kgm",
    "beta2_hat",
    "tension1_N",
    "tension2_N",
    "angle1_deg",
    "angle2_deg",
)
TEXT_COLUMNS = ("alloc_status", "alloc_active")


def _runner(name: str):
    """``run_experiment`` / ``run_full_experiment`` wherever they live (sim_backend.experiments or gcs.experiments)."""
    for module in ("sim_backend.experiments", "gcs.experiments"):
        try:
            return getattr(importlib.import_module(module), name)
        except (ImportError, AttributeError):
            continue
    raise ImportError(f"no module provides {name}")


def _short(path: str, move_events_to_s: float | None = None, runs: int | None = None):
    cfg = load_config(ROOT / path)
    sim = cfg.sim.model_copy(update={"duration_s": DURATION_S, "metrics_window_s": [0.0, DURATION_S]})
    update = {"sim": sim, "runs": cfg.runs[:runs]}
    if move_events_to_s is not None:
        update["events"] = [e.model_copy(update={"t_s": move_events_to_s}) for e in cfg.events]
    return cfg.model_copy(update=update)


CASES = {  # name -> (runner name, config, logged columns, row stride)
    "full_exp2": ("run_full_experiment", lambda: _short("configs/full_exp2.toml"), FULL_COLUMNS, FULL_EVERY),
    "full_exp3": ("run_full_experiment", lambda: _short("configs/full_exp3.toml", runs=1), FULL_COLUMNS, FULL_EVERY),
    "full_exp4": ("run_full_experiment", lambda: _short("configs/full_exp4.toml", 1.5), FULL_COLUMNS, FULL_EVERY),
    "paper_exp3": ("run_experiment", lambda: _short("configs/paper_exp3.toml"), BOX_COLUMNS, BOX_EVERY),
}


def run_case(case: str) -> dict[str, np.ndarray]:
    """The case's stored arrays, freshly computed: ``run/column``, ``run/event_t_s``, ``run/event_text``."""
    runner, make_cfg, columns, every = CASES[case]
    out = {}
    for log, _ in _runner(runner)(make_cfg()):
        for key in columns + TEXT_COLUMNS:
            values = log.columns[key][::every]
            out[f"{log.name}/{key}"] = values.astype(str) if key in TEXT_COLUMNS else values.astype(float)
        out[f"{log.name}/event_t_s"] = np.array([t for t, _ in log.events], dtype=float)
        out[f"{log.name}/event_text"] = np.array([text for _, text in log.events], dtype=str)
    return out


def regenerate() -> None:
    arrays = {f"{case}/{key}": v for case in CASES for key, v in run_case(case).items()}
    DATA.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(DATA, **arrays)


def mismatches(got: np.ndarray, want: np.ndarray, rtol: float = RTOL) -> str | None:
    """None when ``got`` matches ``want`` (numbers within rtol and the column's floor, NaN where NaN,
    text exactly); else what differs."""
    if got.shape != want.shape:
        return f"shape {got.shape} != {want.shape}"
    if want.dtype.kind == "U":
        bad = np.flatnonzero(got != want)
        return f"{len(bad)} cells differ, first at row {bad[0]}: {got[bad[0]]} != {want[bad[0]]}" if len(bad) else None
    finite = np.isfinite(want)
    floor = max(float(np.max(np.abs(want[finite]), initial=0.0)), 1.0)
    ok = np.where(finite, np.abs(got - want) <= rtol * (np.abs(want) + floor), np.isnan(got) & np.isnan(want))
    ok |= got == want  # infinities
    if ok.all():
        return None
    bad = np.flatnonzero(~ok)
    worst = np.nanmax(np.abs(got - want)[finite & ~ok], initial=np.nan)
    k = bad[0]
    return f"{len(bad)} values differ, first at row {k}: {got[k]:.17g} != {want[k]:.17g}; worst |diff| {worst:.3g}"


@pytest.fixture(scope="module")
def stored():
    with np.load(DATA) as data:
        return {key: data[key] for key in data.files}


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_fresh_run_matches_the_stored_one(case, stored):
    fresh = run_case(case)
    want = {key.removeprefix(f"{case}/"): v for key, v in stored.items() if key.startswith(f"{case}/")}
    assert sorted(fresh) == sorted(want), "different runs or columns: regenerate (see the module docstring)"
    failures = {key: m for key in sorted(want) if (m := mismatches(fresh[key], want[key])) is not None}
    assert not failures, "\n".join(f"{case}/{k}: {m}" for k, m in failures.items())


def test_the_comparison_catches_a_small_real_difference(stored):
    """A relative change of 1e-7 in one logged value fails; round-off (1e-15) does not."""
    key = "full_exp2/qp/y_m"
    want = stored[key]
    assert mismatches(want * (1.0 + 1e-15), want) is None
    nudged = want.copy()
    nudged[len(nudged) // 2] *= 1.0 + 1e-7
    assert mismatches(nudged, want) is not None


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--regenerate", action="store_true", help=f"rewrite {DATA.relative_to(ROOT)} from this tree")
    if ap.parse_args().regenerate:
        regenerate()
        print(f"wrote {DATA} ({DATA.stat().st_size / 1e3:.0f} kB)")
    else:
        ap.print_help()
