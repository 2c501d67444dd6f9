"""A MAVSDK 4.x (native binding) client run as its own process by test_emulator_clients.py.

Discovers the four emulated systems on the ground-station port, reads position and attitude of
vehicle 1, arms it, starts offboard with an attitude setpoint above hover thrust, checks that it
climbs, then stops streaming by tearing MAVSDK down. Prints one JSON line of what it saw.
"""

import asyncio
import json
import sys
import time

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import Attitude, OffboardAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync


async def first(gen, timeout_s: float = 5.0):
    """The first value an async-generator subscription yields."""

    async def get():
        async for value in gen:
            return value

    return await asyncio.wait_for(get(), timeout_s)


async def main(port: int) -> dict:
    out = {}
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
    deadline = time.monotonic() + 15
    systems = []
    while time.monotonic() < deadline:
        systems = await mavsdk.get_systems()
        if len({await s.get_system_id() for s in systems}) >= 4:
            break
        await asyncio.sleep(0.2)
    by_id = {await s.get_system_id(): s for s in systems}
    out["system_ids"] = sorted(by_id)
    system = by_id[1]
    telemetry, action, offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
    pos = await first(telemetry.subscribe_position())
    out["relative_altitude_m_before"] = pos.relative_altitude_m
    q = await first(telemetry.subscribe_attitude_quaternion())
    out["attitude_w"] = q.w
    out["flight_mode_before"] = (await first(telemetry.subscribe_flight_mode())).name
    await offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.62))
    await asyncio.sleep(1.2)  # MAVSDK streams at 20 Hz: PX4 wants a fresh stream before OFFBOARD
    await action.arm()
    await offboard.start()
    await asyncio.sleep(1.2)  # the next heartbeat carries the new mode
    out["flight_mode_offboard"] = (await first(telemetry.subscribe_flight_mode())).name
    await asyncio.sleep(1.0)
    out["relative_altitude_m_after"] = (await first(telemetry.subscribe_position())).relative_altitude_m
    out["armed"] = await first(telemetry.subscribe_armed())
    out["stopped_streaming_at"] = time.time()
    mavsdk.destroy()  # no more setpoints from here on
    return out


if __name__ == "__main__":
    print(json.dumps(asyncio.run(main(int(sys.argv[1])))), flush=True)
