"""Telemetry messages into ``VehicleTelemetry``, for every link backend.

``msg`` is anything with MAVLink's field names as attributes: a pymavlink message, or MAVSDK's
JSON fields in a ``SimpleNamespace``. Filtering by sender (system, component 1 for HEARTBEAT and
CURRENT_MODE: ``AUTOPILOT_KINDS``) is the caller's job.

The mode (``custom_mode``) comes from HEARTBEAT and from CURRENT_MODE (id 436, MAVLink's development
dialect): PX4 v1.16 refuses a faster HEARTBEAT but streams CURRENT_MODE on request, and sends it at
once when the mode changes. Whichever arrived last is the mode; armed comes from HEARTBEAT only.
"""

from __future__ import annotations

import dataclasses

from pymavlink.dialects.v20 import common as mavlink2

from vehicle_bridge.link import VehicleTelemetry

TELEMETRY_KINDS = frozenset(
    {"HEARTBEAT", "CURRENT_MODE", "LOCAL_POSITION_NED", "ATTITUDE_QUATERNION", "EXTENDED_SYS_STATE", "SYS_STATUS"}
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
        unhealthy = unhealthy_sensors(
            msg.onboard_control_sensors_present, msg.onboard_control_sensors_enabled, msg.onboard_control_sensors_health
        )
        return dataclasses.replace(
            t,
            battery_V=msg.voltage_battery / 1000.0,
            battery_remaining_pct=msg.battery_remaining,
            sensors_healthy=not unhealthy,
            sensors_unhealthy=unhealthy,
        )
    return t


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
