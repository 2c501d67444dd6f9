"""`catenary monitor --foxglove` serves a launched mission to a Foxglove WebSocket client, and the
launch's run folder holds the same channels in mission.mcap."""

from __future__ import annotations

import asyncio
import csv
import json
import struct
import subprocess
import sys
import time

import pytest
import websockets
from mcap.reader import make_reader

from tests.conftest import ROOT
from tests.integration.emulator_fixtures import emulator_config, free_tcp_port
from tests.integration.test_telemetry_launch import popen, stop

pytestmark = pytest.mark.slow
SUBPROTOCOL = "foxglove.websocket.v1"
WANTED = ("/scene", "/box/state", "/tensions", "/estimates", "/vehicle/1/state")
MESSAGE_DATA = 0x01  # binary opcode: subscription id (u32), log time (u64, ns), payload
ENOUGH = 20  # messages per wanted topic


async def foxglove_client(port: int, timeout_s: float) -> tuple[dict, dict, dict[str, list]]:
    """Connect (retrying while the server starts), subscribe to WANTED as they are advertised and
    collect (log time, payload) per topic until ENOUGH of each or ``timeout_s``."""
    end = time.monotonic() + timeout_s
    while True:
        try:
            ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], max_size=None)
            break
        except OSError:
            if time.monotonic() > end:
                raise
            await asyncio.sleep(0.2)
    info, advertised, topic_of_sub = None, {}, {}
    got: dict[str, list] = {t: [] for t in WANTED}
    async with ws:
        assert ws.subprotocol == SUBPROTOCOL
        while any(len(v) < ENOUGH for v in got.values()) and time.monotonic() < end:
            try:
                frame = await asyncio.wait_for(ws.recv(), max(0.1, end - time.monotonic()))
            except asyncio.TimeoutError:
                break
            if isinstance(frame, bytes):
                assert frame[0] == MESSAGE_DATA
                sub, log_time = struct.unpack_from("<IQ", frame, 1)
                got[topic_of_sub[sub]].append((log_time, frame[13:]))
                continue
            doc = json.loads(frame)
            if doc["op"] == "serverInfo":
                info = doc
            elif doc["op"] == "advertise":
                subs = []
                for ch in doc["channels"]:
                    advertised[ch["topic"]] = ch
                    if ch["topic"] in WANTED:
                        topic_of_sub[ch["id"]] = ch["topic"]
                        subs.append({"id": ch["id"], "channelId": ch["id"]})
                if subs:
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
    return info, advertised, got


def test_a_foxglove_client_receives_the_scene_and_the_plottable_channels_live(tmp_path):
    cfg, ports = emulator_config(tmp_path, duration_s=5.0)
    fport, out = free_tcp_port(), tmp_path / "run"
    monitor = popen(
        "monitor", "--connect", ports["zenoh"], "--config", str(cfg), "--foxglove", "--foxglove-port", str(fport)
    )
    launch = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", "launch", "--config", str(cfg), "--lockstep", "--out", str(out)]
        + ["--mission-id", "fox"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        info, advertised, got = asyncio.run(foxglove_client(fport, timeout_s=120.0))
        launch_out, launch_err = launch.communicate(timeout=300)
    finally:
        if launch.poll() is None:
            launch.kill()
            launch.communicate()
        _, monitor_err = stop(monitor)
    assert launch.returncode == 0, launch_out[-2000:] + launch_err[-2000:]
    assert f"Foxglove live view on ws://127.0.0.1:{fport}" in monitor_err

    assert info is not None and info["name"] == "catenary"
    assert (
        advertised["/scene"]["schemaName"] == "foxglove.SceneUpdate" and advertised["/scene"]["encoding"] == "protobuf"
    )
    for topic in ("/box/state", "/tensions", "/estimates", "/vehicle/1/state"):
        assert advertised[topic]["encoding"] == "json" and advertised[topic]["schemaEncoding"] == "jsonschema"
        assert len(got[topic]) >= ENOUGH, (topic, len(got[topic]))
        for log_time, payload in got[topic]:
            doc = json.loads(payload)
            assert doc["mission_id"] == "fox" and log_time == round(doc["t_s"] * 1e9), topic
    assert len(got["/scene"]) >= ENOUGH and all(len(p) > 100 for _, p in got["/scene"])
    tensions = [json.loads(p) for _, p in got["/tensions"]]
    assert all(len(t["magnitude_N"]) == 2 for t in tensions)

    # The run folder's mission.mcap: the same topics, the box as in mission.csv, link telemetry in.
    with open(out / "mission.mcap", "rb") as f:
        reader = make_reader(f)
        topics = {c.topic for c in reader.get_summary().channels.values()}
        box = [json.loads(m.data) for _, _, m in reader.iter_messages(topics=["/box/state"])]
        vehicle = next(json.loads(m.data) for _, _, m in reader.iter_messages(topics=["/vehicle/1/state"]))
    assert set(WANTED) | {"/link/1/health", "/vehicle/1/setpoint", "/events", "/mission/phase"} <= topics
    with open(out / "mission.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(box) == len(rows) > 100
    assert [d["p_W_m"] for d in box] == [[float(r["y_m"]), float(r["z_m"])] for r in rows]
    assert vehicle["mode"] and "armed" in vehicle
