"""The box pose from a motion-capture bridge over MAVLink (ATT_POS_MOCAP), with a velocity estimate.

Only the configured sender's poses count (sysid, latched address, signature with a key), and only
plausible ones (gcs.core.pose_gate); the rest are dropped and counted.

Mocap gives pose only; the box controller needs velocity. An alpha-beta filter on the pose gives
it without differentiating raw samples: the standard estimator a mocap bridge would run.
"""

from __future__ import annotations

import asyncio
import collections
import dataclasses
import logging
import math
import struct
import time
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from gcs.core.frames import q_ned_frd_to_planar_angle
from gcs.core.pose_gate import PoseGate
from gcs.core.types import BoxState
from vehicle_bridge.signing import enable_signing, is_signed_v2, verified

log = logging.getLogger("catenary.box")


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


@dataclass(frozen=True)
class BoxSourceHealth:
    """What the box source accepted and dropped (counts since it opened), for the run's summary."""

    accepted: int
    malformed: int  # not MAVLink, or a frame pymavlink could not decode
    other_system: int  # from a sysid other than the mocap's (not a pose of ours)
    other_sender: int  # datagrams from another address than the latched one
    unsigned: int  # signing on: an unsigned frame
    bad_signature: int  # signing on: signed, but not with our key (or replayed)
    non_finite: int
    quaternion_norm: int
    stamp_not_increasing: int
    stamp_step: int
    clock_drift: int
    position_jump: int
    angle_jump: int
    peer: str | None  # the latched sender, "host:port"

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


class MocapBoxSource(asyncio.DatagramProtocol):
    """Listens for ATT_POS_MOCAP from ``sysid`` on a UDP port; the latest accepted pose is ``state``.

    A pose is accepted only from the mocap's sysid and from the sender address latched on the first
    accepted pose; with ``key`` only if signed with it (verified before any signing state changes,
    vehicle_bridge.signing); and only if ``gate`` (gcs.core.pose_gate) finds it plausible. Everything
    else is dropped and counted (``health()``), never fed to the velocity filter.
    """

    def __init__(
        self,
        host: str,
        port: int,
        sysid: int,
        key: bytes | None = None,
        gate: PoseGate | None = None,
        tlog_path=None,
    ):
        """``tlog_path``: every accepted pose's frame is also written there, after its 8-byte big-endian
        time in us since the epoch (a .tlog: a MAVLink replay then shows the payload too)."""
        self.host, self.port, self.sysid = host, port, sysid
        self._tlog = open(tlog_path, "wb") if tlog_path else None
        self.mav = verified(mavlink2)(None)
        self.mav.robust_parsing = True
        if key:
            enable_signing(self.mav, key, link_id=0)
        self.gate = gate or PoseGate()
        self.filters = [AlphaBeta(), AlphaBeta(), AlphaBeta()]
        self.state: BoxState | None = None
        self.north_m = 0.0  # NED north of the latest pose (ATT_POS_MOCAP x): out of the plane, positive north
        self.received_mono_s: float | None = None
        self.new_pose = asyncio.Event()
        self.peer: tuple | None = None
        self._dropped = collections.Counter()
        self._transport = None

    def follow_source_clock(self) -> None:
        """Lockstep: the source's stamps run ahead of the local clock by design (bounded per step)."""
        self.gate.follow_source_clock = True

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        self._transport, _ = await loop.create_datagram_endpoint(lambda: self, local_addr=(self.host, self.port))

    def close(self) -> None:
        if self._transport is not None:
            self._transport.close()
        if self._tlog is not None:
            self._tlog.close()
            self._tlog = None

    def datagram_received(self, data: bytes, addr) -> None:
        if self.peer is not None and addr != self.peer:
            self._dropped["other_sender"] += 1  # not even parsed
            return
        self.mav.buf, self.mav.buf_index = bytearray(), 0
        self.mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception:
            self._dropped["malformed"] += 1
            return
        if self.mav.buf_len():  # a UDP datagram holds whole frames: the rest is truncated or garbage
            self._dropped["malformed"] += 1
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                self._bad(m)
            elif m.get_srcSystem() != self.sysid:
                self._dropped["other_system"] += 1
            elif m.get_type() == "ATT_POS_MOCAP":
                self._pose(m, addr)

    def _bad(self, bad) -> None:
        if getattr(bad, "reason", "") == "Invalid signature":
            signed = is_signed_v2(bytes(bad.data))
            self._dropped["bad_signature" if signed else "unsigned"] += 1
        else:
            self._dropped["malformed"] += 1

    def _pose(self, m, addr) -> None:
        now = time.monotonic()
        t, q = m.time_usec * 1e-6, tuple(m.q)
        if self.gate.check(t, now, (m.x, m.y, m.z), q) is not None:
            return
        if self.peer is None:
            self.peer = addr  # the first accepted pose fixes the sender
            log.info("box pose from %s:%s (sysid %d)", addr[0], addr[1], self.sysid)
        y, z, th = m.y, -m.z, q_ned_frd_to_planar_angle(q)
        # The pose as measured; only the velocities come from the filter.
        _, vy = self.filters[0].update(t, y)
        _, vz = self.filters[1].update(t, z)
        _, om = self.filters[2].update(t, th)
        self.state = BoxState(t, (y, z), th, (vy, vz), om)
        self.north_m = float(m.x)
        self.received_mono_s = now
        if self._tlog is not None:
            self._tlog.write(struct.pack(">Q", int(time.time() * 1e6)) + bytes(m.get_msgbuf()))
        self.new_pose.set()

    def health(self) -> BoxSourceHealth:
        d = self._dropped
        return BoxSourceHealth(
            accepted=self.gate.accepted,
            malformed=d["malformed"],
            other_system=d["other_system"],
            other_sender=d["other_sender"],
            unsigned=d["unsigned"],
            bad_signature=d["bad_signature"],
            **self.gate.counts,
            peer=None if self.peer is None else f"{self.peer[0]}:{self.peer[1]}",
        )

    def age_s(self) -> float:
        return math.inf if self.received_mono_s is None else time.monotonic() - self.received_mono_s
