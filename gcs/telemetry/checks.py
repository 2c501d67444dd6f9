"""The monitor's checks on what arrives (documented in docs/telemetry.md, "What the monitor trusts").

Anyone on the Zenoh session can put on the mission's keys or answer its status unless access
control forbids it, so every sample is checked before it may change what the monitor shows. A
sample that fails is *suspect*: counted and listed as such, never taken as the mission's data, and
so never shown as one of the mission's alerts. Pure: no I/O, no clock.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass

from gcs.telemetry import schema

MAX_JUMP = 3000  # a seq this far ahead (a minute of a 50 Hz key) is not a congestion gap
RESYNC = 3  # ... unless this many samples in a row continue it (the monitor was cut off)

CHECKS = {
    "schema": "fails the schema (wrong or missing fields, non-finite, too large, undecodable)",
    "seq_repeat": "repeats a seq already received on its key",
    "seq_back": "seq goes backwards on its key",
    "seq_jump": f"seq jumps more than {MAX_JUMP} ahead",
    "foreign_mission": "carries another mission id than the one followed",
    "second_mission": "another mission id announces itself while this one is live",
    "status_conflict": "a second source answers the status, or the status names another mission",
}


@dataclass(frozen=True)
class Suspect:
    """One thing that failed a check: the key (relative to the mission), the check, what was seen."""

    key: str
    check: str
    detail: str


class SeqCheck:
    """Per key: the last accepted seq; gaps are losses, repeats, regressions and wild jumps suspect."""

    def __init__(self):
        self.last: dict[str, int] = {}
        self.missed: collections.Counter = collections.Counter()
        self._run: dict[str, tuple[int, int]] = {}  # key -> (seq of the last jump, jumps in a row)

    def check(self, key: str, seq: int) -> Suspect | None:
        last = self.last.get(key)
        if last is None or last < seq <= last + MAX_JUMP:
            if last is not None and seq > last + 1:
                self.missed[key] += seq - last - 1
            self.last[key] = seq
            self._run.pop(key, None)
            return None
        if seq == last:
            return Suspect(key, "seq_repeat", f"seq {seq} again")
        if seq < last:
            return Suspect(key, "seq_back", f"seq {seq} after {last}")
        prev, run = self._run.get(key, (None, 0))
        run = run + 1 if prev == seq - 1 else 1
        self._run[key] = (seq, run)
        if run >= RESYNC:  # a stream continues from there (this monitor was cut off): follow it
            self.last[key] = seq
            self._run.pop(key, None)
            return None
        return Suspect(key, "seq_jump", f"seq {seq} after {last}")


class SampleChecks:
    """The checks for one followed mission; ``sample`` says whether a document may be used."""

    def __init__(self, mission_id: str):
        self.mission_id = mission_id
        self.seq = SeqCheck()

    def sample(self, key: str, doc) -> Suspect | None:
        """None if ``doc`` (decoded) on ``key`` may be shown as the mission's, else why not."""
        problems = schema.validate(key, doc)
        if problems:
            more = f" (+{len(problems) - 1} more)" if len(problems) > 1 else ""
            return Suspect(key, "schema", problems[0] + more)
        other = doc.get("mission_id")
        if other is not None and other != self.mission_id:
            return Suspect(key, "foreign_mission", f"mission_id {_clip(other)} on {self.mission_id}'s key")
        return self.seq.check(key, doc["seq"])

    def status(self, doc, source: str, pinned: str | None) -> Suspect | None:
        """None if a status reply from ``source`` (the replier's id) may be used; ``pinned`` is the
        source of the first status used (None: none yet)."""
        problems = schema.validate("status", doc)
        if problems:
            return Suspect("status", "schema", problems[0])
        if doc["mission_id"] != self.mission_id:
            return Suspect("status", "status_conflict", f"status names mission {_clip(doc['mission_id'])}")
        if pinned is not None and source != pinned:
            return Suspect("status", "status_conflict", f"answered by {_clip(source)}, not {_clip(pinned)}")
        return None


def _clip(text, n: int = 40) -> str:
    s = str(text)
    return repr(s if len(s) <= n else s[: n - 3] + "...")
