"""Failsafes against the emulator, end to end (`catenary launch --lockstep`, its own processes).

A lost link, a vehicle leaving OFFBOARD and the operator's Ctrl-C each end in the coordinated team
descent: the box is set down level without slipping and every vehicle lands and disarms. The world's
truth comes from the emulator's own report (emulator.json in the run folder), not from the GCS.
"""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from tests.conftest import ROOT
from tests.integration.emulator_fixtures import emulator_config

pytestmark = pytest.mark.slow
DESCENT = ["descend", "release", "land", "done"]


def launch(tmp_path, extra="", interrupts=()):
    """Run the mission; ``interrupts``: progress words after which to send the GCS a SIGINT each."""
    tmp_path.mkdir(exist_ok=True)
    cfg, _ = emulator_config(tmp_path, extra=extra, duration_s=10.0)
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", "launch", "--config", str(cfg), "--lockstep", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        cwd=ROOT,
    )
    seen = b""
    end = time.monotonic() + 240
    for word in interrupts:
        while word.encode() not in seen and time.monotonic() < end and proc.poll() is None:
            seen += os.read(proc.stderr.fileno(), 4096)
        proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=max(1.0, end - time.monotonic()))
    text = stdout.decode() + (seen + stderr).decode()
    summary = json.loads((out / "summary.json").read_text())
    return proc.returncode, summary, text


def assert_set_down_and_landed(summary):
    world = summary["emulator"]
    assert world["slips"] == 0 and world["cables_attached"] == [True, True], world["events"]
    assert abs(world["box"]["theta_rad"]) < 0.01 and world["box"]["z_m"] < 0.85  # resting level on the ground
    for v in world["vehicles"]:
        assert v["landed"] and not v["armed"], v


def phase_names(summary):
    return [p["name"] for p in summary["phases"]]


def test_cut_link_mid_track_descends_in_formation_and_lands_all(tmp_path):
    code, summary, text = launch(tmp_path, "\n[[emulator.link_faults]]\nvehicle = 3\ncut_at_s = 22.0\n")
    assert code == 1 and not summary["completed"], text[-2000:]
    assert summary["failsafes"][0].startswith("vehicle 3: stale state"), summary["failsafes"]
    names = phase_names(summary)
    assert names[names.index("track") + 1 :] == DESCENT
    assert_set_down_and_landed(summary)


def test_vehicle_leaving_offboard_is_landed_and_the_team_descends(tmp_path):
    extra = '\n[[emulator.world_events]]\nkind = "mode_switch"\nvehicle = 2\nmode = "HOLD"\nt_s = 22.0\n'
    code, summary, text = launch(tmp_path, extra)
    assert code == 1, text[-2000:]
    assert summary["failsafes"] == ["vehicle 2: left OFFBOARD (now HOLD); team descent without it"]
    assert phase_names(summary)[-4:] == DESCENT
    assert_set_down_and_landed(summary)


def test_a_vehicle_whose_gps_stops_is_landed_once_its_estimator_loses_its_position(tmp_path):
    """As PX4 v1.16 reports it: OFFBOARD flies on, EKF2_NOAID_TOUT (5 s) later its local position lapses."""
    extra = '\n[[emulator.world_events]]\nkind = "gps_loss"\nvehicle = 2\nt_s = 17.0\n'
    code, summary, text = launch(tmp_path, extra)
    assert code == 1 and not summary["completed"], text[-2000:]
    (why,) = summary["failsafes"]
    assert why.startswith("vehicle 2: estimator lost its position (") and "XY_POSITION_CONTROL unhealthy" in why, why
    assert why.endswith("; team descent without it"), why
    names = phase_names(summary)
    assert names[names.index("track") + 1 :] == DESCENT
    world = summary["emulator"]
    assert any(e["text"] == "vehicle 2 lost GPS" for e in world["events"]), world["events"]
    assert_set_down_and_landed(summary)
    events = [json.loads(line) for line in (tmp_path / "run" / "events.jsonl").read_text().splitlines()]
    (failsafe,) = [e for e in events if e.get("kind") == "failsafe"]
    # (the emulator's clock) 5 s of dead reckoning, up to a SYS_STATUS period (0.5 s), estimator_loss_s (0.5 s)
    assert failsafe["vehicle"] == 2 and 5.5 <= failsafe["t_s"] - 17.0 <= 6.1, failsafe


def test_ctrl_c_descends_and_a_second_ctrl_c_lands_all_at_once(tmp_path):
    code, summary, text = launch(tmp_path / "one", interrupts=["track"])
    assert code == 1 and summary["failsafes"] == ["operator abort (Ctrl-C): team descent"], text[-2000:]
    assert phase_names(summary)[-4:] == DESCENT
    assert_set_down_and_landed(summary)
    # Piped (not a terminal): a status line per second, the hint changing after the first Ctrl-C,
    # and the warning on a line of its own.
    lines = text.splitlines()
    assert "\r" not in text and any(x.endswith("[Ctrl-C: set down and land]") for x in lines), text[-2000:]
    assert any(" descend " in x and x.endswith("[Ctrl-C again: land now]") for x in lines), text[-2000:]
    assert any(x.startswith("WARNING catenary.") and "SIGINT: as Ctrl-C" in x for x in lines), text[-2000:]

    code, summary, text = launch(tmp_path / "two", interrupts=["track", "descend"])
    assert code == 1, text[-2000:]
    assert summary["failsafes"] == [
        "operator abort (Ctrl-C): team descent",
        "operator abort (second Ctrl-C): land all now",
    ]
    assert phase_names(summary)[-3:] == ["descend", "land", "done"]
    assert all(not v["armed"] for v in summary["emulator"]["vehicles"])
