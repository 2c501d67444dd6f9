"""One vehicle over MAVLink 2 with pymavlink's generated codec on our own asyncio transport.

Sends a GCS heartbeat at 1 Hz, runs the command protocol (ACK matching, retries with the
confirmation counter, timeouts), streams SET_ATTITUDE_TARGET, decodes telemetry into a typed
``VehicleTelemetry``, and keeps link health: heartbeat and telemetry age, packet loss from sequence
numbers, malformed input, and two sources answering with the vehicle's sysid.
"""

from __future__ import annotations

import asyncio
import logging
import math
import os
import struct
import time

# The development dialect: common (identical messages, CRCs and signing) plus CURRENT_MODE (436),
# which PX4 v1.16 streams on request and sends at once on a mode change.
from pymavlink.dialects.v20 import development as mavlink2

from vehicle_bridge.codec import pack
from vehicle_bridge.commands import AUTOPILOT, RATES_IGNORED, CommandVerbs
from vehicle_bridge.decode import AUTOPILOT_KINDS, apply_message
from vehicle_bridge.link import CommandError, LinkHealth, VehicleTelemetry
from vehicle_bridge.serial_port import open_serial
from vehicle_bridge.signing import enable_signing, is_signed_v2, unknown, verified
from vehicle_bridge.urls import parse_url

log = logging.getLogger("catenary.link")


def _param_name(raw) -> str:
    return (raw.decode(errors="replace") if isinstance(raw, bytes) else str(raw)).split("\x00")[0]


def _param_float(value: float, param_type: int) -> float:
    """A PARAM_VALUE's value as a number (bytewise-decoded for PX4's integer types)."""
    if param_type in (
        mavlink2.MAV_PARAM_TYPE_INT32,
        mavlink2.MAV_PARAM_TYPE_UINT32,
        mavlink2.MAV_PARAM_TYPE_INT8,
        mavlink2.MAV_PARAM_TYPE_UINT8,
        mavlink2.MAV_PARAM_TYPE_INT16,
        mavlink2.MAV_PARAM_TYPE_UINT16,
    ):
        return float(struct.unpack("<i", struct.pack("<f", value))[0])
    return float(value)


class MavlinkLink(asyncio.DatagramProtocol, CommandVerbs):
    """A ``VehicleLink`` for one vehicle (sysid) reached at ``url``."""

    def __init__(
        self,
        url: str,
        sysid: int,
        gcs_sysid: int = 255,
        gcs_compid: int = mavlink2.MAV_COMP_ID_MISSIONPLANNER,
        key: bytes | None = None,
        tlog_path=None,
    ):
        self.url, self.sysid = parse_url(url), sysid
        # A .tlog: every frame in and out, each after its 8-byte big-endian time in us since the epoch
        # (the format pymavlink, MAVProxy, MAVExplorer and QGroundControl read).
        self._tlog = open(tlog_path, "wb") if tlog_path else None
        # Signatures checked before pymavlink touches its stream timestamps (vehicle_bridge.signing).
        self.mav = verified(mavlink2)(None, srcSystem=gcs_sysid, srcComponent=gcs_compid)
        self.mav.robust_parsing = True
        if key:
            enable_signing(self.mav, key, link_id=3)
        self._telemetry = VehicleTelemetry(sysid)
        self._transport = None
        self._writer = None
        self._serial_fd: int | None = None
        self._tx_dropped = 0
        # udpin: where the vehicle speaks from, latched on its first valid (with a key: signed) frame,
        # as PX4 latches its partner; nothing redirects it afterwards.
        self._peer = None if self.url.kind == "udpin" else (self.url.host, self.url.port)
        self._tasks: list[asyncio.Task] = []
        self._acks: dict[int, asyncio.Future] = {}
        self._param_acks: dict[str, asyncio.Future] = {}
        self._heartbeat = asyncio.Event()
        self._last_seq: int | None = None
        self._received = self._lost = self._malformed = self._unsigned = self._foreign = 0
        self._sources: dict[tuple, float] = {}

    # -- transport ------------------------------------------------------------------------------
    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        u = self.url
        if u.kind == "udpin":
            await loop.create_datagram_endpoint(lambda: self, local_addr=(u.host, u.port))
        elif u.kind == "udpout":
            await loop.create_datagram_endpoint(lambda: self, remote_addr=(u.host, u.port))
        elif u.kind == "serial":
            self._serial_fd = open_serial(u.host, u.port)
            loop.add_reader(self._serial_fd, self._serial_ready)
        else:
            reader, self._writer = await asyncio.open_connection(u.host, u.port)
            self._tasks.append(asyncio.create_task(self._tcp_reader(reader)))
        self._tasks.append(asyncio.create_task(self._heartbeats()))

    async def close(self) -> None:
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            try:
                await t
            except (asyncio.CancelledError, Exception):
                pass
        if self._transport is not None:
            self._transport.close()
        if self._writer is not None:
            self._writer.close()
        if self._serial_fd is not None:
            asyncio.get_running_loop().remove_reader(self._serial_fd)
            os.close(self._serial_fd)
            self._serial_fd = None
        if self._tlog is not None:
            self._tlog.close()
            self._tlog = None

    def _log_frame(self, frame: bytes) -> None:
        if self._tlog is not None:
            self._tlog.write(struct.pack(">Q", int(time.time() * 1e6)) + frame)

    def connection_made(self, transport) -> None:
        self._transport = transport

    def error_received(self, exc) -> None:
        log.debug("link %s: %s", self.url, exc)

    def datagram_received(self, data: bytes, addr) -> None:
        if self.mav.buf_len():  # a UDP datagram holds whole frames: drop a truncated leftover
            self._malformed += 1
            self.mav.buf, self.mav.buf_index = bytearray(), 0
            self.mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
        self._feed(data, addr)

    async def _tcp_reader(self, reader: asyncio.StreamReader) -> None:
        while data := await reader.read(4096):
            self._feed(data, (self.url.host, self.url.port))

    def _serial_ready(self) -> None:
        try:
            data = os.read(self._serial_fd, 4096)
        except BlockingIOError:
            return
        self._feed(data, (self.url.host, self.url.port))

    def _feed(self, data: bytes, addr) -> None:
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception:
            self._malformed += 1
            self.mav.buf, self.mav.buf_index = bytearray(), 0
            return
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                if self._unsigned_from_vehicle(msg):
                    if self._peer is not None and self.url.kind == "udpin" and addr != self._peer:
                        self._foreign += 1  # a stranger's, not our vehicle's: it says nothing of the vehicle
                    else:
                        self._unsigned += 1
                    continue
                self._malformed += 1
            elif unknown(msg):
                self._malformed += 1  # unauthenticated (vehicle_bridge.signing.unknown): never our vehicle's word
            elif msg.get_srcSystem() == self.sysid:
                if self.url.kind == "udpin":
                    if self._peer is None:
                        self._peer = addr
                        log.info("link %s: sysid %d speaks from %s:%s", self.url, self.sysid, *addr[:2])
                    elif addr != self._peer:
                        self._from_elsewhere(msg, addr)
                        continue
                self._log_frame(bytes(msg.get_msgbuf()))
                self._on_message(msg, addr)

    def _from_elsewhere(self, msg, addr) -> None:
        """Our sysid from another address than the latched one: dropped and counted; its heartbeat is
        still noted, so that health() says two sources answer with the vehicle's sysid."""
        self._foreign += 1
        if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == AUTOPILOT:
            self._sources[addr] = time.monotonic()

    def _unsigned_from_vehicle(self, bad) -> bool:
        """A frame pymavlink refused for its missing signature (we have a key), from our vehicle: kept
        apart from malformed input, so that preflight can say the vehicle does not sign (PX4 v1.16 never
        does) rather than that it is silent."""
        if getattr(bad, "reason", "") != "Invalid signature":
            return False
        data = bytes(bad.data)
        return is_signed_v2(data) is False and data[5] == self.sysid

    def _send(self, msg) -> None:
        buf = pack(self.mav, msg)
        self._log_frame(buf)
        if self._writer is not None:
            self._writer.write(buf)
        elif self._serial_fd is not None:
            try:
                os.write(self._serial_fd, buf)
            except BlockingIOError:  # the line is saturated: drop the frame, as a radio would
                self._tx_dropped += 1
        elif self._transport is not None and self._peer is not None:
            self._transport.sendto(buf, self._peer if self.url.kind == "udpin" else None)

    async def _heartbeats(self) -> None:
        while True:
            self._send(
                self.mav.heartbeat_encode(
                    mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, mavlink2.MAV_STATE_ACTIVE
                )
            )
            await asyncio.sleep(1.0)

    # -- decoding -------------------------------------------------------------------------------
    def _on_message(self, msg, addr) -> None:
        now = time.monotonic()
        if msg.get_srcComponent() == AUTOPILOT:
            seq = msg.get_seq()
            if self._last_seq is not None:
                gap = (seq - self._last_seq - 1) % 256
                self._lost += gap if gap < 128 else 0  # a large jump is a reboot or reordering, not loss
            self._last_seq = seq
            self._received += 1
        kind = msg.get_type()
        if kind in AUTOPILOT_KINDS and msg.get_srcComponent() != AUTOPILOT:
            return  # a camera or gimbal of the vehicle: not its autopilot's state
        if kind == "HEARTBEAT":
            self._sources[addr] = now
            self._heartbeat.set()
        elif kind == "PARAM_VALUE":
            fut = self._param_acks.get(_param_name(msg.param_id))
            if fut is not None and not fut.done():
                fut.set_result(_param_float(msg.param_value, msg.param_type))
        elif kind == "COMMAND_ACK":
            fut = self._acks.get(msg.command)
            if fut is not None and not fut.done() and msg.result != mavlink2.MAV_RESULT_IN_PROGRESS:
                fut.set_result(msg.result)
        self._telemetry = apply_message(self._telemetry, kind, msg, now)

    # -- the interface --------------------------------------------------------------------------
    async def command(self, command: int, *params: float, timeout_s: float = 0.5, retries: int = 5) -> int:
        """Send COMMAND_LONG until it is acknowledged; returns the MAV_RESULT (raises CommandError if none).
        Five tries: with 10 % loss each way three fail together once in 140 commands, five once in 4000."""
        p = [float(x) for x in params] + [math.nan] * (7 - len(params))
        loop = asyncio.get_running_loop()
        for confirmation in range(retries):
            fut = self._acks[command] = loop.create_future()
            self._send(self.mav.command_long_encode(self.sysid, AUTOPILOT, command, confirmation, *p))
            try:
                return await asyncio.wait_for(fut, timeout_s)
            except asyncio.TimeoutError:
                continue
            finally:
                self._acks.pop(command, None)
        raise CommandError(command, None)

    async def set_param(
        self, name: str, value: float, integer: bool = False, timeout_s: float = 0.5, retries: int = 5
    ) -> None:
        """PARAM_SET until the vehicle echoes the value in PARAM_VALUE. PX4 encodes INT32 parameters
        bytewise: the int's four bytes travel in the float field."""
        ptype = mavlink2.MAV_PARAM_TYPE_INT32 if integer else mavlink2.MAV_PARAM_TYPE_REAL32
        wire = struct.unpack("<f", struct.pack("<i", int(value)))[0] if integer else float(value)
        loop = asyncio.get_running_loop()
        for _ in range(retries):
            fut = self._param_acks[name] = loop.create_future()
            self._send(self.mav.param_set_encode(self.sysid, AUTOPILOT, name.encode(), wire, ptype))
            try:
                echoed = await asyncio.wait_for(fut, timeout_s)
            except asyncio.TimeoutError:
                continue
            finally:
                self._param_acks.pop(name, None)
            if echoed == (int(value) if integer else float(value)) or abs(echoed - value) < 1e-6 * max(1.0, abs(value)):
                return
            raise CommandError(f"PARAM_SET {name}", None, f"vehicle kept {echoed!r}")
        raise CommandError(f"PARAM_SET {name}", None)

    def send_attitude(self, q_NED_FRD, thrust_norm: float) -> None:
        self._send(
            self.mav.set_attitude_target_encode(
                0, self.sysid, AUTOPILOT, RATES_IGNORED, list(q_NED_FRD), 0.0, 0.0, 0.0, thrust_norm
            )
        )

    def telemetry(self) -> VehicleTelemetry:
        return self._telemetry

    def health(self) -> LinkHealth:
        now, t = time.monotonic(), self._telemetry
        recent = [a for a, seen in self._sources.items() if now - seen < 3.0]
        total = self._received + self._lost
        return LinkHealth(
            now - t.heartbeat_mono_s if t.heartbeat_mono_s is not None else math.inf,
            now - t.position_mono_s if t.position_mono_s is not None else math.inf,
            self._lost / total if total else 0.0,
            self._received,
            self._malformed,
            len(recent) > 1,
            self._unsigned,
            self._foreign,
        )
