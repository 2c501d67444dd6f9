"""`catenary simulate --plant full --mission`: the mission of `launch` in-process, and the two agree.

The in-process run writes the same run folder as `launch` (summary.json with completed, cause,
phases, failsafes, tracking); the same config flown over MAVLink against the emulator reaches the
same verdict, whether the box is carried or too heavy to lift.
"""

import json
import subprocess
import sys

import pytest

from tests.conftest import MISSION_PHASES, ROOT
from tests.integration.emulator_fixtures import emulator_config

pytestmark = pytest.mark.slow


def catenary(*args, timeout=300):
    return subprocess.run(
        [sys.executable, "-m", "gcs.cli", *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT
    )


def heavy_config(tmp_path):
    """The emulator config with a 2.5 kg box (the GCS still believes 0.05 kg)."""
    cfg, _ = emulator_config(tmp_path, duration_s=10.0)
    text = cfg.read_text()
    assert text.index("mass_kg = 0.1\n") < text.index("\n[model]")  # the first mass is the true box's
    cfg.write_text(text.replace("mass_kg = 0.1\n", "mass_kg = 2.5\n", 1))
    return cfg


def summary(out):
    return json.loads((out / "summary.json").read_text())


def test_the_default_mission_in_process_completes_with_the_run_folder_of_launch(tmp_path):
    out = tmp_path / "sim"
    proc = catenary("simulate", "--plant", "full", "--mission", "--out", str(out))
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    s = summary(out)
    assert s["completed"] and s["cause"] is None and s["failsafes"] == []
    assert [p["name"] for p in s["phases"]] == ["preflight", *MISSION_PHASES]
    assert s["tracking"]["rms_pos_m"] < 0.005
    assert s["plant"]["truth"]["slips"] == 0
    for name in ("mission.csv", "tracking.png", "tensions.png", "estimates.png", "path.png"):
        assert (out / name).stat().st_size > 0, name


def test_a_heavy_box_gets_the_same_verdict_in_process_and_over_mavlink(tmp_path):
    cfg = heavy_config(tmp_path)
    sim = catenary("simulate", "--plant", "full", "--mission", "--config", str(cfg), "--out", str(tmp_path / "sim"))
    launch = catenary("launch", "--config", str(cfg), "--lockstep", "--out", str(tmp_path / "run"))
    assert sim.returncode == 1 and launch.returncode == 1, sim.stdout[-1500:] + launch.stdout[-1500:]
    in_process, over_mavlink = summary(tmp_path / "sim"), summary(tmp_path / "run")
    for s in (in_process, over_mavlink):
        assert not s["completed"] and s["cause"].startswith("box never lifted"), s["causes"]
        assert "track" not in [p["name"] for p in s["phases"]]
    assert in_process["failsafes"][0].split(":")[0] == over_mavlink["failsafes"][0].split(":")[0]
    world = over_mavlink["emulator"]
    assert world["slips"] == 0 and all(v["landed"] and not v["armed"] for v in world["vehicles"])
