"""`catenary launch --lockstep`: the whole mission over MAVLink against the emulator, end to end."""

import json
import subprocess
import sys

import pytest

from tests.conftest import MISSION_PHASES, ROOT
from tests.integration.emulator_fixtures import emulator_config

pytestmark = pytest.mark.slow
BACKENDS = pytest.mark.parametrize("backend", ["pymavlink", "mavsdk"])
PHASES = ["preflight", *MISSION_PHASES]


def links(backend: str) -> str:
    return f'\n[links]\nbackend = "{backend}"\n'


@BACKENDS
def test_launch_flies_the_default_mission(tmp_path, backend):
    cfg, _ = emulator_config(
        tmp_path, extra=links(backend), duration_s=10.0
    )  # a 10 s tracking phase keeps the test short
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "launch", "--config", str(cfg), "--lockstep", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] and summary["preflight_passed"] and summary["failsafes"] == []
    assert [p["name"] for p in summary["phases"]] == PHASES
    assert summary["tracking"]["rms_pos_m"] < 0.02
    for name in ("mission.csv", "tracking.png", "tensions.png", "estimates.png", "path.png"):
        assert (out / name).stat().st_size > 0, name
    # The emulator's own account: the box was set down level, nothing slipped, everyone is disarmed.
    world = summary["emulator"]
    assert world["slips"] == 0 and abs(world["box"]["theta_rad"]) < 0.01
    assert all(v["landed"] and not v["armed"] for v in world["vehicles"])
    # The box pose has a .tlog of its own (the GCS's listener, either backend): every accepted
    # ATT_POS_MOCAP, so that a MAVLink replay shows the payload; its last pose is where the box rests.
    from pymavlink import mavutil

    box_log = mavutil.mavlink_connection(str(out / "box.tlog"))
    poses = []
    while (m := box_log.recv_match()) is not None:
        poses.append(m)
    assert {m.get_type() for m in poses} == {"ATT_POS_MOCAP"} and {m.get_srcSystem() for m in poses} == {200}
    assert len(poses) == summary["box_source"]["accepted"]
    assert -poses[-1].z == pytest.approx(world["box"]["z_m"], abs=0.01)  # NED down: the box's height
    if backend == "mavsdk":
        assert [p.name for p in out.glob("*.tlog")] == ["box.tlog"]  # MAVSDK hands out no raw frames
        return
    # Each vehicle's .tlog opens in pymavlink's reader (as MAVExplorer would) and holds the flight.
    for n in range(1, 5):
        log = mavutil.mavlink_connection(str(out / f"vehicle{n}.tlog"))
        kinds = set()
        while (m := log.recv_match()) is not None:
            kinds.add(m.get_type())
        assert {"HEARTBEAT", "LOCAL_POSITION_NED", "COMMAND_ACK", "SET_ATTITUDE_TARGET"} <= kinds, kinds


@BACKENDS
def test_stale_mocap_stops_the_stream_and_px4_takes_over(tmp_path, backend):
    """The box pose stops mid-lift: the GCS stops sending (it never streams stale setpoints),
    records the failsafe, the vehicles fall back to Hold, and launch reports failure."""
    cfg, _ = emulator_config(
        tmp_path, extra='\n[[emulator.world_events]]\nkind = "mocap_cut"\nt_s = 8.0\n' + links(backend)
    )
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "launch", "--config", str(cfg), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert proc.returncode == 1, proc.stdout[-2000:] + proc.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert not summary["completed"]
    assert any("stale box pose" in f for f in summary["failsafes"]), summary["failsafes"]
    names = [p["name"] for p in summary["phases"]]
    assert names[-2:] == ["failsafe", "done"] and "track" not in names
    # PX4's own failsafe took over on every vehicle (Land, as the preflight set COM_OBL_RC_ACT).
    lost = {
        e["vehicle"] for e in summary["emulator"]["events"] if e["text"] == "offboard setpoints lost: failsafe to LAND"
    }
    assert lost == {1, 2, 3, 4}, summary["emulator"]["events"]


def test_launch_tracks_within_1_5x_of_the_in_process_simulation(tmp_path):
    """The same config in-process (`simulate --plant full`, the box starting on the moving reference)
    and over MAVLink (ground start, tracking window from 5 s into the tracking phase)."""
    cfg, _ = emulator_config(tmp_path, duration_s=10.0, metrics_window_s=[5.0, 10.0])
    sim = subprocess.run(
        [
            sys.executable,
            "-m",
            "gcs.cli",
            "simulate",
            "--plant",
            "full",
            "--config",
            str(cfg),
            "--out",
            str(tmp_path / "sim"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert sim.returncode == 0, sim.stderr[-2000:]
    launch = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "launch", "--config", str(cfg), "--lockstep", "--out", str(tmp_path / "run")],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert launch.returncode == 0, launch.stderr[-2000:]
    in_process = json.loads((tmp_path / "sim/summary.json").read_text())["runs"][0]["metrics"]["rms_pos_m"]
    over_mavlink = json.loads((tmp_path / "run/summary.json").read_text())["tracking"]["rms_pos_m"]
    assert over_mavlink < 0.02 and over_mavlink <= 1.5 * in_process, (over_mavlink, in_process)
