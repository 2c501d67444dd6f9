"""The box pose from a motion-capture bridge over MAVLink (ATT_POS_MOCAP), with a velocity estimate.

Mocap gives pose only; the box controller needs velocity. An alpha-beta filter on the pose gives
it without differentiating raw samples: the standard estimator a mocap bridge would run.
"""

from __future__ import annotations

import asyncio
import math
import time

from pymavlink.dialects.v20 import common as mavlink2

from gcs.core.frames import q_ned_frd_to_planar_angle
from gcs.core.types import BoxState


class AlphaBeta:
    """Position and velocity from noisy, regularly sampled positions (gains for a 100 Hz pose)."""

    def __init__(self, alpha: float = 0.85, beta: float = 0.5):
        self.alpha, self.beta = alpha, beta
        self.x = self.v = None
        self.t = None

    def update(self, t_s: float, x: float) -> tuple[float, float]:
        if self.x is None or t_s <= self.t:
            self.x, self.v, self.t = x, 0.0 if self.v is None else self.v, t_s
            return self.x, self.v
        dt = t_s - self.t
        pred = self.x + self.v * dt
        r = x - pred
        self.x = pred + self.alpha * r
        self.v = self.v + self.beta * r / dt
        self.t = t_s
        return self.x, self.v


class MocapBoxSource(asyncio.DatagramProtocol):
    """Listens for ATT_POS_MOCAP from ``sysid`` on a UDP port; the latest pose is ``state``."""

    def __init__(self, host: str, port: int, sysid: int):
        self.host, self.port, self.sysid = host, port, sysid
        self.mav = mavlink2.MAVLink(None)
        self.mav.robust_parsing = True
        self.filters = [AlphaBeta(), AlphaBeta(), AlphaBeta()]
        self.state: BoxState | None = None
        self.north_m = 0.0  # NED north of the latest pose (ATT_POS_MOCAP x): out of the plane, positive north
        self.received_mono_s: float | None = None
        self.new_pose = asyncio.Event()
        self._transport = None

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        self._transport, _ = await loop.create_datagram_endpoint(lambda: self, local_addr=(self.host, self.port))

    def close(self) -> None:
        if self._transport is not None:
            self._transport.close()

    def datagram_received(self, data: bytes, addr) -> None:
        self.mav.buf, self.mav.buf_index = bytearray(), 0
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception:
            return
        for m in msgs:
            if m.get_type() == "ATT_POS_MOCAP" and m.get_srcSystem() == self.sysid:
                t = m.time_usec * 1e-6
                y, z, th = m.y, -m.z, q_ned_frd_to_planar_angle(tuple(m.q))
                # The pose as measured; only the velocities come from the filter.
                _, vy = self.filters[0].update(t, y)
                _, vz = self.filters[1].update(t, z)
                _, om = self.filters[2].update(t, th)
                self.state = BoxState(t, (y, z), th, (vy, vz), om)
                self.north_m = float(m.x)
                self.received_mono_s = time.monotonic()
                self.new_pose.set()

    def age_s(self) -> float:
        return math.inf if self.received_mono_s is None else time.monotonic() - self.received_mono_s
