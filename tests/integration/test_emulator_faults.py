"""Faults in `catenary emulate`: per-link loss, latency and cuts by config; world faults at run time."""

import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from tests.integration.emulator_fixtures import MavClient, emulator_config, running_emulator

pytestmark = pytest.mark.slow

FAULTS = """
[[emulator.link_faults]]
vehicle = 2
cut_at_s = 2.0

[[emulator.link_faults]]
vehicle = 3
loss = 0.5

[[emulator.link_faults]]
vehicle = 4
latency_s = 0.3
"""


def rate(client, kind, seconds):
    client.drain()
    return sum(1 for m in client.recv(seconds) if m.get_type() == kind) / seconds


def test_link_faults_by_config(tmp_path):
    cfg, ports = emulator_config(tmp_path, extra=FAULTS)
    with running_emulator(cfg):
        c = [MavClient(ports["api_send"] + i, ports["api_bind"] + i) for i in range(4)]
        try:
            time.sleep(1.0)
            healthy, lossy = rate(c[0], "ATTITUDE", 2.0), rate(c[2], "ATTITUDE", 2.0)
            assert healthy == pytest.approx(50.0, rel=0.15)
            assert 0.3 * healthy < lossy < 0.7 * healthy  # half of the datagrams dropped
            t0 = time.monotonic()
            assert c[3].command(4, 400, 1, timeout=3.0) is not None
            assert time.monotonic() - t0 >= 0.3  # the ACK waited out the added latency
            time.sleep(max(0.0, 2.2 - (time.monotonic() - t0)))
            c[1].drain()
            assert c[1].wait("HEARTBEAT", 2.0) is None  # vehicle 2's links are cut from t = 2 s
            assert c[0].wait("HEARTBEAT", 2.0) is not None
        finally:
            for client in c:
                client.close()


def test_takeoff_then_motor_loss_at_run_time(tmp_path):
    cfg, ports = emulator_config(tmp_path)
    with running_emulator(cfg):
        v1 = MavClient(ports["api_send"], ports["api_bind"])
        world = MavClient(ports["mocap_send"], ports["base"] + 31)  # the mocap/world endpoint
        try:
            assert v1.command(1, 400, 1).result == mavlink2.MAV_RESULT_ACCEPTED
            assert v1.command(1, mavlink2.MAV_CMD_NAV_TAKEOFF).result == mavlink2.MAV_RESULT_ACCEPTED
            time.sleep(4.0)
            v1.drain()
            z_up = v1.wait("LOCAL_POSITION_NED", 2).z
            assert z_up < -1.0, z_up  # climbing towards MIS_TAKEOFF_ALT = 2.5 m (NED z is down)
            ack = world.command(200, mavlink2.MAV_CMD_USER_1, 3, 1)  # motor loss on vehicle 1
            assert ack is not None and ack.result == mavlink2.MAV_RESULT_ACCEPTED
            time.sleep(1.0)
            v1.drain()
            assert v1.wait("LOCAL_POSITION_NED", 2).z > z_up + 0.5  # it falls
        finally:
            v1.close()
            world.close()
