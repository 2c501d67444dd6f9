"""The monitor's Foxglove view: a real foxglove-sdk server on a free loopback port and a WebSocket
client; what the monitor's checks refuse never reaches it."""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
import time

import pytest

from gcs.config import TelemetryConfig
from gcs.telemetry.foxglove_live import FoxgloveLive
from gcs.telemetry.monitor import Monitor
from gcs.telemetry.monitor_view import MissionView
from tests.conftest import ROOT
from tests.foxglove_client import FoxgloveClient
from tests.integration.emulator_fixtures import free_tcp_port

MISSION = "m1"


def box_state(seq: int, phase: str = "track") -> dict:
    return {
        "schema": 1,
        "seq": seq,
        "t_s": 10.0 + 0.02 * seq,
        "wall_s": 1.7e9,
        "mission_id": MISSION,
        "t_mission_s": 0.02 * seq,
        "phase": phase,
        "p_W_m": [0.1, 2.5],
        "theta_rad": 0.05,
        "v_W_mps": [0.0, 0.0],
        "omega_radps": 0.0,
        "pos_err_m": 0.001,
        "theta_err_rad": 0.0,
        "out_of_plane_m": 0.0,
    }


@pytest.fixture
def served():
    live = FoxgloveLive(port=free_tcp_port())
    client = FoxgloveClient(live.server.port, ["/box/state", "/scene"], connect_timeout_s=5.0)
    yield live, client
    client.close()
    live.stop()


def test_the_server_advertises_json_and_scene_channels_and_sends_what_is_logged(served):
    live, client = served
    seq, end = 0, time.monotonic() + 10.0
    while time.monotonic() < end and not (client.messages["/box/state"] and client.messages["/scene"]):
        seq += 1
        live.log("box/state", box_state(seq))
        client.pump(timeout_s=0.05)
    assert client.subprotocol == "foxglove.sdk.v1" and client.info is not None and client.info["name"] == "catenary"
    box, scene = client.advertised["/box/state"], client.advertised["/scene"]
    assert (box["encoding"], box["schemaEncoding"]) == ("json", "jsonschema")
    assert json.loads(box["schema"])["properties"]["p_W_m"]["type"] == "array"
    assert (scene["encoding"], scene["schemaName"]) == ("protobuf", "foxglove.SceneUpdate")
    log_time, payload = client.messages["/box/state"][-1]
    doc = json.loads(payload)
    assert doc["phase"] == "track" and log_time == round(doc["t_s"] * 1e9)


def test_a_sample_the_monitors_checks_refuse_never_reaches_the_view(served):
    live, client = served
    args = argparse.Namespace(once=False, json=False, record=None, timeout=30.0)
    monitor, view = Monitor(TelemetryConfig(), ["tcp/127.0.0.1:1"], args, live), MissionView(MISSION)
    seq, end = 2, time.monotonic() + 10.0  # from seq 3: a forged seq 1 goes back
    while time.monotonic() < end and not client.subscribed("/box/state"):  # the channel appears with its first sample
        seq += 1
        view.on_sample("box/state", box_state(seq))
        monitor._decided(view)
        client.pump(timeout_s=0.05)
    subscribed_at = seq
    got = lambda c: any(d["seq"] > subscribed_at for d in c.docs("/box/state"))  # noqa: E731
    while time.monotonic() < end and not got(client):
        for doc in (
            box_state(seq, phase="FORGED"),  # repeats the last seq
            box_state(1, phase="FORGED"),  # goes back
            dict(box_state(seq + 1, phase="FORGED"), mission_id="other"),  # another mission's
            dict(box_state(seq + 1, phase="FORGED"), p_W_m="here"),  # fails the schema
        ):
            view.on_sample("box/state", doc)
        seq += 1
        view.on_sample("box/state", box_state(seq))
        monitor._decided(view)
        client.pump(got, timeout_s=0.05)
    assert got(client)
    assert {d["phase"] for d in client.docs("/box/state")} == {"track"}
    assert {"seq_repeat", "seq_back", "foreign_mission", "schema"} <= set(view.suspect_counts)


def test_a_taken_port_is_one_line_naming_it_before_anything_starts():
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        proc = subprocess.run(
            [sys.executable, "-m", "gcs.cli", "monitor", "--foxglove", "--foxglove-port", str(port)],
            capture_output=True,
            text=True,
            timeout=60,
            cwd=ROOT,
        )
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert lines[0].startswith("catenary monitor: error: --foxglove-port ") and "in use" in lines[0], lines[0]
