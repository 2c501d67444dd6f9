"""Telemetry messages into ``VehicleTelemetry``, for every link backend.

``msg`` is anything with MAVLink's field names as attributes: a pymavlink message, or MAVSDK's
JSON fields in a ``SimpleNamespace``. Filtering by sender (system, component 1 for HEARTBEAT and
CURRENT_MODE: ``AUTOPILOT_KINDS``) is the caller's job.

The mode (``custom_mode``) comes from HEARTBEAT and from CURRENT_MODE (id 436, MAVLink's development
dialect): PX4 v1.16 refuses a faster HEARTBEAT but streams CURRENT_MODE on request, and sends it at
once when the mode changes. Whichever arrived last is the mode; armed comes from HEARTBEAT only.

GPS_GLOBAL_ORIGIN (49) is the EKF's local origin (PX4 sends it once when its EKF sets it, and on
MAV_CMD_REQUEST_MESSAGE); ESTIMATOR_STATUS (230) carries the EKF's solution flags. Both come from a
socket: a value that is not a number or out of range is dropped, the last valid one stays.
"""

from __future__ import annotations

import dataclasses

from pymavlink.dialects.v20 import common as mavlink2

from gcs.core.geodesy import lla_problem
from gcs.core.types import EstimatorPosition
from vehicle_bridge.link import VehicleTelemetry

TELEMETRY_KINDS = frozenset(
    {
        "HEARTBEAT",
        "CURRENT_MODE",
        "LOCAL_POSITION_NED",
        "ATTITUDE_QUATERNION",
        "EXTENDED_SYS_STATE",
        "SYS_STATUS",
        "GPS_GLOBAL_ORIGIN",
        "ESTIMATOR_STATUS",
    }
)
AUTOPILOT_KINDS = frozenset({"HEARTBEAT", "CURRENT_MODE"})  # the autopilot's state: from its component only


def apply_message(t: VehicleTelemetry, kind: str, msg, now_mono_s: float) -> VehicleTelemetry:
    """``t`` updated with one message that arrived at ``now_mono_s`` (unchanged for other kinds)."""
    if kind == "HEARTBEAT":
        armed = bool(msg.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
        return dataclasses.replace(
            t,
            heartbeat_mono_s=now_mono_s,
            mode_mono_s=now_mono_s,
            armed=armed,
            custom_mode=msg.custom_mode,
            system_status=msg.system_status,
        )
    if kind == "CURRENT_MODE":  # custom_mode: the mode flown (intended_custom_mode: the user's choice)
        return dataclasses.replace(t, mode_mono_s=now_mono_s, custom_mode=msg.custom_mode)
    if kind == "LOCAL_POSITION_NED":
        return dataclasses.replace(
            t,
            position_mono_s=now_mono_s,
            time_boot_ms=msg.time_boot_ms,
            p_NED_m=(msg.x, msg.y, msg.z),
            v_NED_mps=(msg.vx, msg.vy, msg.vz),
        )
    if kind == "ATTITUDE_QUATERNION":
        return dataclasses.replace(
            t,
            attitude_mono_s=now_mono_s,
            q_NED_FRD=(msg.q1, msg.q2, msg.q3, msg.q4),
            rates_FRD_radps=(msg.rollspeed, msg.pitchspeed, msg.yawspeed),
        )
    if kind == "EXTENDED_SYS_STATE":
        return dataclasses.replace(t, landed_state=msg.landed_state)
    if kind == "SYS_STATUS":
        present = msg.onboard_control_sensors_present
        unhealthy = unhealthy_sensors(present, msg.onboard_control_sensors_enabled, msg.onboard_control_sensors_health)
        return dataclasses.replace(
            t,
            battery_V=msg.voltage_battery / 1000.0,
            battery_remaining_pct=msg.battery_remaining,
            # PX4 v1.16's first SYS_STATUS after boot has nothing present (measured on SIH): not yet judged.
            sensors_healthy=None if present == 0 else not unhealthy,
            sensors_unhealthy=unhealthy,
        )
    if kind == "GPS_GLOBAL_ORIGIN":
        # getattr: MAVSDK's JSON may lack a field.
        lla = origin_lla(
            getattr(msg, "latitude", None), getattr(msg, "longitude", None), getattr(msg, "altitude", None)
        )
        return t if lla is None else dataclasses.replace(t, ekf_origin_lla=lla, ekf_origin_mono_s=now_mono_s)
    if kind == "ESTIMATOR_STATUS":
        flags = getattr(msg, "flags", None)
        if not _is_int(flags) or not 0 <= flags <= 0xFFFF:
            return t
        return dataclasses.replace(t, estimator_flags=flags)
    return t


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def origin_lla(lat_e7, lon_e7, alt_mm) -> tuple[float, float, float] | None:
    """GPS_GLOBAL_ORIGIN's integers (degE7, degE7, mm) as (deg, deg, m); None unless integers of a
    usable point (gcs.core.geodesy.lla_problem)."""
    if not (_is_int(lat_e7) and _is_int(lon_e7) and _is_int(alt_mm)):
        return None
    lla = (lat_e7 * 1e-7, lon_e7 * 1e-7, alt_mm * 1e-3)
    return None if lla_problem(*lla) else lla


# ESTIMATOR_STATUS flags a usable EKF sets (attitude, velocity, relative and absolute horizontal
# position, absolute height) and those it must not (a GPS glitch, bad accelerometer data).
# CONST_POS_MODE is not a fault: PX4 v1.16 sets it with the vehicle at rest (0x3ff on the ground).
ESTIMATOR_NEEDED = (
    mavlink2.ESTIMATOR_ATTITUDE
    | mavlink2.ESTIMATOR_VELOCITY_HORIZ
    | mavlink2.ESTIMATOR_VELOCITY_VERT
    | mavlink2.ESTIMATOR_POS_HORIZ_REL
    | mavlink2.ESTIMATOR_POS_HORIZ_ABS
    | mavlink2.ESTIMATOR_POS_VERT_ABS
)
ESTIMATOR_FAULTS = mavlink2.ESTIMATOR_GPS_GLITCH | mavlink2.ESTIMATOR_ACCEL_ERROR
# SYS_STATUS bits PX4 sets from its estimator: AHRS (attitude), XY position control (a valid local
# position), Z altitude control (a valid height).
ESTIMATOR_SENSORS = (
    mavlink2.MAV_SYS_STATUS_AHRS
    | mavlink2.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | mavlink2.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
)


def estimator_problem(t: VehicleTelemetry, absolute: bool = True) -> str | None:
    """What is wrong with the vehicle's estimate ("XY_POSITION_CONTROL (SYS_STATUS); ESTIMATOR_STATUS
    lacks POS_HORIZ_ABS"), None if nothing is known wrong (no ESTIMATOR_STATUS: SYS_STATUS alone).
    ``absolute`` False: a position relative to the estimator's own frame is enough (an EKF on motion
    capture has no absolute horizontal position, and needs none: its frame is the mocap's)."""
    parts = []
    needed = ESTIMATOR_NEEDED if absolute else ESTIMATOR_NEEDED & ~mavlink2.ESTIMATOR_POS_HORIZ_ABS
    if t.sensors_unhealthy & ESTIMATOR_SENSORS:
        parts.append(f"{sensor_names(t.sensors_unhealthy & ESTIMATOR_SENSORS)} (SYS_STATUS)")
    if t.estimator_flags is not None:
        missing, faults = needed & ~t.estimator_flags, ESTIMATOR_FAULTS & t.estimator_flags
        if missing:
            parts.append(f"ESTIMATOR_STATUS lacks {_flag_names(missing)}")
        if faults:
            parts.append(f"ESTIMATOR_STATUS reports {_flag_names(faults)}")
    return "; ".join(parts) or None


# In flight, the position the GCS flies on (LOCAL_POSITION_NED): PX4 v1.16's EKF2 sets POS_HORIZ_REL
# from its local horizontal position's validity (xy_valid, which lapses EKF2_NOAID_TOUT after the last
# aiding, e.g. GPS lost) and POS_VERT_ABS while height aiding (the barometer) is active; its commander
# sets SYS_STATUS XY_POSITION_CONTROL and Z_ALTITUDE_CONTROL healthy from the same validity.
HORIZONTAL_POSITION = (mavlink2.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL, mavlink2.ESTIMATOR_POS_HORIZ_REL)
VERTICAL_POSITION = (mavlink2.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL, mavlink2.ESTIMATOR_POS_VERT_ABS)


def estimator_position(t: VehicleTelemetry) -> EstimatorPosition | None:
    """Whether the estimator still has a horizontal and a vertical position, from SYS_STATUS's
    present-and-enabled-but-unhealthy bits and ESTIMATOR_STATUS's flags (either one missing is judged
    on the other); None before either arrived."""
    if t.sensors_healthy is None and t.estimator_flags is None:
        return None
    ok, why = [True, True], []
    for k, (sensor, flag) in enumerate((HORIZONTAL_POSITION, VERTICAL_POSITION)):
        if t.sensors_unhealthy & sensor:
            ok[k] = False
            why.append(f"{sensor_names(sensor)} unhealthy")
        if t.estimator_flags is not None and not t.estimator_flags & flag:
            ok[k] = False
            why.append(f"ESTIMATOR_STATUS lacks {_flag_names(flag)}")
    return EstimatorPosition(ok[0], ok[1], ", ".join(why))


def _flag_names(bits: int) -> str:
    enum = mavlink2.enums["ESTIMATOR_STATUS_FLAGS"]
    return ", ".join(
        enum[1 << k].name.removeprefix("ESTIMATOR_") for k in range(16) if bits & (1 << k) and (1 << k) in enum
    )


def unhealthy_sensors(present: int, enabled: int, health: int) -> int:
    """SYS_STATUS's bits of sensors that are present and enabled but not healthy.

    Only present and enabled sensors count: PX4 v1.16 reports the RC receiver (0x10000) enabled but
    neither present nor healthy when no RC is connected, which is not a fault for an offboard team.
    """
    judged = present & enabled
    return judged & ~health


def sensor_names(bits: int) -> str:
    """``MAV_SYS_STATUS_SENSOR`` names of the set bits ("3D_GYRO, GPS"; hex for unknown ones)."""
    enum = mavlink2.enums["MAV_SYS_STATUS_SENSOR"]
    names = []
    for k in range(32):
        bit = 1 << k
        if bits & bit:
            entry = enum.get(bit)
            name = entry.name.removeprefix("MAV_SYS_STATUS_").removeprefix("SENSOR_") if entry else f"0x{bit:x}"
            names.append(name)
    return ", ".join(names)
