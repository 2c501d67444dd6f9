"""mission.csv and events.jsonl written as the mission goes, so a crash (even ``kill -9``) loses at
most the last fraction of a second.

An Observer of the runtime: on the control loop ``on_tick`` only formats the tick's row
(``gcs.core.records.run_row``, the CSV text of ``gcs.report.runlog``) into memory and ``on_event``
one JSON line; a thread writes and flushes them every ``flush_s`` of wall time, or sooner once
``flush_mission_s`` of mission time is waiting (lockstep runs faster than real time), so the loop
never waits on the disk. What reaches the kernel survives the process being killed; ``close`` writes
the rest. The file is byte for byte the mission.csv that ``write_mission_folder`` writes at the end.
"""

from __future__ import annotations

import collections
import csv
import logging
import threading
import time
from pathlib import Path
from types import SimpleNamespace

from gcs.core.records import RUN_COLUMNS, MissionEvent, TickRecord, run_row
from gcs.report.jsonfile import dumps
from gcs.report.runlog import cell

log = logging.getLogger("catenary.report")

MISSION_CSV = "mission.csv"
EVENTS = "events.jsonl"


class LiveRunLog:
    """Streams a mission's rows to ``folder/mission.csv`` and its events to ``folder/events.jsonl``."""

    def __init__(self, folder: Path, flush_s: float = 0.25, flush_mission_s: float = 0.25):
        self.flush_s, self.flush_mission_s = flush_s, flush_mission_s
        self.rows = 0
        self._csv_path = folder / MISSION_CSV
        # Unbuffered: each batch is one write(2), so a kill leaves whole lines (or none) on disk.
        self._csv = open(self._csv_path, "wb", buffering=0)
        self._events = open(folder / EVENTS, "wb", buffering=0)
        self._lines: collections.deque[str] = collections.deque()  # append and popleft are thread-safe
        self._event_lines: collections.deque[str] = collections.deque()
        self._row_writer = csv.writer(SimpleNamespace(write=self._lines.append))
        self._row_writer.writerow(RUN_COLUMNS)
        self._wake = threading.Event()
        self._closed = False
        self._t_woken_s: float | None = None
        self._thread = threading.Thread(target=self._run, name="live-run-log", daemon=True)
        self._thread.start()

    # -- the control loop's side: memory only ----------------------------------------------------
    def on_tick(self, record: TickRecord) -> None:
        self._row_writer.writerow([cell(v) for v in run_row(record)])
        self.rows += 1
        if self._t_woken_s is None:
            self._t_woken_s = record.t_s
        elif record.t_s - self._t_woken_s >= self.flush_mission_s:
            self._t_woken_s = record.t_s
            self._wake.set()

    def on_event(self, event: MissionEvent) -> None:
        doc = {"t_s": event.t_s, "kind": event.kind, "text": event.text, "vehicle": event.vehicle}
        self._event_lines.append(dumps(doc, indent=None) + "\n")
        self._wake.set()  # rare: written at once

    # -- the writer thread ------------------------------------------------------------------------
    def _run(self) -> None:
        while not self._closed:
            self._wake.wait(self.flush_s)
            self._wake.clear()
            try:
                self._write()
            except OSError as exc:  # a full disk must not stop the mission: the end writes again
                log.error("run log: %s; stopped streaming (the mission goes on)", exc)
                return

    def _write(self) -> None:
        for q, f in ((self._lines, self._csv), (self._event_lines, self._events)):
            batch = []
            while q:
                batch.append(q.popleft())
            data = memoryview("".join(batch).encode())
            while data:  # into the kernel: survives the process
                data = data[f.write(data) :]

    def close(self) -> None:
        """Write what is left and close both files; a run without a single tick leaves no mission.csv
        (as the end-of-run writer)."""
        if self._closed:
            return
        self._closed = True
        self._wake.set()
        self._thread.join(5.0)
        t0 = time.monotonic()
        try:
            self._write()
        finally:
            self._csv.close()
            self._events.close()
        if not self.rows:
            self._csv_path.unlink(missing_ok=True)
        log.debug("run log closed in %.1f ms", (time.monotonic() - t0) * 1e3)
