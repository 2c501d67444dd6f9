"""`catenary launch` publishes over Zenoh while `catenary monitor` watches from other processes."""

import hashlib
import json
import signal
import subprocess
import sys
import time

import pytest

from gcs.config import load_config
from gcs.telemetry import schema
from gcs.telemetry.monitor import record_summary
from tests.conftest import ROOT
from tests.integration.emulator_fixtures import emulator_config

pytestmark = pytest.mark.slow
CLI = [sys.executable, "-m", "gcs.cli"]
FAST = "[telemetry.rates_hz]\n" + "".join(f"{g} = 100.0\n" for g in schema.GROUPS)  # every key, every tick


def popen(*args, **kw):
    return subprocess.Popen([*CLI, *args], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def stop(proc, sig=signal.SIGTERM, timeout=10):
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.communicate()


def records(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_monitor_receives_every_key_of_a_launched_mission(tmp_path):
    # A little wind mid-flight, so the plant logs an event for truth/events.
    wind = '\n[[emulator.world_events]]\nkind = "wind"\nt_s = 12.0\nforce_W_N = [0.01, 0.0]\n'
    cfg, ports = emulator_config(tmp_path, extra=wind, duration_s=5.0)
    ep, rec = ports["zenoh"], tmp_path / "mission.jsonl"
    once = popen("monitor", "--connect", ep, "--once", "--json", "--timeout", "120")  # started first: it waits
    recorder = popen("monitor", "--connect", ep, "--record", str(rec))
    try:
        launch = subprocess.run(
            [
                *CLI,
                "launch",
                "--config",
                str(cfg),
                "--lockstep",
                "--out",
                str(tmp_path / "run"),
                "--mission-id",
                "itest",
            ],
            capture_output=True,
            text=True,
            timeout=300,
            cwd=ROOT,
        )
        out, err = once.communicate(timeout=60)
    finally:
        stop(once)
        stop(recorder)
    assert launch.returncode == 0, launch.stdout[-2000:] + launch.stderr[-2000:]
    assert "mission itest: telemetry on " + ep in launch.stdout

    # The one-shot snapshot: every periodic key, the truth, valid, and the mission's identity.
    assert once.returncode == 0, err
    snap = json.loads(out)
    assert snap["mission_id"] == "itest" and snap["missing"] == [] and snap["invalid"] == {}
    periodic = {k for keys in schema.GROUPS.values() for k in keys}
    assert periodic | set(schema.TRUTH_KEYS) | {"events"} <= set(snap["keys"])
    digest = hashlib.sha256(load_config(cfg).model_dump_json().encode()).hexdigest()
    assert snap["status"]["config"]["digest"] == "sha256:" + digest
    assert snap["alive"]["alive/gcs"] and all(snap["alive"][f"alive/link/{n}"] for n in schema.VEHICLES)

    # The whole mission as recorded: every documented key, every payload valid, nothing lost.
    lines = [r for r in records(rec) if "payload" in r]
    seen = {schema.generic(r["key"]) for r in lines}
    assert seen == set(schema.SCHEMA), set(schema.SCHEMA) - seen
    assert all(schema.validate(r["key"], r["payload"]) == [] for r in lines)
    assert all(v["missed"] == 0 for v in record_summary(rec).values())
    phases = [r["payload"]["phase"] for r in lines if r["key"] == "mission/phase"]
    assert "track" in phases
    truth = next(r["payload"] for r in lines if r["key"] == "truth/estimates")
    assert truth["mass_kg"] == pytest.approx(0.1) and truth["beta2"] == pytest.approx(-0.8 / 0.5)
    assert any(r["payload"]["kind"] == "world" for r in lines if r["key"] == "truth/events")
    summary = json.loads((tmp_path / "run/summary.json").read_text())["telemetry"]
    assert summary["samples"] > 1000 and summary["queue_dropped"] == 0 and summary["errors"] == 0


@pytest.mark.parametrize("subscriber", ["none", "stalled"])
def test_the_loop_keeps_its_period_with_no_or_a_stalled_subscriber(tmp_path, subscriber):
    """Real time, every key at 100 Hz. A monitor that freezes (SIGSTOP) for 8 s with its TCP
    connection open makes the GCS's link congest: samples are dropped, the 100 Hz loop does not slow."""
    cfg, ports = emulator_config(tmp_path, extra="\n[mission]\ntimeout_s = 16.0\n", telemetry=FAST)
    rec = tmp_path / "mission.jsonl"
    launch = popen("launch", "--config", str(cfg), "--out", str(tmp_path / "run"), "--mission-id", "rt")
    monitor = None
    try:
        if subscriber == "stalled":
            monitor = popen("monitor", "--connect", ports["zenoh"], "--mission", "rt", "--record", str(rec))
            end = time.monotonic() + 30
            while time.monotonic() < end and not (rec.exists() and "box/state" in rec.read_text()):
                time.sleep(0.2)
            assert rec.exists() and "box/state" in rec.read_text(), stop(monitor)
            monitor.send_signal(signal.SIGSTOP)
            time.sleep(8.0)  # below Zenoh's 10 s lease: the connection stays open, just unread
            monitor.send_signal(signal.SIGCONT)
        launch.communicate(timeout=120)
    finally:
        stop(launch)
        if monitor is not None:
            monitor.send_signal(signal.SIGCONT)
            time.sleep(1.0)  # let it drain what was queued for it
            stop(monitor)
    summary = json.loads((tmp_path / "run/summary.json").read_text())
    t = summary["telemetry"]
    iv = t["tick_interval_ms"]
    # What blocking would show, robustly on a shared machine (whose load alone moves the p99):
    # a loop that waited for the network would fall behind its absolute deadlines (mean period up)
    # or freeze long enough to trip the stale-state failsafe (250 ms), and on_tick would cost
    # milliseconds, not microseconds.
    assert iv["n"] > 800, t  # the flight phases of a 16 s run: ~11 s of 100 Hz ticks
    # The runtime's own account of its deadlines: a loop blocked by an 8 s stall would overrun
    # hundreds of ticks; machine load alone costs a few per cent at most.
    loop = summary["loop"]
    assert loop["overruns"] < 0.05 * loop["ticks"] and loop["lateness_ms"]["p50"] < 2.0, loop
    assert iv["max"] < 250.0, iv
    assert not any("stale" in f for f in summary["failsafes"]), summary["failsafes"]
    assert t["on_tick_us"]["p50"] < 200.0 and t["queue_dropped"] == 0, t
    print(f"{subscriber}: tick interval {iv}, on_tick {t['on_tick_us']} us, {t['samples']} samples")
    if subscriber == "stalled":
        box = record_summary(rec)["box/state"]
        assert box["missed"] > 0, box  # the stall reached the GCS: it dropped samples rather than waited
        assert box["last"] > box["samples"] - box["missed"] - 5  # and the monitor caught up after SIGCONT
