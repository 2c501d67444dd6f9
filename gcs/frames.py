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
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    return np.array([c * v_W[0] + s * v_W[1], -s * v_W[0] + c * v_W[1]])


def direction_angle_rad(v: np.ndarray) -> float:
    """Angle of a planar vector measured from +y towards +z, in (-pi, pi]."""
    return math.atan2(v[1], v[0])


def unit(angle_rad: float) -> np.ndarray:
    """u(phi) = [cos phi, sin phi]."""
    return np.array([math.cos(angle_rad), math.sin(angle_rad)])


def wrap_pi(angle_rad: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi
