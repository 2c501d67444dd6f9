"""One PX4's simulator link (sim_backend/hil_link.py) on loopback TCP, with a client speaking as PX4's
simulator_mavlink does: it connects, gets HIL_SENSOR, answers HIL_ACTUATOR_CONTROLS. Real PX4 on it:
tests/integration/test_px4_hil.py."""

import asyncio
import math
import socket

from pymavlink.dialects.v20 import common as mavlink2

from sim_backend.hil_link import HilLink
from sim_backend.hil_sensors import ImuReading

IMU = ImuReading((0.0, 0.0, -9.8), (0.0, 0.0, 0.0), (0.2, 0.0, 0.4), 955.0, 488.0, 11.8)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class FakePx4:
    """PX4's side: connects, reads frames, sends actuator controls."""

    def __init__(self, sysid: int = 1):
        self.mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.parser = mavlink2.MAVLink(None)
        self.got: list = []

    async def connect(self, port: int) -> None:
        self.reader, self.writer = await asyncio.open_connection("127.0.0.1", port)

    async def read_some(self) -> None:
        data = await asyncio.wait_for(self.reader.read(65536), 2.0)
        self.got += self.parser.parse_buffer(data) or []

    def controls(self, values, armed=True) -> None:
        msg = self.mav.hil_actuator_controls_encode(
            1, list(values) + [0.0] * (16 - len(values)), 129 if armed else 1, 1
        )
        self.writer.write(msg.pack(self.mav))


def run(coro):
    return asyncio.run(asyncio.wait_for(coro, 10.0))


def test_sensors_out_and_rotor_commands_back_in_lockstep():
    async def main():
        link, px4 = HilLink(0, "127.0.0.1", free_port()), FakePx4()
        await link.open()
        await px4.connect(link.port)
        await asyncio.wait_for(link.connected.wait(), 2.0)
        link.send_sensor(4000, IMU, 0x1FFF)
        await link.flush()
        await px4.read_some()
        (sensor,) = [m for m in px4.got if m.get_type() == "HIL_SENSOR"]
        assert sensor.time_usec == 4000 and math.isclose(sensor.zacc, -9.8, rel_tol=1e-6)
        assert not link.reply.is_set()  # cleared by the send: the world now waits for PX4's answer
        px4.controls([0.5, 0.625, 0.75, 0.875])  # exact in float32
        await asyncio.wait_for(link.reply.wait(), 2.0)
        assert link.armed and link.lockstep
        assert link.controls == (0.5, 0.625, 0.75, 0.875)
        link.close()

    run(main())


def test_hostile_controls_are_dropped_a_second_client_refused_and_a_dead_px4_stops_its_motors():
    async def main():
        link, px4, intruder = HilLink(0, "127.0.0.1", free_port()), FakePx4(), FakePx4(99)
        await link.open()
        await px4.connect(link.port)
        await asyncio.wait_for(link.connected.wait(), 2.0)
        px4.controls([0.5, 0.5, 0.5, 0.5])
        await asyncio.wait_for(link.reply.wait(), 2.0)
        link.reply.clear()
        px4.controls([math.nan, 0.5, math.inf, 0.5])
        px4.controls([7.0, -3.0, 0.5, 0.5])  # out of range: clipped to what a motor can do
        await asyncio.sleep(0.2)
        assert link.stats["bad_controls"] == 1 and link.controls == (1.0, 0.0, 0.5, 0.5)
        await intruder.connect(link.port)
        intruder.controls([1.0, 1.0, 1.0, 1.0])
        await asyncio.sleep(0.2)
        assert link.stats["extra_clients"] == 1 and link.controls == (1.0, 0.0, 0.5, 0.5)
        px4.writer.close()  # PX4's process ended
        await asyncio.wait_for(link.reply.wait(), 2.0)
        await asyncio.sleep(0.1)
        assert link.closed and link.controls == (0.0, 0.0, 0.0, 0.0)
        link.close()

    run(main())
