"""The pymavlink vehicle link against `catenary emulate` (its own process, loopback, free ports)."""

import asyncio
import os
import socket

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs.core.frames import planar_angle_to_q_ned_frd
from tests.integration.emulator_fixtures import emulator_config, running_emulator
from vehicle_bridge.codec import pack
from vehicle_bridge.link import CommandError
from vehicle_bridge.mavlink_link import MavlinkLink
from vehicle_bridge.urls import parse_url

pytestmark = pytest.mark.slow
LOSSY = """
[[emulator.link_faults]]
vehicle = 3
loss = 0.3
"""


def test_urls():
    assert parse_url("udpin:0.0.0.0:14540").kind == "udpin"
    assert parse_url("udpout:10.0.0.2:14580").port == 14580
    assert parse_url("tcp:127.0.0.1:5760").kind == "tcp"
    assert parse_url("/dev/ttyACM0:921600") == parse_url("serial:/dev/ttyACM0,921600")
    assert parse_url("/dev/ttyUSB0").port == 57600 and parse_url("/dev/ttyUSB0").kind == "serial"
    with pytest.raises(ValueError, match="Windows"):
        parse_url("COM3:57600")
    with pytest.raises(ValueError, match="expected"):
        parse_url("udpin:nowhere")


async def fly(ports):
    link = MavlinkLink(f"udpin:127.0.0.1:{ports['api_send']}", sysid=1)
    lossy = MavlinkLink(f"udpin:127.0.0.1:{ports['api_send'] + 2}", sysid=3)
    await link.open()
    await lossy.open()
    try:
        assert await link.wait_heartbeat(5.0)
        await asyncio.sleep(1.0)
        t = link.telemetry()
        assert t.mode == "HOLD" and not t.armed and t.sensors_healthy
        assert t.p_NED_m[2] == pytest.approx(-0.1, abs=0.05) and t.q_NED_FRD[0] == pytest.approx(1.0, abs=1e-3)
        await link.set_mode("OFFBOARD")  # PX4 v1.16: any mode while disarmed, without a stream too
        with pytest.raises(CommandError) as refused:
            await link.arm()  # but no ARM in OFFBOARD without a setpoint stream
        assert refused.value.result == mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
        q = planar_angle_to_q_ned_frd(0.0)
        for _ in range(25):
            link.send_attitude(q, 0.0)
            await asyncio.sleep(0.05)
        await link.set_mode("OFFBOARD")
        await link.arm()
        for _ in range(30):
            link.send_attitude(q, 0.6)
            await asyncio.sleep(0.05)
        assert link.telemetry().armed and link.telemetry().p_NED_m[2] < -0.3
        h = link.health()
        assert h.alive() and h.telemetry_age_s < 0.2 and h.packet_loss < 0.01 and not h.duplicate_sysid
        assert 0.15 < lossy.health().packet_loss < 0.45  # 30 % of vehicle 3's datagrams dropped
        # A second source claiming sysid 1 is noticed.
        mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for _ in range(3):
                s.sendto(mav.heartbeat_encode(2, 12, 0, 0, 3).pack(mav), ("127.0.0.1", ports["api_send"]))
                await asyncio.sleep(0.05)
        assert link.health().duplicate_sysid
    finally:
        await link.close()
        await lossy.close()


def test_mavlink_link_flies_a_vehicle(tmp_path):
    cfg, ports = emulator_config(tmp_path, extra=LOSSY)
    with running_emulator(cfg):
        asyncio.run(fly(ports))


def test_serial_link_over_a_pseudo_terminal():
    """A serial device (here a pty: a real tty, nothing attached): frames both ways, GCS heartbeat included."""
    master, slave = os.openpty()
    os.set_blocking(master, False)
    vehicle = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs_side = mavlink2.MAVLink(None)

    async def received(kind, timeout_s=2.0):
        end = asyncio.get_running_loop().time() + timeout_s
        while asyncio.get_running_loop().time() < end:
            try:
                for m in gcs_side.parse_buffer(os.read(master, 4096)) or []:
                    if m.get_type() == kind:
                        return m
            except BlockingIOError:
                await asyncio.sleep(0.01)
        return None

    async def run():
        link = MavlinkLink(f"{os.ttyname(slave)}:115200", sysid=1)
        await link.open()
        try:
            os.write(master, pack(vehicle, vehicle.heartbeat_encode(2, 12, 128 | 1, 6 << 16, 4)))
            assert await link.wait_heartbeat(2.0)
            assert link.telemetry().armed and link.telemetry().mode == "OFFBOARD"
            assert (await received("HEARTBEAT")).type == mavlink2.MAV_TYPE_GCS
            link.send_attitude(planar_angle_to_q_ned_frd(0.1), 0.42)
            sp = await received("SET_ATTITUDE_TARGET")
            assert sp.target_system == 1 and abs(sp.thrust - 0.42) < 1e-6
        finally:
            await link.close()

    try:
        asyncio.run(run())
    finally:
        os.close(master)
        os.close(slave)
