"""Crash-safe runs of `catenary launch --lockstep`: killed with -9 it leaves a mission.csv up to
within a second of the kill, a folder marked not completed and no emulator holding the ports;
SIGTERM and SIGHUP set the box down and write the summary as Ctrl-C does; a dead emulator is named."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import ROOT
from tests.integration.emulator_fixtures import _free, emulator_config, running_emulator
from tests.unit.test_run_folder import strict_load

pytestmark = pytest.mark.slow


# What these tests judge is the run folder, not the stale-state failsafe: on a loaded machine (two
# cores, several missions at once) a process can stall past the default 0.25 s (and 1.5 s heartbeats).
PATIENT = "\n[mission]\nstale_s = 1.0\nheartbeat_timeout_s = 3.0\n"


def launch(tmp_path: Path, lockstep: bool = True) -> tuple[subprocess.Popen, Path, dict]:
    """`catenary launch` of the default mission (10 s track) on free ports, output into files."""
    cfg, ports = emulator_config(tmp_path, extra=PATIENT, duration_s=10.0)
    out = tmp_path / "run"
    out.mkdir()
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", "launch", "--config", str(cfg), "--out", str(out)]
        + (["--lockstep"] if lockstep else []),
        stdout=open(tmp_path / "stdout.txt", "w"),
        stderr=open(tmp_path / "stderr.txt", "w"),
        cwd=ROOT,
    )
    return proc, out, ports


def wait_for_phase(proc: subprocess.Popen, out: Path, phase: str, timeout_s: float = 120.0) -> None:
    """Until events.jsonl (written as the mission goes) holds the start of ``phase``."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        assert proc.poll() is None, "launch ended before the phase"
        path = out / "events.jsonl"
        if path.exists():
            for line in path.read_text().splitlines():
                e = json.loads(line)
                if e["kind"] == "phase" and e["text"] == phase:
                    return
        time.sleep(0.1)
    raise AssertionError(f"no phase {phase} within {timeout_s} s")


def alive(pid: int) -> bool:
    """Running (a zombie, dead but not yet reaped by whoever adopted it, counts as gone)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def emulator_ports(ports: dict) -> list[int]:
    return [ports["api_bind"] + i for i in range(4)] + [ports["gcs_bind"] + i for i in range(4)] + [ports["base"] + 31]


def emulator_pid(out: Path) -> int:
    return json.loads((out / "status.json").read_text())["emulator_pid"]


def finish(proc: subprocess.Popen, timeout_s: float = 120.0) -> int:
    try:
        return proc.wait(timeout_s)
    finally:
        if proc.poll() is None:
            proc.kill()


def test_kill_9_leaves_the_log_up_to_the_kill_no_emulator_and_the_folder_not_completed(tmp_path):
    proc, out, ports = launch(tmp_path)
    (out / "summary.json").write_text('{"completed": true}\n')  # the last run's verdict
    try:
        wait_for_phase(proc, out, "track")
        pid = emulator_pid(out)
        time.sleep(1.0)
        proc.kill()
        proc.wait(10)
    finally:
        finish(proc)
    end = time.monotonic() + 5.0
    while alive(pid) and time.monotonic() < end:
        time.sleep(0.05)
    assert not alive(pid), "the emulator outlived launch"
    assert all(_free(p) for p in emulator_ports(ports)), "the emulator's ports are still held"
    # Marked in progress by a process that is gone; the last run's verdict moved aside, not current.
    status = json.loads((out / "status.json").read_text())
    assert status["state"] == "running" and status["pid"] == proc.pid and not alive(proc.pid)
    assert not (out / "summary.json").exists()
    assert json.loads((out / "previous/summary.json").read_text()) == {"completed": True}
    # mission.csv holds the rows up to within a second of the kill: the emulator (stopped by the
    # kill, in lockstep one period ahead of the GCS's last tick) says when that was.
    t_kill_s = strict_load((out / "emulator.json").read_text())["t_s"]  # the orphan's report, strict JSON
    rows = (out / "mission.csv").read_text().splitlines()
    last = rows[-1].split(",")
    assert len(last) == len(rows[0].split(",")), "a torn last row"
    assert 0.0 <= t_kill_s - float(last[0]) < 1.0, (t_kill_s, last[0])
    assert "track" in {r.split(",")[1] for r in rows[1:]}


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_sigterm_and_sighup_set_the_box_down_and_write_the_summary(tmp_path, sig):
    proc, out, _ = launch(tmp_path)
    try:
        wait_for_phase(proc, out, "track")
        pid = emulator_pid(out)
        proc.send_signal(sig)
        code = finish(proc)
    finally:
        finish(proc)
    stderr = (tmp_path / "stderr.txt").read_text()
    assert code == 1, stderr[-2000:]
    assert f"{sig.name}: as Ctrl-C, team descent" in stderr
    summary = strict_load((out / "summary.json").read_text())
    assert summary["cause"] == "failsafe: operator abort (Ctrl-C): team descent"
    assert [p["name"] for p in summary["phases"]][-5:] == ["track", "descend", "release", "land", "done"]
    world = summary["emulator"]  # the box set down, everyone landed and disarmed
    assert world["slips"] == 0 and all(v["landed"] and not v["armed"] for v in world["vehicles"])
    assert not (out / "status.json").exists() and not alive(pid)


def test_a_dead_emulator_is_named_and_ends_the_mission(tmp_path):
    proc, out, ports = launch(tmp_path)
    try:
        wait_for_phase(proc, out, "lift")
        pid = emulator_pid(out)
        os.kill(pid, signal.SIGKILL)
        t0 = time.monotonic()
        code = finish(proc, 60.0)
        took_s = time.monotonic() - t0
    finally:
        finish(proc)
    stderr = (tmp_path / "stderr.txt").read_text()
    assert code == 1, stderr[-2000:]
    said = f"emulator (pid {pid}) exited with code -9 (SIGKILL) at t = "
    assert said in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["cause"].startswith(said) and summary["emulator"] is None
    assert took_s < 30.0, took_s


def test_the_emulator_stops_when_its_parents_pipe_closes(tmp_path):
    """The portable backstop alone (the parent lives, so no parent-death signal): end of file on the
    pipe its parent holds stops the emulator, which still writes its report."""
    cfg, ports = emulator_config(tmp_path)
    report = tmp_path / "emulator.json"
    with running_emulator(cfg, "--lockstep", "--report", str(report)) as proc:
        proc.stdin.close()
        assert proc.wait(10) == 0
    assert strict_load(report.read_text())["t_s"] > 0.0
    assert all(_free(p) for p in emulator_ports(ports))
