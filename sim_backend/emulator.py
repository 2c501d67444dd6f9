"""`catenary emulate`: the full plant behind four PX4-like MAVLink 2 endpoints and a mocap source.

Adapter module (sockets, clocks, logging). Each vehicle i (sysid i + 1) has PX4 SITL's two links:
the API link binds ``api_bind_base + i`` and sends to ``api_send_base + i``, the ground-station link
binds ``gcs_bind_base + i`` and sends to ``gcs_send_port``; each then replies to the first peer that
wrote a valid frame to it, latched once as PX4 does.
The box pose is published as ATT_POS_MOCAP from its own sysid, the way a mocap bridge would.
Messages are packed and parsed with pymavlink's generated codec on our own asyncio sockets.
Bad input (garbage, wrong CRC, unknown ids, bad signatures, NaN setpoints) is counted, logged at a
bounded rate and dropped; it never stops the emulator.
"""

from __future__ import annotations

import asyncio
import collections
import logging
import math
import random
import struct
import time
from dataclasses import dataclass, field

# The development dialect: common plus CURRENT_MODE (436), which PX4 v1.16 streams (identical common messages).
from pymavlink.dialects.v20 import development as mavlink2

from gcs.config import EmulatorConfig, ExperimentConfig, with_gust_ends
from gcs.core.frames import planar_angle_to_q_ned_frd
from gcs.core.geodesy import GeoPoint, displaced
from gcs.core.px4_modes import Px4Mode
from sim_backend import px4_model as px4
from sim_backend.flight_stacks import FlightStacks
from sim_backend.plant import Plant
from vehicle_bridge.codec import pack
from vehicle_bridge.signing import enable_signing, unknown, verified

log = logging.getLogger("catenary.emulator")

# Default rates (Hz) per link; SET_MESSAGE_INTERVAL changes them per link. The ground-station link
# uses PX4's "normal" mode rates (src/modules/mavlink/mavlink_main.cpp, configure_streams_to_default);
# the API link is PX4's "onboard" mode, with attitude at 50 Hz rather than its 100-250 Hz.
API_RATES = {
    "HEARTBEAT": 1.0,
    "ATTITUDE": 50.0,
    "ATTITUDE_QUATERNION": 50.0,
    "LOCAL_POSITION_NED": 30.0,
    "GLOBAL_POSITION_INT": 10.0,
    "SYS_STATUS": 2.0,
    "EXTENDED_SYS_STATE": 5.0,
    "BATTERY_STATUS": 1.0,
    "GPS_RAW_INT": 5.0,
    "HOME_POSITION": 0.5,
    "CURRENT_MODE": 0.5,
    "ESTIMATOR_STATUS": 0.0,  # PX4 v1.16 streams it on request only (SET_MESSAGE_INTERVAL 230 accepted)
}
GCS_RATES = {
    "HEARTBEAT": 1.0,
    "ATTITUDE": 15.0,
    "ATTITUDE_QUATERNION": 10.0,
    "LOCAL_POSITION_NED": 1.0,
    "GLOBAL_POSITION_INT": 5.0,
    "SYS_STATUS": 1.0,
    "EXTENDED_SYS_STATE": 1.0,
    "BATTERY_STATUS": 0.5,
    "GPS_RAW_INT": 1.0,
    "HOME_POSITION": 0.5,
    "CURRENT_MODE": 0.5,
    "ESTIMATOR_STATUS": 0.0,
}
# PX4 v1.16 sends CURRENT_MODE when its vehicle_status is new: that is published at 2 Hz and on every
# change, so a 10 Hz request gives 2 Hz, plus a mode change within one requested period (measured on SITL).
CURRENT_MODE_REPEAT_S = 0.5
MSG_IDS = {name: getattr(mavlink2, f"MAVLINK_MSG_ID_{name}") for name in API_RATES}
MSG_IDS["AUTOPILOT_VERSION"] = mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION
# The EKF origin: PX4 sends it once when its EKF sets it, and on MAV_CMD_REQUEST_MESSAGE 49.
MSG_IDS["GPS_GLOBAL_ORIGIN"] = mavlink2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN
# ESTIMATOR_STATUS flags of PX4 v1.16's converged EKF2 (measured on SIH): 0x3ff at rest, which includes
# CONST_POS_MODE (set while the vehicle is at rest), 0x37f without it in flight.
ESTIMATOR_OK_AT_REST = 0x3FF
ESTIMATOR_OK_MOVING = ESTIMATOR_OK_AT_REST & ~mavlink2.ESTIMATOR_CONST_POS_MODE
# GPS lost (world event gps_loss): EKF2 dead-reckons for EKF2_NOAID_TOUT (5 s), then its local and global
# horizontal positions are invalid: ESTIMATOR_STATUS drops these flags (PX4 v1.16's EKF2 sets them from
# that validity) and SYS_STATUS reports XY_POSITION_CONTROL unhealthy; OFFBOARD attitude flies on.
NOAID_TIMEOUT_S = 5.0
ESTIMATOR_HORIZONTAL = (
    mavlink2.ESTIMATOR_VELOCITY_HORIZ
    | mavlink2.ESTIMATOR_POS_HORIZ_REL
    | mavlink2.ESTIMATOR_POS_HORIZ_ABS
    | mavlink2.ESTIMATOR_PRED_POS_HORIZ_REL
    | mavlink2.ESTIMATOR_PRED_POS_HORIZ_ABS
)
AUTOPILOT = mavlink2.MAV_COMP_ID_AUTOPILOT1  # each vehicle's, and the mocap source's, component
SENSORS_OK = (
    mavlink2.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink2.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink2.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mavlink2.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink2.MAV_SYS_STATUS_SENSOR_GPS
    | mavlink2.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mavlink2.MAV_SYS_STATUS_GEOFENCE
    | mavlink2.MAV_SYS_STATUS_AHRS
    | mavlink2.MAV_SYS_STATUS_PREARM_CHECK
    # PX4 reports its estimator's local position as these two (healthy once EKF2 has one)
    | mavlink2.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | mavlink2.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
)
# PX4 v1.16 without RC: the RC receiver is enabled but neither present nor healthy.
SENSORS_ENABLED = SENSORS_OK | mavlink2.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
MAX_CATCH_UP_S = 0.02  # real time: how far the plant may fall behind before it slows down instead
# What PX4 declares: PARAM_ENCODE_BYTEWISE is its INT32 parameters' bytes in the float field.
CAPABILITIES = (
    mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | mavlink2.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | mavlink2.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mavlink2.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
PX4_VERSION = (1 << 24) | (16 << 16) | (0 << 8) | mavlink2.FIRMWARE_VERSION_TYPE_OFFICIAL  # v1.16.0 release
STATUSTEXT_CHUNK = 50  # STATUSTEXT's text field; PX4 splits longer texts into chunks sharing an id
# MAVLink FTP (FILE_TRANSFER_PROTOCOL): payload = seq u16, session, opcode, size, req_opcode, burst_complete,
# padding, offset u32, data. The emulator has no files: it answers like PX4 for a file it has not.
FTP_ACK, FTP_NAK = 128, 129
FTP_TERMINATE_SESSION, FTP_RESET_SESSIONS = 1, 2
FTP_READ_FILE, FTP_WRITE_FILE, FTP_BURST_READ_FILE = 5, 7, 15
FTP_PATH_OPCODES = frozenset({3, 4, 6, 8, 9, 10, 11, 12, 13, 14})  # list, open, create, remove, ... by path
FTP_ERR_INVALID_SESSION, FTP_ERR_UNKNOWN_COMMAND, FTP_ERR_FILE_NOT_FOUND = 4, 7, 10


class RateLimitedLog:
    """Warns about a kind of bad input at most once per ``period_s`` (and counts the rest)."""

    def __init__(self, period_s: float = 2.0):
        self.period_s, self.last, self.suppressed = period_s, {}, collections.Counter()

    def warn(self, kind: str, text: str) -> None:
        now = time.monotonic()
        if now - self.last.get(kind, -math.inf) >= self.period_s:
            extra = f" ({self.suppressed[kind]} more since)" if self.suppressed[kind] else ""
            log.warning("%s%s", text, extra)
            self.last[kind], self.suppressed[kind] = now, 0
        else:
            self.suppressed[kind] += 1


@dataclass
class LinkFaults:
    loss: float = 0.0
    latency_s: float = 0.0
    jitter_s: float = 0.0
    cut_at_s: float | None = None


class Link(asyncio.DatagramProtocol):
    """One UDP socket speaking MAVLink 2 as (sysid, compid).

    A vehicle link sends to its configured ``peer`` until its first valid (with a key: signed) frame,
    then to that frame's sender for good, as PX4's MavlinkReceiver latches its UDP partner once;
    frames from any other address are then dropped and counted (``rx_other_address``; PX4 itself
    would still parse them, but nothing may redirect or command the emulated vehicle from elsewhere).
    The mocap link (``vehicle`` None) never moves: it is a bridge that sends to where it is told.
    """

    def __init__(
        self,
        emulator: "Emulator",
        name: str,
        sysid: int,
        compid: int,
        peer,
        vehicle: int | None,
        faults: LinkFaults,
        key: bytes | None,
    ):
        self.emulator, self.name, self.vehicle, self.peer, self.faults = emulator, name, vehicle, peer, faults
        self.latched = vehicle is None  # the mocap link's peer is fixed from the start
        # Signatures checked before pymavlink touches its stream timestamps (vehicle_bridge.signing).
        self.mav = verified(mavlink2)(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.transport: asyncio.DatagramTransport | None = None
        self.stats: collections.Counter = collections.Counter()
        self.rates = dict(API_RATES if name.startswith("api") else GCS_RATES) if vehicle is not None else {}
        self.next_due = {k: 0.0 for k in self.rates}
        self.current_mode_sent: tuple[tuple[int, int, int], float] | None = None  # (fields, t_s) last sent
        if key:
            self.set_key(key)

    def set_key(self, key: bytes) -> None:
        enable_signing(self.mav, key, link_id=1)

    def connection_made(self, transport) -> None:
        self.transport = transport

    def error_received(self, exc) -> None:  # e.g. ICMP port unreachable: nobody listens yet
        self.stats["send_errors"] += 1

    def cut(self) -> bool:
        return self.faults.cut_at_s is not None and self.emulator.t_s >= self.faults.cut_at_s

    def datagram_received(self, data: bytes, addr) -> None:
        self.stats["rx_datagrams"] += 1
        if self.cut() or (self.faults.loss and self.emulator.rng.random() < self.faults.loss):
            self.stats["rx_dropped_fault"] += 1
            return
        if self.latched and addr != self.peer and self.vehicle is not None:
            self.stats["rx_other_address"] += 1  # not parsed: no parser state of ours changes either
            self.emulator.badlog.warn("address", f"{self.name}: dropped a datagram from {addr[0]}:{addr[1]}")
            return
        if self.mav.buf_len():  # UDP: a frame never spans datagrams, so leftovers were truncated
            self.stats["rx_bad"] += 1
            self.mav.buf, self.mav.buf_index = bytearray(), 0
            self.mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception as exc:  # pymavlink raises on some malformed input even when robust
            self.stats["rx_bad"] += 1
            self.mav.buf, self.mav.buf_index = bytearray(), 0
            self.mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
            self.emulator.badlog.warn("parse", f"{self.name}: dropped malformed datagram ({exc})")
            return
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                reason = getattr(msg, "reason", "")
                kind = "rx_rejected_signature" if "signature" in reason.lower() else "rx_bad"
                self.stats[kind] += 1
                self.emulator.badlog.warn(kind, f"{self.name}: dropped bad data ({reason})")
                continue
            if unknown(msg):  # an unknown id is returned before any signature check: never a partner
                self.stats["rx_unknown"] += 1
                continue
            if not self.latched:
                self.peer, self.latched = addr, True
                log.info("%s: partner %s:%s", self.name, addr[0], addr[1])
            self.stats["rx_messages"] += 1
            try:
                self.emulator.on_message(self, msg)
            except Exception as exc:  # a bug or a hostile message must not stop the emulator
                self.stats["rx_handler_errors"] += 1
                self.emulator.badlog.warn("handler", f"{self.name}: {msg.get_type()} not handled: {exc!r}")

    def send(self, msg) -> None:
        if self.transport is None or self.cut():
            return
        buf = pack(self.mav, msg)  # packed first: a datagram lost on the way still used its sequence number
        if self.faults.loss and self.emulator.rng.random() < self.faults.loss:
            self.stats["tx_dropped_fault"] += 1
            return
        delay = self.faults.latency_s + (
            self.emulator.rng.random() * self.faults.jitter_s if self.faults.jitter_s else 0.0
        )
        self.stats["tx_messages"] += 1
        if delay > 0:
            asyncio.get_running_loop().call_later(delay, self._sendto, buf)
        else:
            self._sendto(buf)

    def _sendto(self, buf: bytes) -> None:
        try:
            self.transport.sendto(buf, self.peer)
        except OSError:
            self.stats["send_errors"] += 1


@dataclass
class VehicleSlot:
    index: int
    px4: px4.Px4Vehicle
    links: list[Link] = field(default_factory=list)
    x_north_m: float = 0.0
    setpoint_since_advance: bool = False
    gps_lost_s: float | None = None  # when its GPS stopped (world event gps_loss)


class Emulator:
    """Owns the flight stacks (plant and PX4 models) and the links; ``run()`` is the one asyncio task."""

    def __init__(
        self, cfg: ExperimentConfig, plant: Plant, speed: float = 1.0, lockstep: bool = False, seed: int = 0, truth=None
    ):
        self.cfg, self.ecfg = cfg, cfg.emulator or EmulatorConfig()
        self.truth = truth  # sim_backend.emulator_truth.TruthPublisher: ground truth over Zenoh
        self.stacks = FlightStacks(plant)
        self.speed, self.lockstep = speed, lockstep
        self.rng = random.Random(seed)
        self.badlog = RateLimitedLog()
        self._wake: asyncio.Future | None = None  # lockstep: resolved by the next setpoint
        self._pending_world = with_gust_ends(self.ecfg.world_events)  # in time order, each gust ending
        key = bytes.fromhex(self.ecfg.signing_key_hex) if self.ecfg.signing_key_hex else None
        depth = plant.params.box_depth_m
        self.vehicles: list[VehicleSlot] = []
        for i, model in enumerate(self.stacks.vehicles):
            robot = i % 2
            x = 0.5 * depth + plant.params.cables[robot].x_offset_m
            slot = VehicleSlot(i, model, x_north_m=x if i < 2 else -x)
            faults = LinkFaults()
            for f in self.ecfg.link_faults:
                if f.vehicle == i + 1:
                    faults = LinkFaults(f.loss, f.latency_s, f.jitter_s, f.cut_at_s)
            h = self.ecfg.host
            slot.links = [
                Link(self, f"api{i + 1}", i + 1, AUTOPILOT, (h, self.ecfg.api_send_base + i), i, faults, key),
                Link(self, f"gcs{i + 1}", i + 1, AUTOPILOT, (h, self.ecfg.gcs_send_port), i, faults, key),
            ]
            self.vehicles.append(slot)
        self.world = Link(
            self,
            "mocap",
            self.ecfg.mocap_sysid,
            AUTOPILOT,
            (self.ecfg.host, self.ecfg.mocap_send_port),
            None,
            LinkFaults(),
            key,
        )
        self._mocap_next = 0.0
        self._text_id = 0
        self._world_hb_next = 0.0
        self._origin_sent = False  # GPS_GLOBAL_ORIGIN once at start, as PX4 when its EKF sets the origin
        self.stopped = asyncio.Event()
        self.behind_s = 0.0  # real time lost to CPU starvation (the plant ran slower than the wall clock)

    @property
    def plant(self) -> Plant:
        return self.stacks.plant

    @property
    def t_s(self) -> float:
        return self.stacks.t_s

    # -- sockets --------------------------------------------------------------------------------
    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        e = self.ecfg
        for slot in self.vehicles:
            ports = (e.api_bind_base + slot.index, e.gcs_bind_base + slot.index)
            for link, port in zip(slot.links, ports):
                await loop.create_datagram_endpoint(lambda link=link: link, local_addr=(e.host, port))
        await loop.create_datagram_endpoint(lambda: self.world, local_addr=(e.host, e.mocap_bind_port))
        log.info(
            "emulating 4 vehicles: API ports %d-%d, GCS ports %d-%d, mocap sysid %d -> %s:%d",
            e.api_bind_base,
            e.api_bind_base + 3,
            e.gcs_bind_base,
            e.gcs_bind_base + 3,
            e.mocap_sysid,
            e.host,
            e.mocap_send_port,
        )

    def close(self) -> None:
        for link in [lk for s in self.vehicles for lk in s.links] + [self.world]:
            if link.transport is not None:
                link.transport.close()

    # -- messages in ------------------------------------------------------------------------------
    def on_message(self, link: Link, msg) -> None:
        kind = msg.get_type()
        if link.vehicle is None:
            if kind == "COMMAND_LONG" and msg.target_system in (0, self.ecfg.mocap_sysid):
                result = self._runtime_fault(msg)
                link.send(
                    link.mav.command_ack_encode(msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())
                )
            return
        slot = self.vehicles[link.vehicle]
        model, sysid = slot.px4, slot.index + 1
        target = getattr(msg, "target_system", None)
        if target is not None and target not in (0, sysid):
            link.stats["rx_other_system"] += 1
            return
        if kind == "COMMAND_LONG":
            params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
            result = self._cannot_serve(link, msg.command, params)
            if result is None:
                result = self.stacks.command(slot.index, msg.command, params).result
            link.send(
                link.mav.command_ack_encode(msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())
            )
            if result == mavlink2.MAV_RESULT_ACCEPTED:
                self._command_side_effects(slot, link, msg.command, params)
            self._send_texts(slot)
            if self._wake is not None:  # lockstep: a mode change may free the gate from waiting on it
                _resolve(self._wake)
        elif kind == "SET_ATTITUDE_TARGET":
            if self.stacks.attitude_target(slot.index, msg.q, msg.thrust, msg.type_mask):
                self._got_setpoint(slot)
            else:
                link.stats["rx_bad_setpoint"] += 1
                self.badlog.warn("setpoint", f"{link.name}: dropped an invalid attitude setpoint")
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            if msg.coordinate_frame == mavlink2.MAV_FRAME_LOCAL_NED and model.position_target(
                msg.y, msg.z, msg.type_mask, self.t_s
            ):
                self._got_setpoint(slot)
            else:
                link.stats["rx_bad_setpoint"] += 1
        elif kind in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            self._params(slot, link, msg)
        elif kind == "MISSION_REQUEST_LIST":
            link.send(link.mav.mission_count_encode(msg.get_srcSystem(), msg.get_srcComponent(), 0, msg.mission_type))
        elif kind == "FILE_TRANSFER_PROTOCOL":
            if msg.target_component in (0, AUTOPILOT):
                link.send(self._ftp_reply(link, msg))
        elif kind == "SETUP_SIGNING":
            # Once a link signs, only a frame signed with its key may re-key it (pymavlink refuses the
            # rest before this; checked again here because a rogue re-keying deafens the link).
            if link.mav.signing.secret_key is not None and not msg.get_signed():
                link.stats["rx_rejected_signature"] += 1
                return
            link.set_key(bytes(msg.secret_key))
            log.info("%s: signing key set by SETUP_SIGNING", link.name)
        elif kind in ("HEARTBEAT", "REQUEST_DATA_STREAM", "SYSTEM_TIME", "TIMESYNC", "PING"):
            pass  # a ground station's chatter
        else:
            link.stats["rx_unhandled"] += 1

    def _runtime_fault(self, msg) -> int:
        """Faults at run time: COMMAND_LONG MAV_CMD_USER_1 (31010) to the mocap/world sysid.

        param1 = 1 wind (param2, param3: force on the box, y and z, N), 2 mass step (param2: kg),
        3 motor loss (param2: vehicle 1-4), 4 link cut (param2: vehicle 1-4).
        """
        if msg.command != mavlink2.MAV_CMD_USER_1 or not all(map(math.isfinite, (msg.param1, msg.param2))):
            return mavlink2.MAV_RESULT_UNSUPPORTED
        kind, a, b = int(msg.param1), msg.param2, msg.param3 if math.isfinite(msg.param3) else 0.0
        vehicle = int(a) - 1
        if kind == 1:
            self.plant.set_wind((a, b))
        elif kind == 2 and a > 0:
            self.plant.set_mass(a)
        elif kind in (3, 4) and 0 <= vehicle < 4:
            if kind == 3:
                self.plant.lose_thrust(vehicle)
            else:
                for link in self.vehicles[vehicle].links:
                    link.faults.cut_at_s = self.t_s
                self.plant.events.append((self.t_s, f"vehicle {vehicle + 1} links cut"))
        else:
            return mavlink2.MAV_RESULT_DENIED
        log.info("runtime fault %d applied at t = %.2f s", kind, self.t_s)
        return mavlink2.MAV_RESULT_ACCEPTED

    @staticmethod
    def _cannot_serve(link: Link, cmd: int, p) -> int | None:
        """Refuse, as PX4 refuses what it cannot do, a message request or interval the emulator cannot
        honour: REQUEST_MESSAGE DENIED, SET_MESSAGE_INTERVAL FAILED (HEARTBEAT's: the PX4 model's)."""
        if cmd not in (mavlink2.MAV_CMD_REQUEST_MESSAGE, mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL):
            return None
        msg_id = int(p[0]) if math.isfinite(p[0]) else -1
        if msg_id == mavlink2.MAVLINK_MSG_ID_HEARTBEAT:
            return None
        name = next((n for n, i in MSG_IDS.items() if i == msg_id), None)
        if cmd == mavlink2.MAV_CMD_REQUEST_MESSAGE:
            return None if name is not None else mavlink2.MAV_RESULT_DENIED
        return None if name in link.rates and math.isfinite(p[1]) else mavlink2.MAV_RESULT_FAILED

    def _ftp_reply(self, link: Link, msg):
        """PX4's answer to a MAVLink FTP request for a file it has not: a NAK (an ACK to close sessions)."""
        req = bytes(msg.payload)
        seq, opcode = int.from_bytes(req[0:2], "little"), req[3]
        if opcode in (FTP_TERMINATE_SESSION, FTP_RESET_SESSIONS):
            reply, data = FTP_ACK, b""
        elif opcode in FTP_PATH_OPCODES:
            reply, data = FTP_NAK, bytes([FTP_ERR_FILE_NOT_FOUND])
        elif opcode in (FTP_READ_FILE, FTP_WRITE_FILE, FTP_BURST_READ_FILE):
            reply, data = FTP_NAK, bytes([FTP_ERR_INVALID_SESSION])
        else:
            reply, data = FTP_NAK, bytes([FTP_ERR_UNKNOWN_COMMAND])
        out = ((seq + 1) & 0xFFFF).to_bytes(2, "little") + bytes([req[2], reply, len(data), opcode, 0, 0])
        out += bytes(4) + data
        out += bytes(251 - len(out))
        return link.mav.file_transfer_protocol_encode(0, msg.get_srcSystem(), msg.get_srcComponent(), list(out))

    def _send_texts(self, slot: VehicleSlot) -> None:
        """The PX4 model's STATUSTEXTs on both of the vehicle's links, as PX4 sends them (ending in a tab)."""
        for severity, text in slot.px4.take_texts():
            raw = (text + "\t").encode()
            chunks = [raw[k : k + STATUSTEXT_CHUNK] for k in range(0, len(raw), STATUSTEXT_CHUNK)]
            self._text_id = (self._text_id + 1) & 0xFFFF or 1
            text_id = self._text_id if len(chunks) > 1 else 0
            for link in slot.links:
                for seq, chunk in enumerate(chunks):
                    link.send(link.mav.statustext_encode(severity, chunk, text_id, seq))

    def _got_setpoint(self, slot: VehicleSlot) -> None:
        slot.setpoint_since_advance = True
        if self._wake is not None:
            _resolve(self._wake)

    def _command_side_effects(self, slot: VehicleSlot, link: Link, cmd: int, p) -> None:
        if cmd == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL and math.isfinite(p[0]) and math.isfinite(p[1]):
            name = next((n for n, i in MSG_IDS.items() if i == int(p[0])), None)
            if name in link.rates:
                link.rates[name] = 0.0 if p[1] < 0 else (API_RATES[name] if p[1] == 0 else 1e6 / p[1])
                link.next_due[name] = min(link.next_due[name], self.t_s)  # the new rate from now, as PX4
        elif cmd == mavlink2.MAV_CMD_REQUEST_MESSAGE and math.isfinite(p[0]):
            self._send_named(slot, link, int(p[0]))
        elif cmd == mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._send_named(slot, link, MSG_IDS["AUTOPILOT_VERSION"])
        elif cmd == mavlink2.MAV_CMD_GET_HOME_POSITION:
            self._send_named(slot, link, MSG_IDS["HOME_POSITION"])

    def _send_named(self, slot: VehicleSlot, link: Link, msg_id: int) -> None:
        name = next((n for n, i in MSG_IDS.items() if i == msg_id), None)
        if name is not None:
            link.send(self._telemetry(slot, link, name))

    def _params(self, slot: VehicleSlot, link: Link, msg) -> None:
        params = slot.px4.params
        names = sorted(params)
        kind = msg.get_type()

        def value(name):
            if name in px4.INT_PARAMS:
                wire, ptype = (
                    struct.unpack("<f", struct.pack("<i", int(params[name])))[0],
                    mavlink2.MAV_PARAM_TYPE_INT32,
                )
            else:
                wire, ptype = params[name], mavlink2.MAV_PARAM_TYPE_REAL32
            return link.mav.param_value_encode(name.encode(), wire, ptype, len(names), names.index(name))

        if kind == "PARAM_REQUEST_LIST":
            for name in names:
                link.send(value(name))
            return
        name = _param_name(msg.param_id)
        if kind == "PARAM_REQUEST_READ" and name not in params and 0 <= msg.param_index < len(names):
            name = names[msg.param_index]
        if kind == "PARAM_SET":
            value_in = msg.param_value
            if name in px4.INT_PARAMS:
                value_in = float(struct.unpack("<i", struct.pack("<f", value_in))[0])
            if not self.stacks.set_param(slot.index, name, value_in):
                self.badlog.warn("param", f"{link.name}: PARAM_SET {name!r} refused")
        if name in params:
            link.send(value(name))

    # -- time --------------------------------------------------------------------------------
    def landed(self, j: int) -> bool:
        return self.stacks.landed(j)

    def advance(self, steps: int) -> None:
        """Step plant and flight stacks by ``steps`` physics steps, then send what is due.

        A world event applies before the first step at which ``t_s`` has reached its time: up to a
        step short of it (a step spare for rounding) the stacks run in one call, then step by step."""
        dt_s = self.plant.dt_s
        while steps > 0:
            while self._pending_world and self._pending_world[0].t_s <= self.t_s:
                self._world_event(self._pending_world.pop(0))
            n = steps
            if self._pending_world:
                n = min(n, max(1, math.floor((self._pending_world[0].t_s - self.t_s) / dt_s) - 1))
            self.stacks.advance(n)
            steps -= n
        self._send_due()
        if self.truth is not None:
            self.truth.on_step(self.plant)

    def _world_event(self, e) -> None:
        if e.kind == "wind":
            self.plant.set_wind(tuple(e.force_W_N))
        elif e.kind == "mass_step":
            self.plant.set_mass(e.mass_kg)
        elif e.kind == "mode_switch":  # as a pilot's RC switch would: the vehicle leaves OFFBOARD
            slot = self.vehicles[e.vehicle - 1]
            slot.px4.set_mode(Px4Mode[e.mode], self.t_s, self.stacks.vehicle_state(slot.index))
        elif e.kind == "mocap_cut":
            self.world.faults.cut_at_s = self.t_s
            self.plant.events.append((self.t_s, "mocap stopped"))
        elif e.kind == "gps_loss":
            self.vehicles[e.vehicle - 1].gps_lost_s = self.t_s
            self.plant.events.append((self.t_s, f"vehicle {e.vehicle} lost GPS"))
        else:
            self.plant.lose_thrust(e.vehicle - 1)

    def _send_due(self) -> None:
        t = self.t_s
        # The box pose first: in lockstep it starts the controller's period, which then overlaps
        # with the packing of the vehicles' telemetry below.
        if t >= self._mocap_next or self.lockstep:  # lockstep: one pose per period, to pace the GCS
            self._mocap_next = max(self._mocap_next + 1.0 / self.ecfg.mocap_rate_hz, t)
            send_box_pose(self.world, t, self.plant.state.box)
        if t >= self._world_hb_next:
            self._world_hb_next = t + 1.0
            self.world.send(
                self.world.mav.heartbeat_encode(
                    mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
                    mavlink2.MAV_AUTOPILOT_INVALID,
                    0,
                    0,
                    mavlink2.MAV_STATE_ACTIVE,
                )
            )
        origin_now, self._origin_sent = not self._origin_sent, True
        for slot in self.vehicles:
            self._send_texts(slot)
            for link in slot.links:
                if origin_now:
                    link.send(self._telemetry(slot, link, "GPS_GLOBAL_ORIGIN"))
                for name, rate in link.rates.items():
                    if rate > 0 and t >= link.next_due[name]:
                        link.next_due[name] = max(link.next_due[name] + 1.0 / rate, t)
                        if name == "CURRENT_MODE" and not self._current_mode_news(slot, link):
                            continue
                        link.send(self._telemetry(slot, link, name))

    def _current_mode_news(self, slot: VehicleSlot, link: Link) -> bool:
        """Whether PX4 would send CURRENT_MODE now: its vehicle_status changed, or is 0.5 s newer."""
        fields, last = slot.px4.current_mode(), link.current_mode_sent
        if last is not None and last[0] == fields and self.t_s - last[1] < CURRENT_MODE_REPEAT_S - 1e-6:
            return False
        link.current_mode_sent = (fields, self.t_s)
        return True

    def _has_position(self, slot: VehicleSlot) -> bool:
        """Whether its EKF still has a horizontal position (GPS not lost, or lost under NOAID_TIMEOUT_S ago)."""
        return slot.gps_lost_s is None or self.t_s - slot.gps_lost_s < NOAID_TIMEOUT_S

    def _telemetry(self, slot: VehicleSlot, link: Link, name: str):
        m, model, e = link.mav, slot.px4, self.ecfg
        y, z, phi, vy, vz, om, _, _ = self.plant.state.vehicles[slot.index]
        boot_ms = int(self.t_s * 1000) & 0xFFFFFFFF
        if name in ("GLOBAL_POSITION_INT", "GPS_RAW_INT"):
            lat, lon = _geodetic(e.home_lat_deg, e.home_lon_deg, slot.x_north_m, y)
            alt_mm = int((e.home_alt_m + z - self.plant.params.ground_z_m) * 1000)
            rel_mm = int((z - self.plant.params.ground_z_m) * 1000)
        if name == "HEARTBEAT":
            return m.heartbeat_encode(
                mavlink2.MAV_TYPE_QUADROTOR,
                mavlink2.MAV_AUTOPILOT_PX4,
                model.base_mode,
                model.custom_mode_word(),
                model.system_status(self.t_s),
            )
        if name == "CURRENT_MODE":
            return m.current_mode_encode(*model.current_mode())
        if name == "ATTITUDE":
            return m.attitude_encode(boot_ms, -phi, 0.0, 0.0, -om, 0.0, 0.0)
        if name == "ATTITUDE_QUATERNION":
            return m.attitude_quaternion_encode(boot_ms, *planar_angle_to_q_ned_frd(phi), -om, 0.0, 0.0)
        if name == "LOCAL_POSITION_NED":
            return m.local_position_ned_encode(boot_ms, slot.x_north_m, y, -z, 0.0, vy, -vz)
        if name == "GLOBAL_POSITION_INT":
            return m.global_position_int_encode(boot_ms, lat, lon, alt_mm, rel_mm, 0, int(vy * 100), int(-vz * 100), 0)
        if name == "SYS_STATUS":
            health = (
                SENSORS_OK
                if self._has_position(slot)
                else SENSORS_OK & ~mavlink2.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
            )
            return m.sys_status_encode(SENSORS_OK, SENSORS_ENABLED, health, 200, 16000, 500, 90, 0, 0, 0, 0, 0, 0)
        if name == "EXTENDED_SYS_STATE":
            landed_state = model.landed_state(self.landed(slot.index))
            return m.extended_sys_state_encode(mavlink2.MAV_VTOL_STATE_UNDEFINED, landed_state)
        if name == "BATTERY_STATUS":
            return m.battery_status_encode(
                0,
                mavlink2.MAV_BATTERY_FUNCTION_UNKNOWN,
                mavlink2.MAV_BATTERY_TYPE_LION,
                32767,
                [16000] + [65535] * 9,
                500,
                -1,
                -1,
                90,
            )
        if name == "GPS_RAW_INT":
            return m.gps_raw_int_encode(
                int(self.t_s * 1e6), mavlink2.GPS_FIX_TYPE_3D_FIX, lat, lon, alt_mm, 80, 120, int(abs(vy) * 100), 0, 14
            )
        if name == "HOME_POSITION":
            hlat, hlon = _geodetic(e.home_lat_deg, e.home_lon_deg, slot.x_north_m, 0.0)
            return m.home_position_encode(
                hlat,
                hlon,
                int(e.home_alt_m * 1000),
                slot.x_north_m,
                0.0,
                -self.plant.params.ground_z_m,
                [1.0, 0.0, 0.0, 0.0],
                0.0,
                0.0,
                0.0,
            )
        if name == "GPS_GLOBAL_ORIGIN":
            # LOCAL_POSITION_NED is in the world frame W: its origin is home, at W's z = 0, which lies
            # ground_z_m below the ground whose altitude home_alt_m is (GLOBAL_POSITION_INT's altitude).
            lat, lon = _geodetic(e.home_lat_deg, e.home_lon_deg, 0.0, 0.0)
            alt_mm = round((e.home_alt_m - self.plant.params.ground_z_m) * 1000)
            return m.gps_global_origin_encode(lat, lon, alt_mm, int(self.t_s * 1e6))
        if name == "ESTIMATOR_STATUS":
            flags = ESTIMATOR_OK_AT_REST if self.landed(slot.index) else ESTIMATOR_OK_MOVING
            if not self._has_position(slot):
                flags &= ~ESTIMATOR_HORIZONTAL
            return m.estimator_status_encode(int(self.t_s * 1e6), flags, 0.02, 0.02, 0.03, 0.0, 0.0, 0.0, 0.5, 0.8)
        if name == "AUTOPILOT_VERSION":
            return m.autopilot_version_encode(
                CAPABILITIES, PX4_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0x26AC, 0x0011, slot.index + 1
            )
        raise KeyError(name)

    # -- the loop -------------------------------------------------------------------------------
    async def run(self, duration_s: float | None = None, on_ready=None) -> None:
        """Advance the plant in real time (times ``speed``) or in lockstep until stopped.

        ``on_ready`` is called once every socket is bound, before the first step.
        """
        await self.open()
        if on_ready is not None:
            on_ready()
        loop = asyncio.get_running_loop()
        batch = max(1, round(0.004 / self.plant.dt_s))
        period_steps = max(1, round(self.ecfg.lockstep_period_s / self.plant.dt_s))
        wall0 = loop.time()
        try:
            while not self.stopped.is_set() and (duration_s is None or self.t_s < duration_s):
                if self.lockstep:
                    await self._lockstep_gate()
                    self.advance(period_steps)
                    await asyncio.sleep(0)
                else:
                    self.advance(batch)
                    delay = wall0 + self.t_s / self.speed - loop.time()
                    if delay < -MAX_CATCH_UP_S:
                        # Starved of CPU: run slower than real time rather than in bursts the
                        # clients could not follow (a burst is many physics steps on one setpoint).
                        wall0 -= delay
                        self.behind_s -= delay
                        self.badlog.warn("slow", f"fell behind real time (total {self.behind_s:.2f} s so far)")
                    await asyncio.sleep(max(0.0, delay))
        finally:
            self.close()

    async def _lockstep_gate(self) -> None:
        """Wait until every vehicle being streamed to sent a setpoint for this period (or time out).

        A vehicle counts as streamed to while it flies its setpoints (armed in OFFBOARD), they came
        within the last two periods and its links are up: one whose stream stopped (a failsafe), whose
        link is cut or that was sent to another mode (a Land: the GCS stops streaming) runs on without it.
        """
        loop = asyncio.get_running_loop()
        deadline = loop.time() + self.ecfg.lockstep_timeout_s
        window_s = 2.0 * self.ecfg.lockstep_period_s + 1e-9
        while True:
            required = [
                s
                for s in self.vehicles
                if s.px4.armed
                and s.px4.mode is Px4Mode.OFFBOARD
                and self.t_s - s.px4.last_setpoint_s <= window_s
                and not any(link.cut() for link in s.links)
            ]
            if required and all(s.setpoint_since_advance for s in required):
                break
            remaining = deadline - loop.time()
            if remaining <= 0:
                break
            if not required:  # nobody flying: keep real-time pace so clients can connect
                await asyncio.sleep(min(remaining, self.ecfg.lockstep_period_s))
                break
            # A bare future woken by the next setpoint (cheaper per period than asyncio.wait_for).
            self._wake = loop.create_future()
            timer = loop.call_later(remaining, _resolve, self._wake)
            await self._wake
            timer.cancel()
        for s in self.vehicles:
            s.setpoint_since_advance = False

    def report(self) -> dict:
        """What really happened, for the run folder: world and PX4 events, final vehicle and box state."""
        st = self.plant.state
        events = [{"t_s": t, "text": text} for t, text in self.plant.events]
        events += [{"t_s": t, "vehicle": s.index + 1, "text": text} for s in self.vehicles for t, text in s.px4.events]
        return {
            **plant_account(self.plant, self.behind_s, events),
            "vehicles": [
                {
                    "sysid": s.index + 1,
                    "armed": s.px4.armed,
                    "mode": s.px4.mode.name,
                    "landed": self.landed(s.index),
                    "y_m": st.vehicles[s.index][0],
                    "z_m": st.vehicles[s.index][1],
                }
                for s in self.vehicles
            ],
        }

    def stats(self) -> dict:
        out = {}
        for link in [lk for s in self.vehicles for lk in s.links] + [self.world]:
            sg = link.mav.signing
            out[link.name] = dict(
                link.stats, goodsig=sg.goodsig_count, badsig=sg.badsig_count, rejected=sg.reject_count
            )
        return out


def plant_account(plant: Plant, behind_s: float, events: list[dict]) -> dict:
    """What every world's report says of the plant (gcs.flight.launch.truth_from_report reads it): its
    time, the real time lost, the slips, the cables, the box's final pose and the events in time order."""
    st = plant.state
    events = sorted(events, key=lambda e: e["t_s"])
    return {
        "t_s": st.t_s,
        "behind_real_time_s": behind_s,
        "slips": sum("slipped" in e["text"] for e in events),
        "cables_attached": list(st.attached),
        "box": {"y_m": st.box[0], "z_m": st.box[1], "theta_rad": st.box[2]},
        "events": events,
    }


def send_box_pose(link: Link, t_s: float, box: list[float]) -> None:
    """The box pose (y, z, theta of the plant's state) as a mocap bridge sends it: ATT_POS_MOCAP in NED,
    stamped with the simulated time (us), no covariance."""
    q = planar_angle_to_q_ned_frd(box[2])
    link.send(link.mav.att_pos_mocap_encode(int(t_s * 1e6), list(q), 0.0, box[0], -box[1], [math.nan] + [0.0] * 20))


def _resolve(fut: asyncio.Future) -> None:
    if not fut.done():
        fut.set_result(None)


def _param_name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode(errors="replace")
    return raw.split("\x00", 1)[0]


def _geodetic(lat0_deg: float, lon0_deg: float, north_m: float, east_m: float) -> tuple[int, int]:
    """The point ``north_m``, ``east_m`` from home as degE7 integers, as PX4 maps GPS to its local
    frame (gcs.core.geodesy): the GCS's origin offsets invert it."""
    p = displaced(GeoPoint(lat0_deg, lon0_deg, 0.0), north_m, east_m, 0.0)
    return round(p.lat_deg * 1e7), round(p.lon_deg * 1e7)
