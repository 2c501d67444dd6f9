"""mission.mcap: a run's channels in a file Foxglove and PlotJuggler open, read back with the mcap reader."""

from __future__ import annotations

import csv
import json
import math

import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from gcs.report.live_log import LiveRunLog
from gcs.report.mcap_log import MCAP_RATE_HZ, McapRunLog
from gcs.telemetry.foxglove_scene import BoxGeometry, SceneState
from tests.unit.test_mission_step import config
from tests.unit.test_run_folder import fly


class Both:
    def __init__(self, *observers):
        self.observers = observers

    def on_tick(self, r):
        for o in self.observers:
            o.on_tick(r)

    def on_event(self, e):
        for o in self.observers:
            o.on_event(e)


def kept(csv_rows):
    """The rows whose ticks the MCAP keeps: the first, then one at least 1 / MCAP_RATE_HZ later each."""
    out, next_t = [], None
    for row in csv_rows:
        t = float(row["t_s"])
        if next_t is None or t >= next_t - 1e-9:
            out.append(row)
            next_t = t + 1.0 / MCAP_RATE_HZ
    return out


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A whole kinematic mission streamed to mission.csv and mission.mcap."""
    folder = tmp_path_factory.mktemp("run")
    live, mcap = LiveRunLog(folder), McapRunLog(folder, config())
    rows = fly(Both(live, mcap))
    live.close()
    mcap.close()
    with open(folder / "mission.csv") as f:
        csv_rows = list(csv.DictReader(f))
    return folder / "mission.mcap", rows, csv_rows


def test_the_mcap_has_the_live_views_channels_with_their_schemas(run):
    path, rows, csv_rows = run
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    channels = {c.topic: c for c in summary.channels.values()}
    counts = {summary.channels[i].topic: n for i, n in summary.statistics.channel_message_counts.items()}
    for topic in ("/box/state", "/box/reference", "/tensions", "/estimates", "/wrench", "/mission/phase"):
        assert channels[topic].message_encoding == "json"
        s = summary.schemas[channels[topic].schema_id]
        assert s.encoding == "jsonschema" and "properties" in json.loads(s.data), topic
    scene = summary.schemas[channels["/scene"].schema_id]
    assert (scene.name, scene.encoding, channels["/scene"].message_encoding) == (
        "foxglove.SceneUpdate",
        "protobuf",
        "protobuf",
    )
    assert summary.schemas[channels["/tf"].schema_id].name == "foxglove.FrameTransform"
    # The box, scene and each vehicle at up to MCAP_RATE_HZ; the phases once each; the events.
    n = len(kept(csv_rows))
    assert counts["/box/state"] == counts["/scene"] == counts["/tf"] == counts["/vehicle/4/state"] == n
    assert counts["/mission/phase"] == len({r[1] for r in rows})
    assert counts["/events"] > 5


def test_the_box_pose_in_the_mcap_is_mission_csv_at_the_box_clock(run):
    path, _, csv_rows = run
    with open(path, "rb") as f:
        docs = [(m.log_time, json.loads(m.data)) for _, _, m in make_reader(f).iter_messages(topics=["/box/state"])]
    assert len(docs) == len(kept(csv_rows)) > 100
    for (log_time, d), row in zip(docs, kept(csv_rows)):
        assert log_time == round(float(row["t_s"]) * 1e9) and d["phase"] == row["phase"]
        assert d["p_W_m"] == pytest.approx([float(row["y_m"]), float(row["z_m"])], abs=1e-12)
        assert d["theta_rad"] == pytest.approx(float(row["theta_rad"]), abs=1e-12)


def test_the_scene_draws_the_box_at_its_pose_and_the_cables_through_their_edges(run):
    path, _, csv_rows = run
    g = BoxGeometry.of(config())
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        scenes = [(m.log_time, msg) for _, _, m, msg in reader.iter_decoded_messages(topics=["/scene"])]
    assert len(scenes) == len(kept(csv_rows))
    mid = len(scenes) // 2  # in flight: the box lifted and turning
    log_time, msg = scenes[mid]
    row = kept(csv_rows)[mid]
    ents = {e.id: e for e in msg.entities}
    assert set(ents) == {"box", "cable1", "cable2", "vehicle1", "vehicle2", "vehicle3", "vehicle4"}
    box = ents["box"].cubes[0]
    assert ents["box"].frame_id == "world" and log_time == round(float(row["t_s"]) * 1e9)
    assert (box.pose.position.y, box.pose.position.z) == pytest.approx((float(row["y_m"]), float(row["z_m"])))
    assert 2 * math.atan2(box.pose.orientation.x, box.pose.orientation.w) == pytest.approx(float(row["theta_rad"]))
    assert (box.size.x, box.size.y, box.size.z) == (g.depth_m, g.width_m, g.height_m)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        tf = [msg for _, _, m, msg in reader.iter_decoded_messages(topics=["/tf"]) if m.log_time == log_time][0]
    assert (tf.parent_frame_id, tf.child_frame_id) == ("world", "box")
    assert (tf.translation.y, tf.translation.z, tf.rotation.x) == (
        box.pose.position.y,
        box.pose.position.z,
        box.pose.orientation.x,
    )
    # Cable 1: front vehicle 1, its edge's two ends under the box, back vehicle 3.
    pts = [(p.x, p.y, p.z) for p in ents["cable1"].lines[0].points]
    v1, v3 = (ents[f"vehicle{n}"].spheres[0].pose.position for n in (1, 3))
    assert pts[0] == pytest.approx((v1.x, v1.y, v1.z)) and pts[-1] == pytest.approx((v3.x, v3.y, v3.z))
    assert (pts[0][1], pts[0][2]) == pytest.approx((float(row["v1_y_m"]), float(row["v1_z_m"])))
    # North: vehicle 1 beyond the edge's north end, 3 beyond its south end, each moved by its out-of-plane error.
    assert pts[0][0] == pytest.approx(g.depth_m / 2 + g.x_offset_m[0] + float(row["v1_out_of_plane_m"]))
    assert pts[-1][0] == pytest.approx(-g.depth_m / 2 - g.x_offset_m[0] + float(row["v3_out_of_plane_m"]))
    v2 = ents["vehicle2"].spheres[0].pose.position
    assert v2.x == pytest.approx(g.depth_m / 2 + g.x_offset_m[1] + float(row["v2_out_of_plane_m"]))
    assert pts[1][0] - pts[2][0] == pytest.approx(g.depth_m)


def test_the_scene_puts_each_contact_where_the_box_turns_it():
    state = SceneState(BoxGeometry(p1_B_m=(0.5, -0.75)))
    state.update("box/state", {"t_s": 1.0, "p_W_m": [2.0, 3.0], "theta_rad": math.pi / 2, "out_of_plane_m": 0.1})
    north_end, south_end = state.edge_W(0)
    assert north_end == pytest.approx((0.6, 2.75, 3.5)) and south_end == pytest.approx((-0.4, 2.75, 3.5))
    # What is not a number, or not a vehicle, leaves the scene as it was.
    assert state.update("box/state", {"t_s": 2.0, "p_W_m": [None, 3.0], "theta_rad": 0.0}) is None
    state.update("vehicle/9/state", {"n": 9, "p_W_m": [0.0, 0.0]})
    state.update("vehicle/1/state", {"n": True, "p_W_m": [0.0, 0.0]})
    state.update("vehicle/1/state", {"n": 2, "p_W_m": [0.0, 0.0]})
    state.update("vehicle/1/state", {"n": 1.0, "p_W_m": [0.0, 0.0]})
    assert state.vehicles == {} and state.box[1] == math.pi / 2


def test_a_run_without_a_tick_leaves_no_mcap(tmp_path):
    mcap = McapRunLog(tmp_path, config())
    mcap.close()
    assert not (tmp_path / "mission.mcap").exists()
