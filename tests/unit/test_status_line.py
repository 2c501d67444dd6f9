"""The launch status line: a line rewritten in place on a terminal, a line per second in a pipe or
a log; the box clock, the ETA, the Ctrl-C hint, DRY RUN; a log record never glues onto it."""

import io
import logging

from gcs.flight.status_line import StatusLine, attach, detach


class Terminal(io.StringIO):
    def isatty(self):
        return True


def fly(status, seconds=3.0, phase="track"):
    t = 0.0
    while t < seconds:  # 100 Hz ticks, the box clock 10 s ahead of the mission clock
        status.update(phase, 10.0 + t, t, 0.0016, (0.53, 0.52))
        t += 0.01


def test_piped_output_is_one_line_per_second_of_box_time():
    out = io.StringIO()
    fly(StatusLine(out, planned_s=40.0))
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue() and len(lines) == 3
    assert lines[0].startswith("t =   10.0 s  track") and "|r - r_d| =     1.6 mm" in lines[0]
    assert "ETA   40 s" in lines[0] and "ETA   38 s" in lines[2]
    assert lines[0].endswith("[Ctrl-C: set down and land]")


def test_a_terminal_gets_one_line_rewritten_in_place():
    out = Terminal()
    status = StatusLine(out, planned_s=40.0)
    fly(status)
    text = out.getvalue()
    assert text.count("\r") == 3 and "\n" not in text
    status.end()
    assert out.getvalue().endswith("\n")


def test_after_a_ctrl_c_the_hint_says_the_next_one_lands_now_and_no_eta_in_the_descent():
    out = io.StringIO()
    status = StatusLine(out, planned_s=40.0)
    status.aborted()
    fly(status, 1.0, phase="descend")
    assert out.getvalue().rstrip().endswith("[Ctrl-C again: land now]") and "ETA" not in out.getvalue()


def test_a_dry_run_says_so_on_every_line():
    out = io.StringIO()
    fly(StatusLine(out, dry_run=True), 2.0)
    lines = out.getvalue().splitlines()
    assert all(line.startswith("DRY RUN") and line.endswith("(nothing is sent)") for line in lines), lines


def test_a_log_record_ends_the_line_first():
    out = Terminal()
    status = StatusLine(out)
    handler = logging.StreamHandler(out)
    handler.setFormatter(logging.Formatter("%(levelname)s %(message)s"))
    root = logging.getLogger()
    root.addHandler(handler)
    swapped = attach(status)
    try:
        fly(status, 0.5)
        logging.getLogger("catenary.test").warning("SIGINT: as Ctrl-C")
    finally:
        detach(swapped)
        root.removeHandler(handler)
    line, warning = out.getvalue().split("\n")[:2]
    assert line.startswith("\rt =") and warning == "WARNING SIGINT: as Ctrl-C"


def test_the_worlds_warnings_reach_the_gcs_log_and_the_rest_is_dropped(caplog):
    """`launch` reads its emulator's output: a WARNING or ERROR line (e.g. "fell behind real time")
    is logged by the GCS, INFO lines are not."""
    from sim_backend.emulator_process import _drain

    lines = ["INFO catenary.emulator: emulating 4 vehicles\n", "WARNING catenary.emulator: fell behind real time\n"]
    with caplog.at_level(logging.INFO, logger="catenary.emulator"):
        _drain(iter(lines), pass_warnings=True)
    assert [r.getMessage() for r in caplog.records] == ["world: WARNING catenary.emulator: fell behind real time"]
