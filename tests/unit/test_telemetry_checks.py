"""The monitor's checks: fake, replayed or malformed samples are suspect, never the mission's data or alerts."""

import collections
import json

import pytest
from hypothesis import given
from hypothesis import strategies as st

from gcs.telemetry import schema
from gcs.telemetry.checks import CHECKS, MAX_JUMP, RESYNC, SeqCheck
from gcs.telemetry.encoding import MAX_PAYLOAD_BYTES, decode, encode
from gcs.telemetry.monitor_view import MissionView, render
from tests.conftest import ROOT

MISSION = "m1"


def event(seq: int, kind: str = "failsafe", text: str = "vehicle 2: battery low", mission=MISSION) -> dict:
    doc = {**schema.envelope(seq, 10.0, 1.7e9, mission), "kind": kind, "text": text, "vehicle": 2}
    return doc


def alerts(view: MissionView) -> list[str]:
    return [d["text"] for _, d in view.events if d["kind"] == "failsafe"]


def live_view() -> MissionView:
    """A view that has its first status (no recent events): events are checked as they come."""
    view = MissionView(MISSION)
    assert view.on_status(status(recent_events=[]), "gcs-zid") is None
    return view


def test_the_missions_own_stream_passes_and_gaps_count_as_losses():
    view = live_view()
    for seq in (1, 2, 3, 7, 8):
        assert view.on_sample("events", event(seq)) is None
    assert view.missed == {"events": 3} and not view.suspect_counts
    assert len(alerts(view)) == 5


@pytest.mark.parametrize(
    "doc, check",
    [
        (event(1, text="FAKE: replayed"), "seq_back"),
        (event(4, text="FAKE: replayed"), "seq_repeat"),
        (event(2, text="FAKE: backwards"), "seq_back"),
        (event(4 + MAX_JUMP + 1, text="FAKE: far ahead"), "seq_jump"),
        (event(5, text="FAKE: other mission", mission="rogue"), "foreign_mission"),
        ({**event(5, text="FAKE: typed"), "vehicle": "two"}, "schema"),
        ({**event(5, text="FAKE: no seq"), "seq": None}, "schema"),
        ({**event(5, text="FAKE: seq 0"), "seq": 0}, "schema"),
        ({**event(5, text="FAKE: version"), "schema": 99}, "schema"),
        ("not a document", "schema"),
    ],
)
def test_a_fake_is_suspect_and_never_a_mission_alert(doc, check):
    view = live_view()
    for seq in range(1, 5):
        view.on_sample("events", event(seq))
    before = alerts(view)
    suspect = view.on_sample("events", doc)
    assert suspect is not None and suspect.check == check
    assert alerts(view) == before and view.latest["events"]["seq"] == 4  # nothing of it was taken
    assert view.suspect_counts == {check: 1}
    text = "\n".join(render(view, "tcp/127.0.0.1:1"))
    assert "SUSPECT 1 " in text and check in text
    mission_lines = [line for line in text.splitlines() if "SUSPECT" not in line and "suspect " not in line]
    assert not any("FAKE" in line for line in mission_lines)
    # After the fake, the mission's own stream goes on as before.
    assert view.on_sample("events", event(5)) is None and len(alerts(view)) == 5


def test_samples_without_a_mission_id_pass_the_truth_publishes_none():
    view = live_view()
    assert view.on_sample("truth/events", event(1, mission=None)) is None
    assert view.latest["truth/events"]["seq"] == 1


def test_undocumented_keys_and_vehicle_numbers_are_suspect_and_bounded():
    view = MissionView(MISSION)
    for n in range(1000):
        body = {**schema.envelope(1, 1.0, 1.0, MISSION), "kind": "x", "text": "y", "vehicle": None}
        assert view.on_sample(f"vehicle/{n + 5}/state", body).check == "schema"
    assert view.suspect_counts["schema"] == 1000
    assert len(view.invalid) <= 32 and view.latest == {}


def test_a_second_mission_announcing_itself_is_suspect_until_this_one_ends():
    view = MissionView(MISSION)
    view.on_alive("alive/gcs", True)
    assert view.flag_mission("rogue-9999").check == "second_mission"
    view.on_alive("alive/gcs", False)
    assert view.flag_mission("next-mission") is None  # after the end: the next mission, no conflict
    assert view.suspect_counts == {"second_mission": 1}


def status(mission=MISSION, **changes) -> dict:
    doc = {
        "schema": schema.VERSION,
        "mission_id": mission,
        "phase": "track",
        "t_mission_s": 1.0,
        "config": {},
        "health": {},
        "keys": ["box/state"],
        "recent_events": [event(1, text="from status")],
        "started_unix_s": 1.0,
        "wall_s": 2.0,
    }
    return {**doc, **changes}


def test_a_fake_racing_the_first_event_is_caught_once_the_status_anchors_the_seq():
    view = MissionView(MISSION)
    assert view.on_sample("events", event(1, text="FAKE: first")) is None  # held, not shown
    assert view.on_sample("events", event(2, kind="phase", text="stream")) is None
    assert alerts(view) == [] and view.events == collections.deque(maxlen=8)
    real = [event(1, kind="phase", text="connect"), event(2, kind="phase", text="stream")]
    assert view.on_status(status(recent_events=real), "gcs-zid") is None
    assert [d["text"] for _, d in view.events] == ["connect", "stream"]  # the GCS's own, once each
    assert view.suspect_counts == {"seq_back": 1}  # the fake, racing seq 1
    decided = [(d["text"], s and s.check) for _, d, s in view.decided]
    assert decided == [("connect", None), ("stream", None), ("FAKE: first", "seq_back")]


def test_a_flood_of_fakes_before_the_status_cannot_push_one_through():
    view = MissionView(MISSION)
    for _ in range(500):
        view.on_sample("events", event(1, text="FAKE: flood"))
    assert len(view.pending) == 50 and view.pending_dropped == 450 and alerts(view) == []
    view.on_status(status(recent_events=[event(1, kind="info", text="telemetry up")]), "gcs-zid")
    assert [d["text"] for _, d in view.events] == ["telemetry up"] and view.suspect_counts == {"seq_repeat": 50}


def test_without_a_status_held_events_are_checked_when_released():
    view = MissionView(MISSION)
    view.on_sample("events", event(1))
    view.release_pending()
    assert alerts(view) == ["vehicle 2: battery low"]
    assert view.on_sample("events", event(2)) is None and len(alerts(view)) == 2  # no longer held


def test_status_from_a_second_source_or_naming_another_mission_is_suspect():
    view = MissionView(MISSION)
    assert view.on_status(status(), "gcs-zid") is None
    assert view.status_source == "gcs-zid" and alerts(view) == ["from status"]
    forged = status(recent_events=[event(2, text="FAKE: from a forged status")], phase="failsafe")
    assert view.on_status(forged, "rogue-zid").check == "status_conflict"
    assert view.on_status(status(mission="other"), "gcs-zid").check == "status_conflict"
    assert view.status["phase"] == "track" and alerts(view) == ["from status"]


@pytest.mark.parametrize(
    "data",
    [
        b'{"seq": NaN}',
        b'{"seq": Infinity}',
        b'{"seq": -Infinity}',
        b'{"x": 1e999}',
        b"[" * 100_000 + b"]" * 100_000,
        b'{"text": "' + b"a" * MAX_PAYLOAD_BYTES + b'"}',
        b"\xff\xfe",
        b"",
    ],
)
def test_decode_refuses_what_encode_never_writes(data):
    with pytest.raises(ValueError):
        decode(data)


def test_undecodable_payloads_are_suspect():
    view = live_view()
    assert view.on_undecodable("tensions", "NaN is not JSON").check == "schema"
    assert view.invalid == {"tensions": ["tensions: NaN is not JSON"]}


@given(st.lists(st.integers(1, 50), min_size=1, max_size=200))
def test_seq_check_takes_each_seq_at_most_once_and_only_forward(seqs):
    check, taken = SeqCheck(), []
    for s in seqs:
        if check.check("k", s) is None:
            taken.append(s)
    assert taken == sorted(set(taken))  # strictly increasing: no repeat, no regression got through
    assert check.missed["k"] == taken[-1] - taken[0] + 1 - len(taken)


def test_a_stream_that_really_jumped_is_followed_again_after_a_few_samples():
    check = SeqCheck()
    assert check.check("k", 1) is None
    far = 1 + MAX_JUMP + 100
    results = [check.check("k", far + i) for i in range(RESYNC + 1)]
    assert all(r is not None and r.check == "seq_jump" for r in results[: RESYNC - 1])
    assert results[RESYNC - 1] is None and results[RESYNC] is None


def test_encoded_documents_decode_to_themselves():
    doc = event(3)
    assert decode(encode(doc)) == doc == json.loads(encode(doc))


def test_docs_list_every_check_and_the_envelopes_mission_id():
    doc = (ROOT / "docs/telemetry.md").read_text()
    section = doc[doc.index("### What the monitor trusts") :]
    assert [c for c in CHECKS if f"| `{c}` |" not in section] == []
    assert all(f"| `{f}` |" in doc for f in schema.ENVELOPE_OPTIONAL)
