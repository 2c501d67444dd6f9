"""Out of the plane: the FRD->NED attitude of a planar tilt, a pitch and a heading (gcs.core.frames)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.core.failsafes import limited
from gcs.core.frames import (
    attitude_q_ned_frd,
    planar_angle_to_q_ned_frd,
    q_ned_frd_to_attitude,
    q_ned_frd_to_planar_angle,
    thrust_axis,
)
from gcs.core.types import VehicleSetpoint


def matrix(q) -> np.ndarray:
    """Rotation matrix (FRD -> NED) of a quaternion [w, x, y, z]."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def euler_zyx(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll): aerospace ZYX (PX4's Eulerf), body FRD to NED."""
    cr, sr, cp, sp, cy, sy = (f(a) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def thrust_ned(q) -> np.ndarray:
    return -matrix(q)[:, 2]  # the thrust axis is -z_FRD


ANGLES = [(0.3, 0.0, 0.0), (0.3, 0.2, 0.0), (-0.5, -0.25, 0.0), (0.2, -0.1, 1.0), (-0.4, 0.3, -2.5), (0.0, 0.0, 3.0)]


@pytest.mark.parametrize("phi", [-1.0, -0.3, 0.0, 0.2, 0.9])
def test_zero_pitch_and_yaw_is_the_planar_roll(phi):
    assert attitude_q_ned_frd(phi, 0.0, 0.0) == planar_angle_to_q_ned_frd(phi)
    assert q_ned_frd_to_attitude(planar_angle_to_q_ned_frd(phi)) == (pytest.approx(phi, abs=1e-15), 0.0, 0.0)
    assert q_ned_frd_to_attitude(planar_angle_to_q_ned_frd(phi))[0] == q_ned_frd_to_planar_angle(
        planar_angle_to_q_ned_frd(phi)
    )


@pytest.mark.parametrize("phi, pitch, yaw", ANGLES)
def test_round_trip(phi, pitch, yaw):
    q = attitude_q_ned_frd(phi, pitch, yaw)
    assert sum(c * c for c in q) == pytest.approx(1.0, abs=1e-14)
    assert q_ned_frd_to_attitude(q) == pytest.approx((phi, pitch, yaw), abs=1e-12)


@pytest.mark.parametrize("phi, pitch", [(0.3, 0.2), (-0.5, -0.25), (0.0, 0.4)])
def test_at_yaw_zero_it_is_the_zyx_euler_attitude_with_roll_minus_phi(phi, pitch):
    np.testing.assert_allclose(matrix(attitude_q_ned_frd(phi, pitch, 0.0)), euler_zyx(-phi, pitch, 0.0), atol=1e-14)


@pytest.mark.parametrize("phi, pitch, yaw", ANGLES)
def test_the_tilts_fix_the_thrust_axis_whatever_the_heading(phi, pitch, yaw):
    q = attitude_q_ned_frd(phi, pitch, yaw)
    np.testing.assert_allclose(thrust_ned(q), thrust_ned(attitude_q_ned_frd(phi, pitch, 0.0)), atol=1e-14)
    R = matrix(q)
    assert math.atan2(R[1, 0], R[0, 0]) == pytest.approx(yaw)  # the ZYX heading: body x from north to east
    # In the plane (east, up) with no pitch, the thrust axis is the planar b3 = [-sin phi, cos phi].
    if pitch == 0.0:
        n, e, d = thrust_ned(q)
        assert (n, e, -d) == pytest.approx((0.0, *thrust_axis(phi)), abs=1e-14)


def test_positive_pitch_is_nose_up_and_tilts_the_thrust_south():
    """PX4 FRD/NED: pitch up = nose (body x) up; the thrust axis (-z_FRD) then leans back, south at
    heading north. A quadrotor accelerates north with a negative pitch (nose down)."""
    up = attitude_q_ned_frd(0.0, 0.2, 0.0)
    R = matrix(up)
    assert R[2, 0] < 0.0  # body x has a negative down component: the nose is up
    assert thrust_ned(up)[0] == pytest.approx(-math.sin(0.2))  # thrust leans south
    np.testing.assert_allclose(R, euler_zyx(0.0, 0.2, 0.0), atol=1e-15)
    down = attitude_q_ned_frd(0.0, -0.2, 0.0)
    assert thrust_ned(down)[0] > 0.0  # nose down: thrust leans north
    # At heading east (yaw 90 deg) a north lean is the same pitch of the thrust axis in the world.
    np.testing.assert_allclose(thrust_ned(attitude_q_ned_frd(0.0, -0.2, 0.5 * math.pi)), thrust_ned(down), atol=1e-14)


def test_the_tilt_limit_clips_phi_and_pitch_and_keeps_the_heading():
    D = math.radians
    inside = VehicleSetpoint(attitude_q_ned_frd(D(20), D(-10), 0.7), 0.6)
    assert limited(inside, D(35), 0.8) is inside
    out = limited(VehicleSetpoint(attitude_q_ned_frd(D(-50), D(40), 0.7), 0.6), D(35), 0.8)
    assert q_ned_frd_to_attitude(out.q_NED_FRD) == pytest.approx((D(-35), D(35), 0.7))
