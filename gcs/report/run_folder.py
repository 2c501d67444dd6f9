"""A mission run folder's lifecycle: marked in progress from the start until summary.json replaces the mark.

``begin_run`` moves the previous run's outputs into ``previous/`` (so no earlier verdict, figure or
log is ever left looking current) and writes ``status.json``: ``{"state": "running", "pid",
"started_utc", "mission_id", "command", ...}``. The summary's writer calls ``end_run`` once
summary.json is in place, which removes status.json. A folder with status.json and no summary.json is
a run in progress, or one that died (its ``pid`` no longer running): not completed either way.
"""

from __future__ import annotations

import datetime
import logging
import os
import shutil
from pathlib import Path

from gcs.report.jsonfile import write_json

log = logging.getLogger("catenary.report")

STATUS = "status.json"
PREVIOUS = "previous"
# What a run writes (the run folder of docs/mission.md, by name: `--out .` must not sweep up the
# user's own figures); nothing else in the folder is touched.
OUTPUTS = (
    "summary.json",
    STATUS,
    "mission.csv",
    "events.jsonl",
    "mission.mcap",
    "emulator.json",
    "tracking.png",
    "tensions.png",
    "estimates.png",
    "path.png",
    "vehicle[0-9]*.tlog",
    "box.tlog",
    ".*.tmp",
)


LATEST = "latest"


def default_run_folder(base: Path, now: datetime.datetime | None = None) -> Path:
    """A new folder under ``base`` named by the local time (``20261215-201502``, ``-2`` and so on if
    taken), and ``base/latest`` pointing at it: no run overwrites another when ``--out`` is not given."""
    stamp = (now or datetime.datetime.now()).strftime("%Y%m%d-%H%M%S")
    base.mkdir(parents=True, exist_ok=True)
    folder, n = base / stamp, 1
    while True:
        try:
            folder.mkdir()
            break
        except FileExistsError:
            n += 1
            folder = base / f"{stamp}-{n}"
    link = base / LATEST
    tmp = base / f".{LATEST}.{os.getpid()}.tmp"
    tmp.unlink(missing_ok=True)
    tmp.symlink_to(folder.name)  # relative: the runs/ tree can be moved or copied whole
    os.replace(tmp, link)
    return folder


class RunStatus:
    """status.json of a run in progress; ``update`` adds fields (e.g. the emulator's pid)."""

    def __init__(self, folder: Path, fields: dict):
        self.path, self.fields = folder / STATUS, dict(fields)
        write_json(self.path, self.fields)

    def update(self, **fields) -> None:
        self.fields.update(fields)
        if self.path.exists():  # not after the summary replaced it
            write_json(self.path, self.fields)


def begin_run(folder: Path, *, command: str, mission_id: str | None = None, **fields) -> RunStatus:
    """Create ``folder``, move the last run's outputs to ``folder/previous/`` (replacing the run
    before it) and mark the folder in progress."""
    folder.mkdir(parents=True, exist_ok=True)
    old = sorted({p for pattern in OUTPUTS for p in folder.glob(pattern) if p.is_file()})
    if old:
        previous = folder / PREVIOUS
        if previous.is_dir():
            shutil.rmtree(previous)
        previous.mkdir()
        for p in old:
            os.replace(p, previous / p.name)
        log.info("moved the previous run's %d files to %s", len(old), previous)
    started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="milliseconds")
    return RunStatus(
        folder,
        {"state": "running", "command": command, "mission_id": mission_id, "pid": os.getpid(), "started_utc": started}
        | fields,
    )


def end_run(folder: Path) -> None:
    """The summary is written: the run is no longer in progress."""
    (folder / STATUS).unlink(missing_ok=True)
