"""The GCS against real PX4 v1.16 SITL: four instances (SIH) from `catenary px4`, a static box pose,
then `connect` (preflight) and `connect --dry-run` with configs/px4_sitl.toml.

Uses PX4 instances 0-3 (machine-wide: /tmp/px4_lock-<i>) and their fixed ports, so it skips when
another group holds them. The PX4 processes are always stopped (the launcher's SIGTERM, and any
instance left in this test's folders is killed by its pid).
"""

import json
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest

from tests.conftest import ROOT
from tests.integration.px4_fixtures import px4_pids_under, sitl_dir

pytestmark = pytest.mark.slow
CONFIG = ROOT / "configs" / "px4_sitl.toml"
BUDGET_S = 110.0  # the whole test, PX4 start to stop


def _taken(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("0.0.0.0", port))
        except OSError:
            return True
    return False


@pytest.fixture
def px4_team(tmp_path):
    """`catenary px4 --instances 4 --box-pose 0,0.75` until its ready line; stopped in any case."""
    sitl = sitl_dir()
    if sitl is None:
        pytest.skip("no PX4 SITL tree (set PX4_SITL_DIR or provide ../shared/px4-sitl)")
    busy = [p for p in (*range(14540, 14544), *range(14580, 14584), *range(18570, 18574), 14570) if _taken(p)]
    if busy:
        pytest.skip(f"UDP ports {busy} are taken (another PX4 group or the emulator): PX4 instances 0-3 are needed")
    out = tmp_path / "px4"
    t0 = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", "px4", "--instances", "4", "--sitl", str(sitl)]
        + ["--out", str(out), "--box-pose", "0,0.75", "--ready-timeout", "40"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(ln) for ln in proc.stdout], daemon=True).start()
    seen = []
    try:
        while True:
            try:
                line = lines.get(timeout=max(0.1, 45.0 - (time.monotonic() - t0)))
            except queue.Empty:
                pytest.fail(f"catenary px4 printed no ready line within 45 s: {seen}")
            seen.append(line.rstrip())
            if line.startswith("PX4 SITL ready"):
                break
            if proc.poll() is not None and lines.empty():
                pytest.fail(f"catenary px4 exited ({proc.returncode}): {seen}")
        ready_s = time.monotonic() - t0
        yield {"ready_s": ready_s, "line": seen[-1], "t0": t0}
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(15.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5.0)
        for pid in px4_pids_under(out):  # only if the launcher could not stop them itself
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        assert not px4_pids_under(out), "PX4 processes left running"


def catenary(*args, timeout):
    return subprocess.run(
        [sys.executable, "-m", "gcs.cli", *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT
    )


def test_connect_and_dry_run_against_four_px4_sitl_instances(px4_team, tmp_path):
    assert "sysid 1-4" in px4_team["line"] and "14540-14543" in px4_team["line"]
    t = time.monotonic()
    check = catenary("connect", "--config", str(CONFIG), "--out", str(tmp_path / "check"), timeout=30)
    preflight_s = time.monotonic() - t
    assert check.returncode == 0 and "preflight passed" in check.stdout, check.stdout + check.stderr[-2000:]
    remaining = BUDGET_S - (time.monotonic() - px4_team["t0"])
    dry = catenary("connect", "--config", str(CONFIG), "--dry-run", "--out", str(tmp_path / "dry"), timeout=remaining)
    assert dry.returncode == 0, dry.stdout + dry.stderr[-2000:]
    summary = json.loads((tmp_path / "dry" / "summary.json").read_text())
    assert summary["dry_run"] is True and summary["preflight_passed"] and summary["failsafes"] == []
    assert summary["phases"][-1]["name"] == "done"
    print(f"PX4 x4 ready in {px4_team['ready_s']:.1f} s (launcher start to ready line); preflight {preflight_s:.1f} s")


def test_an_armed_flight_on_px4_sees_the_box_not_lift_and_lands_all_four(px4_team, tmp_path):
    """`connect --arm` with the static box pose: the four real PX4 vehicles take off in OFFBOARD, the box
    never leaves the ground, the mission releases and lands them (PX4's own land detector disarms
    them) and exits non-zero naming why."""
    out = tmp_path / "arm"
    fly = catenary("connect", "--config", str(CONFIG), "--arm", "--out", str(out), timeout=BUDGET_S)
    assert fly.returncode == 1, fly.stdout + fly.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert not summary["completed"] and summary["cause"].startswith("box never lifted"), summary["causes"]
    names = [p["name"] for p in summary["phases"]]
    assert names[names.index("lift") + 1 :] == ["release", "land", "done"], names
    rows = (out / "mission.csv").read_text().splitlines()
    header = rows[0].split(",")
    heights = [[float(r.split(",")[header.index(f"v{j}_z_m")]) for r in rows[1:]] for j in range(1, 5)]
    assert all(max(z) > 0.5 for z in heights), [max(z) for z in heights]  # every vehicle flew
    assert "box never lifted" in fly.stdout
