"""A waypoint path through the CLI: the plan checks refuse a path that dips below the box's rest
height between its points, overshoots out of the fence, or needs more thrust than allowed, before
anything is armed, in `simulate --plant full --mission` and `launch --lockstep` alike; a path within
its limits is flown by `simulate --plant full` from its first point."""

import json
import subprocess
import sys

import pytest

from tests.conftest import ROOT
from tests.integration.emulator_fixtures import emulator_config

pytestmark = pytest.mark.slow

CIRCLE = 'kind = "circle"\ncenter_m = [0.0, 2.5]\nradius_m = 1.0\nomega_radps = 1.0\n'
DIAMOND = "[[0.0, 2.0, 0.0], [1.0, 3.0, 0.0], [0.0, 4.2, 5.0], [-1.0, 3.0, 0.0], [0.0, 2.0, 0.0]]"
CASES = {
    # every point 0.2 m or more above the rest height (0.8 m); the path between them is not
    "below-rest": (
        'kind = "waypoints"\npoints = [[0.0, 3.0, 0.0], [0.3, 1.0, 0.0], [2.0, 1.0, 0.0], [2.3, 3.0, 0.0]]\n'
        "speed_mps = 1.0\n",
        "",
        "the planned box path dips to z",
    ),
    # the points 0.3 m inside the fence, the path's overshoot between them 0.1 m beyond it
    "out-of-fence": (
        f'kind = "waypoints"\npoints = {DIAMOND}\nspeed_mps = 1.0\n',
        "\n[limits]\ngeofence_y_m = [-1.3, 1.3]\n",
        "leaves the geofence",
    ),
    "thrust": (f'kind = "waypoints"\npoints = {DIAMOND}\nspeed_mps = 3.0\n', "", "thrust margin: vehicle"),
}


def catenary(*args, timeout=300):
    return subprocess.run(
        [sys.executable, "-m", "gcs.cli", *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT
    )


def waypoint_config(tmp_path, trajectory, extra=""):
    """configs/emulator.toml on free ports, its circle replaced (a 14 s track: the path takes 13.2 s)."""
    cfg, _ = emulator_config(tmp_path, extra=extra, duration_s=14.0, metrics_window_s=[2.0, 14.0])
    text = cfg.read_text()
    assert CIRCLE in text
    cfg.write_text(text.replace(CIRCLE, trajectory, 1))
    return cfg


@pytest.mark.parametrize("case", CASES)
def test_a_path_outside_its_limits_is_refused_before_anything_is_armed(tmp_path, case):
    trajectory, extra, expected = CASES[case]
    cfg = waypoint_config(tmp_path, trajectory, extra)
    sim = catenary("simulate", "--plant", "full", "--mission", "--config", str(cfg), "--out", str(tmp_path / "sim"))
    launch = catenary("launch", "--config", str(cfg), "--lockstep", "--out", str(tmp_path / "run"))
    for proc, out in ((sim, "sim"), (launch, "run")):
        assert proc.returncode == 1 and expected in proc.stdout, proc.stdout[-1500:] + proc.stderr[-1500:]
        s = json.loads((tmp_path / out / "summary.json").read_text())
        assert not s["preflight_passed"] and [p["name"] for p in s["phases"]] == ["preflight", "done"]
        assert len(s["failsafes"]) == 1 and s["failsafes"][0].startswith("preflight: ")
        assert expected in s["cause"]
    vehicles = json.loads((tmp_path / "run/summary.json").read_text())["emulator"]["vehicles"]
    assert all(not v["armed"] for v in vehicles)  # nothing was armed


def test_simulate_full_flies_a_waypoint_path_from_its_first_point(tmp_path):
    cfg = waypoint_config(tmp_path, f'kind = "waypoints"\npoints = {DIAMOND}\nspeed_mps = 1.0\n')
    out = tmp_path / "sim"
    proc = catenary("simulate", "--plant", "full", "--config", str(cfg), "--out", str(out))
    assert proc.returncode == 0, proc.stderr[-2000:]
    from gcs.report.runlog import read_csv

    log = read_csv(out / "adaptive.csv")
    assert abs(log["ref_y_m"][0]) < 1e-9 and abs(log["ref_z_m"][0] - 2.0) < 1e-9  # the first point
    assert abs(log["y_m"][0]) < 1e-3 and abs(log["z_m"][0] - 2.0) < 1e-3  # and the box on it
    m = json.loads((out / "summary.json").read_text())["runs"][0]["metrics"]
    assert m["rms_pos_m"] < 0.01 and m["slip_events"] == 0
