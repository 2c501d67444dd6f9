"""The mission's status for the operator, on stderr: one line rewritten in place on a terminal, a
line per second of box time otherwise (a pipe or a log file gets readable lines, not carriage returns).

The time shown is the box clock's, as in mission.csv, the plots and summary.json. While a line is
showing on a terminal, log records first end it (``LineBreakingHandler``), so a warning never glues
onto it. Adapter module: it writes to a stream.
"""

from __future__ import annotations

import logging
import sys
from typing import TextIO

ENDED = ("descend", "release", "land", "done", "failsafe")


class StatusLine:
    """``update`` once per tick; it prints at most once per second of box time.

    ``planned_s``: how long the plan flies from arming to the landing (for the ETA); ``dry_run``:
    every line says DRY RUN."""

    def __init__(self, stream: TextIO | None = None, planned_s: float | None = None, dry_run: bool = False):
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.planned_s, self.dry_run = planned_s, dry_run
        self.aborts = 0
        self.showing = False  # a line is on the terminal, not ended yet
        self.hung_up = False
        self._last_t_s: float | None = None

    def text(self, phase: str, t_s: float, t_mission_s: float, err_m: float, tensions_N: tuple[float, float]) -> str:
        head = "DRY RUN  " if self.dry_run else ""
        line = (
            f"{head}t = {t_s:6.1f} s  {phase:<14} |r - r_d| = {err_m * 1e3:7.1f} mm  "
            f"T = {tensions_N[0]:5.2f}, {tensions_N[1]:5.2f} N"
        )
        if self.planned_s is not None and phase not in ENDED and t_mission_s >= 0.0:
            line += f"  ETA {max(0.0, self.planned_s - t_mission_s):4.0f} s"
        if self.dry_run:
            return line + "  (nothing is sent)"
        hint = "Ctrl-C: set down and land" if self.aborts == 0 else "Ctrl-C again: land now"
        return line + f"  [{hint}]" if self.aborts < 2 else line

    def update(self, phase: str, t_s: float, t_mission_s: float, err_m: float, tensions_N: tuple[float, float]):
        if self.hung_up or (self._last_t_s is not None and 0.0 <= t_s - self._last_t_s < 1.0):
            return
        self._last_t_s = t_s
        text = self.text(phase, t_s, t_mission_s, err_m, tensions_N)
        self._write(f"\r{text}\x1b[K" if self.tty else text + "\n")
        self.showing = self.tty

    def end(self) -> None:
        """End the line on a terminal (before other output)."""
        if self.showing:
            self.showing = False
            self._write("\n")

    def aborted(self) -> None:
        self.aborts += 1

    def _write(self, s: str) -> None:
        try:
            self.stream.write(s)
            self.stream.flush()
        except OSError:  # the terminal hung up (SIGHUP): the mission goes on without a status line
            self.hung_up = True


class LineBreakingHandler(logging.Handler):
    """Wraps the CLI's stderr handler: ends the status line before a record is written."""

    def __init__(self, inner: logging.Handler, status: StatusLine):
        super().__init__(inner.level)
        self.inner, self.status = inner, status
        self.setFormatter(inner.formatter)

    def emit(self, record: logging.LogRecord) -> None:
        self.status.end()
        self.inner.emit(record)


def attach(status: StatusLine) -> list[tuple[logging.Handler, logging.Handler]]:
    """Route the root logger's handlers through ``status`` (``detach`` undoes it)."""
    root = logging.getLogger()
    swapped = [(h, LineBreakingHandler(h, status)) for h in root.handlers]
    for old, new in swapped:
        root.removeHandler(old)
        root.addHandler(new)
    return swapped


def detach(swapped: list[tuple[logging.Handler, logging.Handler]]) -> None:
    root = logging.getLogger()
    for old, new in swapped:
        root.removeHandler(new)
        root.addHandler(old)
