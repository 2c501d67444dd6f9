"""The run folder survives a crash: mission.csv and events.jsonl as the mission goes, the folder
marked in progress until the summary, the last run's outputs never left looking current, strict JSON."""

from __future__ import annotations

import datetime
import json
import math
import os
import time

import numpy as np

from gcs.core.records import MissionEvent, run_row
from gcs.core.verdict import Verdict
from gcs.report.jsonfile import write_json
from gcs.report.live_log import LiveRunLog
from gcs.report.mission_folder import mission_columns, write_mission_folder
from gcs.report.run_folder import begin_run, default_run_folder
from gcs.report.runlog import write_csv
from tests.unit.test_mission_step import config, world


def strict_load(text: str):
    """json.loads refusing NaN and infinity, as a strict reader (RFC 8259) would."""

    def refuse(name):
        raise ValueError(f"not JSON: {name}")

    return json.loads(text, parse_constant=refuse)


def fly(live: LiveRunLog | None = None, until=None) -> list[tuple]:
    """A whole mission of the kinematic world; each tick's record and event go to ``live``."""
    w, rows = world(), []
    while w.t_s < 60.0:
        out = w.step()
        for e in out.events:
            if live is not None:
                live.on_event(e)
        if out.record is not None:
            rows.append(run_row(out.record))
            if live is not None:
                live.on_tick(out.record)
        if out.done or (until is not None and until(w)):
            break
    return rows


def test_the_streamed_mission_csv_is_byte_for_byte_the_one_written_at_the_end(tmp_path):
    live = LiveRunLog(tmp_path)
    rows = fly(live)
    live.close()
    streamed = (tmp_path / "mission.csv").read_bytes()
    final = tmp_path / "final.csv"
    write_csv(final, mission_columns(rows))  # what write_mission_folder writes
    assert len(rows) > 100 and streamed == final.read_bytes()


def test_rows_and_events_reach_the_disk_within_a_second_without_close(tmp_path):
    """What kill -9 leaves: no close, no final write; the file as the writer thread flushed it."""
    live = LiveRunLog(tmp_path)
    rows = fly(live, until=lambda w: w.t_s > 3.0)
    deadline = time.monotonic() + 1.0
    lines: list[str] = []
    while time.monotonic() < deadline:
        lines = (tmp_path / "mission.csv").read_text().splitlines()
        if len(lines) == 1 + len(rows):
            break
        time.sleep(0.02)
    assert len(lines) == 1 + len(rows)
    assert lines[-1].split(",")[0] == repr(rows[-1][0])
    events = [strict_load(x) for x in (tmp_path / "events.jsonl").read_text().splitlines()]
    assert [e["text"] for e in events if e["kind"] == "phase"][:3] == ["stream", "offboard", "arm"]
    live.close()


def test_events_are_one_strict_json_object_per_line(tmp_path):
    live = LiveRunLog(tmp_path)
    live.on_event(MissionEvent(math.nan, "failsafe", 'a "quoted"\ntext', vehicle=2))
    live.on_event(MissionEvent(1.5, "phase", "lift"))
    live.close()
    lines = (tmp_path / "events.jsonl").read_text().splitlines()
    assert [strict_load(x) for x in lines] == [
        {"t_s": None, "kind": "failsafe", "text": 'a "quoted"\ntext', "vehicle": 2},
        {"t_s": 1.5, "kind": "phase", "text": "lift", "vehicle": None},
    ]
    assert not (tmp_path / "mission.csv").exists()  # no tick, no mission.csv (as the end writer)


def test_a_new_run_moves_the_last_one_aside_and_marks_the_folder_in_progress(tmp_path):
    old = {"summary.json": '{"completed": true}', "mission.csv": "t_s\n1.0\n", "tracking.png": "png"}
    old |= {"vehicle1.tlog": "tlog", "events.jsonl": "{}\n", "emulator.json": "{}", "status.json": "{}"}
    for name, text in old.items():
        (tmp_path / name).write_text(text)
    (tmp_path / "notes.txt").write_text("mine")
    (tmp_path / "photo.png").write_text("mine too")
    status = begin_run(tmp_path, command="launch", mission_id="m-1")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt", "photo.png", "previous", "status.json"]
    assert {p.name: p.read_text() for p in (tmp_path / "previous").iterdir()} == old
    mark = strict_load((tmp_path / "status.json").read_text())
    assert mark["state"] == "running" and mark["pid"] == os.getpid() and mark["mission_id"] == "m-1"
    assert mark["command"] == "launch" and mark["started_utc"].endswith("+00:00")
    status.update(emulator_pid=1234)
    assert strict_load((tmp_path / "status.json").read_text())["emulator_pid"] == 1234
    # The run after: only the run just before is kept.
    (tmp_path / "summary.json").write_text('{"completed": false}')
    begin_run(tmp_path, command="launch")
    assert sorted(p.name for p in (tmp_path / "previous").iterdir()) == ["status.json", "summary.json"]


def test_the_summary_is_strict_json_and_replaces_the_mark(tmp_path):
    begin_run(tmp_path, command="connect --arm")
    summary = write_mission_folder(
        config(),
        tmp_path,
        rows=[],
        phases=[("preflight", 0.0), ("done", 0.0)],
        failsafes=["preflight: no box pose"],
        verdict=Verdict(False, "preflight: no box pose", ("preflight: no box pose",)),
        preflight_passed=False,
        title="t",
        extra={"loop": {"p50": math.nan, "max": np.float64(math.inf), "n": np.int64(3)}, "ok": np.bool_(True)},
    )
    on_disk = strict_load((tmp_path / "summary.json").read_text())
    assert on_disk["loop"] == {"p50": None, "max": None, "n": 3} and on_disk["ok"] is True
    assert on_disk["completed"] is False and summary["cause"] == on_disk["cause"]
    assert not (tmp_path / "status.json").exists()


def test_json_files_appear_whole(tmp_path):
    path = tmp_path / "report.json"
    write_json(path, {"t_s": -math.inf, "box": {"z_m": float("nan")}})
    assert strict_load(path.read_text()) == {"t_s": None, "box": {"z_m": None}}
    assert [p.name for p in tmp_path.iterdir()] == ["report.json"]  # no temporary left behind


def test_runs_without_out_never_overwrite_each_other_and_latest_follows(tmp_path):
    """Two runs in the same second get two folders; `latest` (relative) points at the newest."""
    now = datetime.datetime(2026, 12, 15, 20, 15, 2)
    first = default_run_folder(tmp_path / "launch", now)
    (first / "summary.json").write_text("{}")
    second = default_run_folder(tmp_path / "launch", now)
    assert first.name == "20261215-201502" and second.name == "20261215-201502-2"
    assert (first / "summary.json").exists() and not any(second.iterdir())
    latest = tmp_path / "launch" / "latest"
    assert os.readlink(latest) == second.name and latest.resolve() == second.resolve()
