"""`catenary monitor --foxglove` serves a launched mission to a Foxglove WebSocket client, and the
launch's run folder holds the same channels in mission.mcap."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import pytest
from mcap.reader import make_reader

from tests.conftest import ROOT
from tests.foxglove_client import FoxgloveClient
from tests.integration.emulator_fixtures import emulator_config, free_tcp_port
from tests.integration.test_telemetry_launch import popen, stop
from tests.unit.test_mcap_log import kept

pytestmark = pytest.mark.slow
WANTED = ("/scene", "/box/state", "/tensions", "/estimates", "/vehicle/1/state")
ENOUGH = 20  # messages per wanted topic


def test_a_foxglove_client_receives_the_scene_and_the_plottable_channels_live(tmp_path):
    cfg, ports = emulator_config(tmp_path, duration_s=5.0)
    fport, out = free_tcp_port(), tmp_path / "run"
    monitor = popen(
        "monitor", "--connect", ports["zenoh"], "--config", str(cfg), "--foxglove", "--foxglove-port", str(fport)
    )
    launch = client = None
    try:
        client = FoxgloveClient(fport, WANTED, connect_timeout_s=30.0)  # before the mission: it waits for one
        launch = subprocess.Popen(
            [sys.executable, "-m", "gcs.cli", "launch", "--config", str(cfg), "--lockstep", "--out", str(out)]
            + ["--mission-id", "fox"],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        client.pump(lambda c: all(len(c.messages[t]) >= ENOUGH for t in WANTED), timeout_s=120.0)
        launch_out, launch_err = launch.communicate(timeout=300)
    finally:
        if client is not None:
            client.close()
        if launch is not None and launch.poll() is None:
            launch.kill()
            launch.communicate()
        _, monitor_err = stop(monitor)
    assert launch.returncode == 0, launch_out[-2000:] + launch_err[-2000:]
    assert f"Foxglove live view on ws://127.0.0.1:{fport}" in monitor_err

    assert client.info is not None and client.info["name"] == "catenary"
    scene = client.advertised["/scene"]
    assert (scene["schemaName"], scene["encoding"]) == ("foxglove.SceneUpdate", "protobuf")
    assert len(client.messages["/scene"]) >= ENOUGH and all(len(p) > 100 for _, p in client.messages["/scene"])
    for topic in WANTED[1:]:
        ch = client.advertised[topic]
        assert (ch["encoding"], ch["schemaEncoding"]) == ("json", "jsonschema"), topic
        assert len(client.messages[topic]) >= ENOUGH, (topic, len(client.messages[topic]))
        for log_time, payload in client.messages[topic]:
            doc = json.loads(payload)
            assert doc["mission_id"] == "fox" and log_time == round(doc["t_s"] * 1e9), topic
    assert all(len(t["magnitude_N"]) == 2 for t in client.docs("/tensions"))

    # The run folder's mission.mcap: the same topics, the box as in mission.csv, link telemetry in.
    with open(out / "mission.mcap", "rb") as f:
        reader = make_reader(f)
        topics = {c.topic for c in reader.get_summary().channels.values()}
        box = [json.loads(m.data) for _, _, m in reader.iter_messages(topics=["/box/state"])]
        vehicle = next(json.loads(m.data) for _, _, m in reader.iter_messages(topics=["/vehicle/1/state"]))
    assert set(WANTED) | {"/link/1/health", "/vehicle/1/setpoint", "/events", "/mission/phase"} <= topics
    with open(out / "mission.csv") as f:
        rows = list(csv.DictReader(f))
    rows = kept(rows)  # the MCAP keeps ticks at MCAP_RATE_HZ
    assert len(box) == len(rows) > 100
    assert [d["p_W_m"] for d in box] == [[float(r["y_m"]), float(r["z_m"])] for r in rows]
    assert vehicle["mode"] and "armed" in vehicle
