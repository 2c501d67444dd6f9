"""`catenary monitor` on an 80x24 terminal: nothing wraps, the phase header stays; the cone alarm
uses the failsafe's own margin and only while the cable is taut."""

import math
import re

import pytest

from gcs.telemetry import schema
from gcs.telemetry.monitor_view import MissionView, render
from tests.telemetry_fixtures import BOUNDS, sample_record


def full_view(n_events=12, cone_margin_deg=5.0) -> MissionView:
    view = MissionView("emulator-1215-201502")
    record = sample_record()
    for group in schema.GROUPS:
        for key, body in schema.bodies(record, group, "adaptive", BOUNDS, 1.5):
            view.latest[key] = {"schema": schema.VERSION, "seq": 1, "t_s": record.t_s, "wall_s": 1.7e9, **body}
    view.alive["alive/gcs"] = True
    view.status = {"config": {"digest": "sha256:0", "cone_margin_deg": cone_margin_deg}, "keys": []}
    for k in range(n_events):
        view.events.append(("events", {"t_s": 10.0 + k, "kind": "phase", "text": f"phase {k} with a long description"}))
    return view


def cable_line(view, i, **kw):
    plain = lambda x: re.sub(r"\x1b\[\d+m", "", x)  # noqa: E731
    return next(x for x in render(view, "tcp/127.0.0.1:7447", **kw) if plain(x).startswith(f"cable {i}"))


def test_an_80x24_terminal_gets_24_lines_of_at_most_80_columns_with_the_phase_on_top():
    view = full_view()
    lines = render(view, "tcp/127.0.0.1:7447", width=80, height=24)
    assert len(lines) <= 24 and max(map(len, lines)) <= 80, [x for x in lines if len(x) > 80]
    assert lines[1].startswith("phase ") and any(x.startswith("cable 2") for x in lines)
    assert sum(x.startswith(" 1") or x.startswith(" 4") for x in lines) == 2  # the vehicle rows stay
    assert "older)" in next(x for x in lines if x.startswith("events"))  # old events gave way
    wide = render(view, "tcp/127.0.0.1:7447", width=160)
    assert any("via tcp/127.0.0.1:7447" in x for x in wide) and max(map(len, wide)) <= 160


def set_cable(view, margin_deg, magnitude_N=0.5, scale=1.0):
    t = dict(view.latest["tensions"])
    t["cone_margin_rad"] = [math.radians(margin_deg), math.radians(10.0)]
    t["magnitude_N"] = [magnitude_N, 0.5]
    t["tension_scale"] = scale
    view.latest["tensions"] = t


@pytest.mark.parametrize(
    "margin_deg, magnitude_N, scale, red, note",
    [
        (-1e-7, 0.5, 1.0, False, "at bound"),  # the allocator holds it on its bound: no alarm
        (-4.0, 0.5, 1.0, False, "at bound"),  # outside, but within the failsafe's 5 deg
        (-6.0, 0.5, 1.0, True, "OUT OF CONE"),  # beyond what the failsafe tolerates
        (-40.0, 0.0, 0.0, False, "slack"),  # after release: a slack cable is no alarm
        (-40.0, 0.5, 0.0, False, "slack"),
    ],
)
def test_the_cone_alarm_is_the_failsafes_and_only_while_taut(margin_deg, magnitude_N, scale, red, note):
    view = full_view()
    set_cable(view, margin_deg, magnitude_N, scale)
    line = cable_line(view, 1, color=True)
    assert line.startswith("\x1b[31m") == red and line.rstrip("\x1b[0m").endswith(note), line


def test_the_alarm_follows_the_configured_margin_and_distrusts_a_bad_one():
    view = full_view(cone_margin_deg=10.0)
    set_cable(view, -6.0)
    assert "OUT OF CONE" not in cable_line(view, 1)
    view.status["config"]["cone_margin_deg"] = float("nan")  # untrusted: back to the default 5 deg
    assert "OUT OF CONE" in cable_line(view, 1)
