"""Real PX4 v1.16 flies the plant: `catenary launch --vehicles px4` (four PX4 SITL instances on MAVLink's
HIL interface, the project's plant as their physics, the GCS over MAVLink as against any PX4).

Uses PX4 instances 4-7 (`--instance 1`: their fixed ports, and the mocap and telemetry ports shifted
by 100), real time. Skips with a message when no PX4 SITL tree is found or those ports are taken.
Each test's PX4 processes are killed by pid should the launcher fail to stop them.
"""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import ROOT
from tests.integration.px4_fixtures import px4_pids_under, sitl_dir

pytestmark = pytest.mark.slow
INSTANCE = 1  # PX4 instances 4-7 (8-11 would include 10, whose API link sends to 14550)
FIRST = 4 * INSTANCE
DEFAULT = ROOT / "configs" / "emulator.toml"


def _sitl() -> Path:
    sitl = sitl_dir()
    if sitl is None:
        pytest.skip("no PX4 SITL tree (set PX4_SITL_DIR or provide ../shared/px4-sitl)")
    return sitl


def _ports_free() -> None:
    udp = [*(14540 + FIRST + j for j in range(4)), *(14580 + FIRST + j for j in range(4)), 14570 + 100 * INSTANCE]
    tcp = [4560 + FIRST + j for j in range(4)]
    for proto, ports in ((socket.SOCK_DGRAM, udp), (socket.SOCK_STREAM, tcp)):
        for port in ports:
            with socket.socket(socket.AF_INET, proto) as s:
                try:
                    s.bind(("127.0.0.1", port))
                except OSError:
                    pytest.skip(f"port {port} is taken: PX4 instances {FIRST}-{FIRST + 3} are needed")


@pytest.fixture
def launch_px4(tmp_path):
    """Start `catenary launch --vehicles px4` on a config; every PX4 under the run folder is gone after."""
    _sitl()
    _ports_free()
    started: list[tuple[subprocess.Popen, Path]] = []

    def start(config: Path, name: str = "run") -> tuple[subprocess.Popen, Path]:
        out = tmp_path / name
        proc = subprocess.Popen(
            [sys.executable, "-m", "gcs.cli", "launch", "--vehicles", "px4", "--instance", str(INSTANCE)]
            + ["--config", str(config), "--out", str(out)],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        started.append((proc, out))
        return proc, out

    yield start
    for proc, out in started:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                proc.kill()
        for pid in px4_pids_under(out):
            os.kill(pid, signal.SIGKILL)


def _finish(proc: subprocess.Popen, timeout_s: float) -> str:
    try:
        out, _ = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
        pytest.fail(f"launch --vehicles px4 did not finish in {timeout_s:g} s: {out[-3000:]}")
    return out


def _config(tmp_path: Path, extra_emulator: str = "", extra: str = "") -> Path:
    """The default mission, with lines added to its [emulator] section and at its end."""
    text = DEFAULT.read_text()
    if extra_emulator:
        text = text.replace("mocap_rate_hz = 120.0\n", f"mocap_rate_hz = 120.0\n{extra_emulator}\n", 1)
        assert extra_emulator in text
    path = tmp_path / "mission.toml"
    path.write_text(text + extra)
    return path


def test_the_default_mission_flown_by_four_px4_carries_the_box(launch_px4, tmp_path):
    proc, out = launch_px4(DEFAULT)
    log = _finish(proc, 240)
    assert proc.returncode == 0, log[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] and summary["preflight_passed"], summary["verdict"]
    assert summary["failsafes"] == []
    # The box, as the plant saw it: carried along the circle, no cable slipped, set down at the end.
    world = json.loads((out / "px4_world.json").read_text())
    assert world["slips"] == 0 and world["cables_attached"] == [True, True]
    assert summary["tracking"]["rms_pos_m"] < 0.02
    zs = [float(line.split(",")[3]) for line in (out / "mission.csv").read_text().splitlines()[1:]]
    assert max(zs) > 3.0  # the circle's top at 3.5 m: it flew
    assert all(v["landed"] and not v["armed"] for v in world["vehicles"])
    # PX4's own logs, one per instance, readable by the standard reader, with its estimate and our truth.
    from pyulog import ULog

    ulogs = [Path(p) for p in world["px4"]["logs"]]
    assert len({p.parent.parent.parent for p in ulogs}) == 4
    topics = {
        d.name for d in ULog(str(ulogs[-1]), ["vehicle_local_position", "vehicle_local_position_groundtruth"]).data_list
    }
    assert topics == {"vehicle_local_position", "vehicle_local_position_groundtruth"}


def test_a_px4_killed_mid_track_is_noticed_and_the_rest_land(launch_px4, tmp_path):
    proc, out = launch_px4(DEFAULT)
    deadline = time.monotonic() + 150
    victim = out / "px4" / f"px4-{FIRST + 1}"  # vehicle 2
    killed_at = None
    while time.monotonic() < deadline and proc.poll() is None:
        csv = out / "mission.csv"
        if csv.exists() and ",track," in (csv.read_text().splitlines() or [""])[-1]:
            time.sleep(3.0)
            for pid in px4_pids_under(victim):
                os.kill(pid, signal.SIGKILL)
            killed_at = time.monotonic()
            break
        time.sleep(0.5)
    if killed_at is None:
        pytest.fail(f"the mission never reached its tracking phase: {_finish(proc, 60)[-3000:]}")
    log = _finish(proc, 150)
    assert proc.returncode == 1, log[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert not summary["completed"]
    first = summary["failsafes"][0]
    assert f"vehicle {FIRST + 2}" in first and "team descent" in first, summary["failsafes"]
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    world = json.loads((out / "px4_world.json").read_text())
    assert [e["instance"] for e in world["px4"]["exits"]] == [FIRST + 1]
    closed_t = min(e["t_s"] for e in world["events"] if "closed its link" in e["text"])
    assert next(e for e in world["events"] if "closed its link" in e["text"])["text"].startswith("vehicle 2:")
    failsafe_t = next(e["t_s"] for e in events if e["kind"] == "failsafe")
    assert 0.0 <= failsafe_t - closed_t < 1.0  # noticed within a second of PX4's death
    # Its motors stopped with it (its robot's cable came free); the three others landed and disarmed.
    survivors = [v for v in world["vehicles"] if v["sysid"] != FIRST + 2]
    assert all(v["landed"] and not v["armed"] for v in survivors), world["vehicles"]
    assert world["box"]["z_m"] < 1.0  # on the ground


def test_a_vehicle_without_gps_fails_preflight_and_nothing_arms(launch_px4, tmp_path):
    # EKF2 on GPS (an RTK fix; the others' origins place them): the one without a fix has no position.
    config = _config(
        tmp_path,
        extra_emulator='world_events = [{kind = "gps_loss", t_s = 0.0, vehicle = 3}]',
        extra='\n[px4_hil]\nposition_source = "gps"\nready_timeout_s = 12.0\n',
    )
    proc, out = launch_px4(config)
    log = _finish(proc, 150)
    assert proc.returncode == 1, log[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert not summary["preflight_passed"]
    assert any(f"sysid {FIRST + 3}" in f and "estimator" in f for f in summary["failsafes"]), summary["failsafes"]
    assert all(f"sysid {FIRST + 3}" in f for f in summary["failsafes"])  # the three others were healthy
    world = json.loads((out / "px4_world.json").read_text())
    assert not any(v["armed"] for v in world["vehicles"])
