"""One PX4 SITL instance's simulator link: MAVLink's HIL interface over TCP, the way Gazebo Classic's
mavlink_interface serves it. Adapter (sockets); pymavlink's generated codec on our own asyncio stream.

PX4 v1.16 (simulator_mavlink, airframe 10016_none_iris) connects as a TCP client to port 4560 + i and
sends one HEARTBEAT; from then on its clock is the ``time_usec`` of our HIL_SENSOR (lockstep: it
runs its estimator and controllers on each one and answers with one HIL_ACTUATOR_CONTROLS, measured
at 250 per second of our time for 250 HIL_SENSOR). Its controls are the normalized rotor commands
(0..1 for motors), all zero while disarmed; ``mode`` has bit 128 when armed; ``flags`` bit 0 says it
runs lockstep. It also asks (COMMAND_LONG SET_MESSAGE_INTERVAL) for HIL_STATE_QUATERNION as ground
truth for its logs.

What PX4 sends is untrusted: a frame that does not parse, a control that is not finite, a second
client, are counted and dropped.
"""

from __future__ import annotations

import asyncio
import logging
import math

from pymavlink.dialects.v20 import common as mavlink2

from sim_backend.hil_sensors import GpsReading, ImuReading

log = logging.getLogger("catenary.hil")

ROTORS = 4
ARMED_FLAG = 128


class HilLink:
    """The simulator side of one PX4 instance: a TCP server for exactly one client."""

    def __init__(self, index: int, host: str, port: int):
        self.index, self.host, self.port = index, host, port
        self.mav = mavlink2.MAVLink(None, srcSystem=index + 1, srcComponent=51)  # 51: a simulator's id
        self._parser = mavlink2.MAVLink(None)
        self._parser.robust_parsing = True
        self._server: asyncio.base_events.Server | None = None
        self._writer: asyncio.StreamWriter | None = None
        self.connected = asyncio.Event()
        self.reply = asyncio.Event()  # set by each HIL_ACTUATOR_CONTROLS
        self.closed = False  # PX4 went away (its process ended): its motors stop
        self.controls: tuple[float, ...] = (0.0,) * ROTORS
        self.armed = False
        self.lockstep = False
        self.stats = {"replies": 0, "malformed": 0, "bad_controls": 0, "extra_clients": 0, "timeouts": 0}

    async def open(self) -> None:
        self._server = await asyncio.start_server(self._on_client, self.host, self.port)

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
        if self._server is not None:
            self._server.close()

    async def _on_client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        if self._writer is not None:  # one PX4 per port: a second client is someone else
            self.stats["extra_clients"] += 1
            writer.close()
            return
        self._writer = writer
        writer.transport.set_write_buffer_limits(high=1 << 20)
        self.connected.set()
        log.info("PX4 instance %d connected on TCP %d", self.index, self.port)
        try:
            while data := await reader.read(65536):
                self._feed(data)
        except (ConnectionError, OSError):
            pass
        self.closed = True
        self.controls = (0.0,) * ROTORS  # no controller: the ESCs stop the motors
        self.reply.set()
        log.warning("PX4 instance %d closed its simulator link", self.index)

    def _feed(self, data: bytes) -> None:
        try:
            msgs = self._parser.parse_buffer(data) or []
        except Exception:  # pymavlink raises on some malformed input even when robust
            self.stats["malformed"] += 1
            return
        for msg in msgs:
            kind = msg.get_type()
            if kind == "BAD_DATA":
                self.stats["malformed"] += 1
            elif kind == "HIL_ACTUATOR_CONTROLS":
                self._controls(msg)

    def _controls(self, msg) -> None:
        values = list(msg.controls[:ROTORS])
        if not all(math.isfinite(v) for v in values):
            self.stats["bad_controls"] += 1
            values = [0.0] * ROTORS
        self.controls = tuple(min(1.0, max(0.0, v)) for v in values)
        self.armed = bool(msg.mode & ARMED_FLAG)
        self.lockstep = bool(msg.flags & 1)
        self.stats["replies"] += 1
        self.reply.set()

    # -- to PX4 -----------------------------------------------------------------------------------
    def _send(self, msg) -> None:
        if self._writer is not None and not self.closed:
            self._writer.write(msg.pack(self.mav))

    def send_sensor(self, t_us: int, imu: ImuReading, fields: int) -> None:
        a, w, m = imu.accel_FRD_mps2, imu.gyro_FRD_radps, imu.mag_FRD_gauss
        self.reply.clear()
        self._send(
            self.mav.hil_sensor_encode(
                t_us, *a, *w, *m, imu.abs_pressure_hpa, 0.0, imu.pressure_alt_m, imu.temperature_degc, fields, 0
            )
        )

    def send_gps(self, t_us: int, gps: GpsReading) -> None:
        vn, ve, vd = gps.v_NED_mps
        speed = math.hypot(vn, ve)
        cog = round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100) if speed > 0.2 else 65535
        self._send(
            self.mav.hil_gps_encode(
                t_us,
                gps.fix_type,
                round(gps.lat_deg * 1e7),
                round(gps.lon_deg * 1e7),
                round(gps.alt_m * 1000),
                round(gps.eph_m * 100),
                round(gps.epv_m * 100),
                round(speed * 100),
                round(vn * 100),
                round(ve * 100),
                round(vd * 100),
                min(cog, 35999) if cog != 65535 else 65535,
                gps.satellites,
            )
        )

    def send_odometry(self, t_us: int, p_NED_m, q_NB, v_NED_mps, pos_sd_m: float, att_sd_rad: float, vel_sd_mps: float):
        """ODOMETRY as a mocap bridge sends it: pose in LOCAL_NED, velocity in LOCAL_NED, estimator VISION
        (PX4 publishes it as visual odometry, which EKF2 fuses with EKF2_EV_CTRL)."""
        pose_cov = [math.nan] * 21
        pose_cov[0] = pose_cov[6] = pose_cov[11] = pos_sd_m**2
        pose_cov[15] = pose_cov[18] = pose_cov[20] = att_sd_rad**2
        vel_cov = [math.nan] * 21
        vel_cov[0] = vel_cov[6] = vel_cov[11] = vel_sd_mps**2
        local = mavlink2.MAV_FRAME_LOCAL_NED
        self._send(
            self.mav.odometry_encode(
                t_us,
                local,
                local,
                *p_NED_m,
                list(q_NB),
                *v_NED_mps,
                math.nan,
                math.nan,
                math.nan,
                pose_cov,
                vel_cov,
                0,
                mavlink2.MAV_ESTIMATOR_TYPE_VISION,
                100,
            )
        )

    def send_truth(self, t_us: int, q_NB, omega_FRD, lla, v_NED_mps, a_NED_mps2) -> None:
        """HIL_STATE_QUATERNION: the plant's truth, which PX4 logs beside its estimate."""
        lat, lon, alt = lla
        vn, ve, vd = v_NED_mps
        self._send(
            self.mav.hil_state_quaternion_encode(
                t_us,
                list(q_NB),
                *omega_FRD,
                round(lat * 1e7),
                round(lon * 1e7),
                round(alt * 1000),
                round(vn * 100),
                round(ve * 100),
                round(vd * 100),
                0,
                0,
                *(max(-32768, min(32767, round(a / 9.80665 * 1000))) for a in a_NED_mps2),
            )
        )

    async def flush(self) -> None:
        if self._writer is not None and not self.closed:
            try:
                await self._writer.drain()
            except (ConnectionError, OSError):
                self.closed = True
