"""The MAVSDK-backed vehicle link against `catenary emulate` (its own process, loopback, free ports).

The mission over this link is flown in test_launch.py (parametrized over the backend).
"""

import asyncio
import math
import time

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import Attitude, OffboardAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from pymavlink.dialects.v20 import common as mavlink2

from gcs.config import ConfigError, load_config
from gcs.core.frames import planar_angle_to_q_ned_frd
from gcs.flight.wiring import make_links
from tests.integration.emulator_fixtures import MavClient, emulator_config, running_emulator
from vehicle_bridge.link import CommandError
from vehicle_bridge.mavsdk_link import MavsdkLink
from vehicle_bridge.urls import mavsdk_url, parse_url

pytestmark = pytest.mark.slow
LEVEL = planar_angle_to_q_ned_frd(0.0)


def test_mavsdk_link_refuses_what_it_cannot_do(tmp_path):
    with pytest.raises(ValueError, match="signing"):
        MavsdkLink("udpin:127.0.0.1:14540", sysid=1, key=bytes(32))
    assert mavsdk_url(parse_url("/dev/ttyACM0:57600")) == "serial:///dev/ttyACM0:57600"
    # A config asking for both stops with one line (launch prints it and exits 2).
    cfg, _ = emulator_config(tmp_path, extra=f'[links]\nbackend = "mavsdk"\nsigning_key_hex = "{"ab" * 32}"\n')
    with pytest.raises(ConfigError, match="links: the MAVSDK link cannot sign"):
        make_links(load_config(cfg), None)


async def stream(link: MavsdkLink, thrust: float, duration_s: float, period_s: float = 0.02) -> None:
    for _ in range(round(duration_s / period_s)):
        link.send_attitude(LEVEL, thrust)
        await asyncio.sleep(period_s)


async def until(cond, timeout_s: float) -> float:
    """Seconds until ``cond()`` holds (polled every 10 ms); fails the test after ``timeout_s``."""
    t0 = time.monotonic()
    while not cond():
        assert time.monotonic() - t0 < timeout_s, "timed out"
        await asyncio.sleep(0.01)
    return time.monotonic() - t0


def read_param(ports, sysid: int, name: str) -> float:
    """The vehicle's own value, asked on its ground-station link (pymavlink, not MAVSDK)."""
    client = MavClient(ports["gcs_send"], ports["gcs_bind"] + sysid - 1)
    try:
        client.send(client.mav.param_request_read_encode(sysid, 1, name.encode(), -1))
        return client.wait("PARAM_VALUE", 3.0, lambda m: m.param_id == name).param_value
    finally:
        client.close()


async def fly(ports):
    # Two links (one Mavsdk each) in one process: vehicle 1 speaks to our port, we speak to vehicle 2's.
    one = MavsdkLink(f"udpin:127.0.0.1:{ports['api_send']}", sysid=1)
    two = MavsdkLink(f"udpout:127.0.0.1:{ports['api_bind'] + 1}", sysid=2)
    await one.open()
    await two.open()
    try:
        assert await one.wait_heartbeat(5.0) and await two.wait_heartbeat(5.0)
        await asyncio.sleep(0.3)
        t, t2 = one.telemetry(), two.telemetry()
        assert t.sysid == 1 and t.mode == "HOLD" and not t.armed and t.sensors_healthy and t.landed_state == 1
        assert t.p_NED_m[2] == pytest.approx(-0.1, abs=0.05) and t.q_NED_FRD[0] == pytest.approx(1.0, abs=1e-3)
        assert t.battery_V == pytest.approx(16.0) and 0 < t.battery_remaining_pct <= 100
        assert t.p_NED_m[0] != t2.p_NED_m[0]  # each link sees its own vehicle (different north offsets)
        boot_ms = t.time_boot_ms
        await asyncio.sleep(0.1)
        assert one.telemetry().time_boot_ms >= boot_ms + 50  # the vehicle's clock, from LOCAL_POSITION_NED
        h = one.health()
        assert h.alive() and h.telemetry_age_s < 0.1 and h.received > 100 and math.isnan(h.packet_loss)

        await one.set_mode("OFFBOARD")  # PX4 v1.16: any mode while disarmed, without a stream too
        with pytest.raises(CommandError) as refused:
            await one.arm()  # but no ARM in OFFBOARD without a setpoint stream
        assert refused.value.result == mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
        assert await one.command(31999) == mavlink2.MAV_RESULT_UNSUPPORTED

        await two.arm()
        await until(lambda: two.telemetry().armed, 2.0)
        assert not one.telemetry().armed
        await two.disarm()
        await until(lambda: not two.telemetry().armed, 2.0)

        await one.set_param("MC_ROLL_P", 11.0)
        assert await asyncio.to_thread(read_param, ports, 1, "MC_ROLL_P") == pytest.approx(11.0)
        with pytest.raises(CommandError, match="NO_SUCH_PARAM|TIMEOUT|DOES_NOT_EXIST"):
            await one.set_param("NO_SUCH_PARAM", 1.0)

        await stream(one, 0.0, 0.5)
        await one.set_mode("OFFBOARD")
        await one.arm()
        await stream(one, 0.6, 1.5)
        t = one.telemetry()
        assert t.armed and t.mode == "OFFBOARD" and t.p_NED_m[2] < -0.3 and t.v_NED_mps[2] < -0.2  # climbing
        assert one.health().telemetry_age_s < 0.1
    finally:
        await one.close()
        await two.close()


def test_mavsdk_link_flies_a_vehicle(tmp_path):
    cfg, ports = emulator_config(tmp_path)
    with running_emulator(cfg):
        asyncio.run(fly(ports))


async def stop_streaming(ports) -> tuple[str, float, str]:
    """Vehicle 3 on our link, vehicle 4 on MAVSDK's Offboard plugin; both stop being fed at once."""
    link = MavsdkLink(f"udpin:127.0.0.1:{ports['api_send'] + 2}", sysid=3)
    await link.open()
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await mavsdk.add_any_connection(f"udpin://127.0.0.1:{ports['api_send'] + 3}")
    try:
        assert await link.wait_heartbeat(5.0)
        await link.set_param("COM_OF_LOSS_T", 0.5)
        await link.set_param("COM_OBL_RC_ACT", 4, integer=True)  # fail over to Land, not the default Hold
        feeder = asyncio.create_task(stream(link, 0.0, 30.0))  # the runtime's 50 Hz, until cancelled
        await asyncio.sleep(0.6)
        await link.set_mode("OFFBOARD")
        await link.arm()

        system = await mavsdk.first_autopilot(5.0)
        offboard, modes = OffboardAsync(system), []

        async def watch():
            async for mode in TelemetryAsync(system).subscribe_flight_mode():
                modes.append(mode.name)

        watcher = asyncio.create_task(watch())
        await offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.0))  # one call: MAVSDK repeats it by itself
        await asyncio.sleep(0.6)
        await ActionAsync(system).arm()  # PX4 fails over only when armed
        await offboard.start()
        await asyncio.sleep(1.2)
        assert link.telemetry().mode == "OFFBOARD" and modes[-1] == "OFFBOARD"

        feeder.cancel()  # the runtime stops calling send_attitude (stale state)
        failover_s = await until(lambda: link.telemetry().mode != "OFFBOARD", 3.0)  # nothing sent from here on
        await asyncio.sleep(max(0.0, 2.5 - failover_s))
        watcher.cancel()
        return link.telemetry().mode, failover_s, modes[-1]
    finally:
        await link.close()
        mavsdk.destroy()


def test_the_setpoint_stream_stops_when_send_attitude_does(tmp_path):
    """PX4's offboard-loss failsafe must see a GCS that stops computing setpoints: with this link
    the vehicle leaves OFFBOARD for Land within COM_OF_LOSS_T (+ up to a 1 Hz heartbeat to report
    it), while MAVSDK's Offboard plugin, given one setpoint and then nothing, keeps its vehicle in
    OFFBOARD by re-sending that setpoint."""
    cfg, ports = emulator_config(tmp_path)
    with running_emulator(cfg):
        mode, failover_s, plugin_mode = asyncio.run(stop_streaming(ports))
    assert mode == "LAND" and failover_s < 0.5 + 1.0 + 0.3
    assert plugin_mode == "OFFBOARD"
