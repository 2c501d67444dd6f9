"""Planar frame conventions: the paper's y-z plane, y right, z up, theta about +x.

This module is the one place that converts between frames. ``R(theta)`` maps box-frame {B}
vectors to the world frame {W}. Conversions to ENU and PX4's NED/FRD are added here too.
"""

from __future__ import annotations

import math

import numpy as np


def rot(theta_rad: float) -> np.ndarray:
    """R(theta) = [[c, -s], [s, c]]: {B} -> {W} for a box rotated by theta about +x."""
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    return np.array([[c, -s], [s, c]])


def body_to_world(theta_rad: float, v_B: np.ndarray) -> np.ndarray:
    """R(theta) v: a {B} vector expressed in {W}."""
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    return np.array([c * v_B[0] - s * v_B[1], s * v_B[0] + c * v_B[1]])


def world_to_body(theta_rad: float, v_W: np.ndarray) -> np.ndarray:
    """R(theta)^T v: a {W} vector expressed in {B}."""
    return np.array(world_to_body_yz(theta_rad, v_W[0], v_W[1]))


def world_to_body_yz(theta_rad: float, y: float, z: float) -> tuple[float, float]:
    """R(theta)^T [y, z] as two floats (for the control tick, where numpy on 2-vectors costs more
    than the arithmetic)."""
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    return c * y + s * z, -s * y + c * z


def direction_angle_rad(v: np.ndarray) -> float:
    """Angle of a planar vector measured from +y towards +z, in (-pi, pi]."""
    return math.atan2(v[1], v[0])


def unit(angle_rad: float) -> np.ndarray:
    """u(phi) = [cos phi, sin phi]."""
    return np.array([math.cos(angle_rad), math.sin(angle_rad)])


def wrap_pi(angle_rad: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


# --- Plane <-> PX4 (NED world, FRD body) -------------------------------------------------------
# The plant's y-z plane is NED's east-down plane seen from the north: plant y = east, plant z = up
# = -down, plant x = north. A planar angle phi (counter-clockwise from +y towards +z, about plant +x)
# is a roll of -phi about north. The thrust axis -z_FRD then points along b3 = [-sin phi, cos phi].


def planar_to_ned(y_m: float, z_m: float) -> tuple[float, float, float]:
    """Plant (y, z) to NED (north, east, down), on the plane north = 0."""
    return 0.0, y_m, -z_m


def ned_to_planar(north_m: float, east_m: float, down_m: float) -> tuple[float, float]:
    """NED position (or velocity) to the plant's (y, z); the north component is dropped."""
    return east_m, -down_m


def ned_to_w(north: float, east: float, down: float) -> tuple[float, float, float]:
    """A NED vector (position, velocity, force, ...) in the plant's 3-D W: (north, y = east, z = up)."""
    return north, east, -down


def w_to_ned(north: float, y: float, z: float) -> tuple[float, float, float]:
    """A W vector (north, y = east, z = up) in NED (north, east, down): the inverse of ``ned_to_w``."""
    return north, y, -z


def frd_to_ned(q: tuple[float, float, float, float], v: tuple[float, float, float]) -> tuple[float, float, float]:
    """An FRD body vector in NED, for the attitude quaternion q = [w, x, y, z] (body FRD to NED, unit)."""
    w, x, y, z = q
    vx, vy, vz = v
    # v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z): the rotation without building the matrix.
    cx, cy, cz = y * vz - z * vy, z * vx - x * vz, x * vy - y * vx
    return (
        vx + 2.0 * (w * cx + y * cz - z * cy),
        vy + 2.0 * (w * cy + z * cx - x * cz),
        vz + 2.0 * (w * cz + x * cy - y * cx),
    )


def planar_angle_to_q_ned_frd(phi_rad: float) -> tuple[float, float, float, float]:
    """Quaternion [w, x, y, z] (body FRD to NED) of a vehicle tilted by phi in the plane."""
    half = -0.5 * phi_rad
    return math.cos(half), math.sin(half), 0.0, 0.0


def q_ned_frd_to_planar_angle(q: tuple[float, float, float, float]) -> float:
    """Planar tilt phi from an FRD->NED quaternion [w, x, y, z]: minus its roll (pitch, yaw ignored)."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    return -roll


def attitude_q_ned_frd(phi_rad: float, pitch_rad: float, yaw_rad: float) -> tuple[float, float, float, float]:
    """Quaternion [w, x, y, z] (body FRD to NED) with planar tilt phi, pitch and heading yaw.

    phi and pitch fix the thrust axis -z_FRD in the world, whatever the heading: it is the thrust
    axis of the ZYX Euler attitude (yaw 0, pitch, roll -phi), i.e. in NED
    ``[-sin(pitch) cos(phi), -sin(phi), -cos(pitch) cos(phi)]`` (north, east, down): a positive pitch
    (nose up at yaw 0) tilts it south, so accelerating north needs a negative pitch; phi tilts it in
    the plane as ``planar_angle_to_q_ned_frd`` does. yaw is the ZYX Euler heading (from north towards
    east) of the attitude with that thrust axis (PX4's body-z-to-attitude construction), so at
    yaw 0 this is exactly the ZYX Euler attitude (0, pitch, -phi), and at pitch 0 and yaw 0 the
    planar roll of ``planar_angle_to_q_ned_frd``."""
    if yaw_rad == 0.0:
        roll, pitch = -phi_rad, pitch_rad
    else:  # the same thrust axis seen from the heading frame: its yaw-0 Euler roll and pitch there
        n, e, d = _thrust_axis_ned(phi_rad, pitch_rad)
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        n, e = c * n + s * e, -s * n + c * e
        roll, pitch = math.atan2(e, math.hypot(n, d)), math.atan2(-n, -d)
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw_rad), math.sin(0.5 * yaw_rad)
    return (
        cy * cp * cr + sy * sp * sr,
        cy * cp * sr - sy * sp * cr,
        cy * sp * cr + sy * cp * sr,
        sy * cp * cr - cy * sp * sr,
    )


def q_ned_frd_to_attitude(q: tuple[float, float, float, float]) -> tuple[float, float, float]:
    """(phi, pitch, yaw) of an FRD->NED quaternion [w, x, y, z]: the inverse of ``attitude_q_ned_frd``
    (planar tilt and pitch of its thrust axis in the world, its ZYX Euler heading)."""
    w, x, y, z = q
    # Thrust axis -z_FRD in NED: minus the third column of the rotation matrix.
    n = -2.0 * (x * z + w * y)
    e = -2.0 * (y * z - w * x)
    d = -(1.0 - 2.0 * (x * x + y * y))
    phi = -math.atan2(e, math.hypot(n, d))
    pitch = math.atan2(-n, -d)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return phi, pitch, yaw


def _thrust_axis_ned(phi_rad: float, pitch_rad: float) -> tuple[float, float, float]:
    """Thrust axis (north, east, down) of planar tilt phi and pitch (see ``attitude_q_ned_frd``)."""
    cf = math.cos(phi_rad)
    return -math.sin(pitch_rad) * cf, -math.sin(phi_rad), -math.cos(pitch_rad) * cf


def thrust_axis(phi_rad: float) -> tuple[float, float]:
    """b3 = [-sin phi, cos phi]: the direction of collective thrust in the plane."""
    return -math.sin(phi_rad), math.cos(phi_rad)
