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


def planar_angle_to_q_ned_frd(phi_rad: float) -> tuple[float, float, float, float]:
    """Quaternion [w, x, y, z] (body FRD to NED) of a vehicle tilted by phi in the plane."""
    half = -0.5 * phi_rad
    return math.cos(half), math.sin(half), 0.0, 0.0


def q_ned_frd_to_planar_angle(q: tuple[float, float, float, float]) -> float:
    """Planar tilt phi from an FRD->NED quaternion [w, x, y, z]: minus its roll (pitch, yaw ignored)."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    return -roll


def thrust_axis(phi_rad: float) -> tuple[float, float]:
    """b3 = [-sin phi, cos phi]: the direction of collective thrust in the plane."""
    return -math.sin(phi_rad), math.cos(phi_rad)
