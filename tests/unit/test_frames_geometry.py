"""Frames, the wrench map D and the cone rows."""

import math

import numpy as np
import pytest

from gcs.core.control.geometry import (
    ADAPTIVE_MAP,
    cone_rows,
    cone_violation_rad,
    null_direction,
    paper_cone_rows,
    signed_tension_N,
    wrench_matrix,
)
from gcs.core.frames import body_to_world, direction_angle_rad, rot, world_to_body, wrap_pi
from gcs.core.types import Cone


def cross(p, f):
    return p[0] * f[1] - p[1] * f[0]


@pytest.mark.parametrize("theta", [0.0, 0.3, -2.0, math.pi])
def test_rotation_is_orthonormal_and_maps_body_y_to_world(theta):
    R = rot(theta)
    assert np.allclose(R.T @ R, np.eye(2))
    assert np.isclose(np.linalg.det(R), 1.0)
    # Positive theta turns body +y towards world +z (rotation about +x with y right, z up).
    assert np.allclose(R @ [1.0, 0.0], [math.cos(theta), math.sin(theta)])
    v = np.array([0.7, -1.3])
    assert np.allclose(body_to_world(theta, v), R @ v)
    assert np.allclose(world_to_body(theta, body_to_world(theta, v)), v)


def test_direction_angle_and_wrap():
    assert math.isclose(direction_angle_rad(np.array([-1.0, 1.0])), math.radians(135))
    assert math.isclose(wrap_pi(3 * math.pi / 2), -math.pi / 2)


def test_D_gives_net_force_and_torque_about_the_origin():
    p1, p2 = np.array([0.5, 0.9]), np.array([-0.5, 0.9])
    D = wrench_matrix(p1, p2)
    T = np.array([-0.3, 0.6, 0.2, 0.4])
    w = D @ T
    assert np.allclose(w[:2], T[:2] + T[2:])
    assert math.isclose(w[2], cross(p1, T[:2]) + cross(p2, T[2:]))
    assert D.shape == (3, 4)


def test_null_direction_is_a_squeeze_along_the_contacts():
    p1, p2 = np.array([0.5, 0.9]), np.array([-0.5, 0.9])
    D = wrench_matrix(p1, p2)
    n = null_direction(D)
    assert np.allclose(D @ n, 0.0, atol=1e-12)
    # The two cables pull along p1 - p2 in opposite directions: an internal force only.
    d = (p1 - p2) / np.linalg.norm(p1 - p2)
    assert np.isclose(abs(n[:2] @ d), np.linalg.norm(n[:2]))
    assert np.allclose(n[:2], -n[2:])


def test_adaptive_map_equals_D_up_to_N_for_symmetric_contacts():
    py, pz = 0.5, 0.9
    D = wrench_matrix(np.array([py, pz]), np.array([-py, pz]))
    N = np.array([[1, 0, 0], [0, 1, 0], [-pz, 0, py]])
    assert np.allclose(N @ ADAPTIVE_MAP, D)


def test_paper_cone_rows_admit_the_reversed_cone(paper_cones):
    """Regression: eq. (9)'s tan rows accept a cable-1 force pointing down-right (a push)."""
    pull = np.array([-math.cos(math.radians(40)), math.sin(math.radians(40))])  # 140 deg: inside
    push = -pull  # -40 deg: the reversed cone
    T_push = np.concatenate([push, [0.3, 0.5]])
    T_pull = np.concatenate([pull, [0.3, 0.5]])
    assert np.all(paper_cone_rows(paper_cones) @ T_push >= 0), "the literal rows should admit the push"
    G, _ = cone_rows(paper_cones)
    assert np.any(G @ T_push < 0), "corrected rows reject it"
    assert np.all(G @ T_pull >= 0), "corrected rows accept the real cone"


@pytest.mark.parametrize(
    "angle_deg, inside", [(114.0, False), (115.5, True), (140, True), (164.5, True), (166, False), (-40, False)]
)
def test_corrected_rows_match_the_cone_angles(paper_cones, angle_deg, inside):
    G, _ = cone_rows(paper_cones)
    a = math.radians(angle_deg)
    T = np.array([math.cos(a), math.sin(a), math.cos(math.radians(50)), math.sin(math.radians(50))])
    assert bool(np.all(G @ T >= 0)) is inside
    assert (cone_violation_rad(T[:2], paper_cones[0]) == 0.0) is inside


def test_violation_and_signed_tension(paper_cones):
    c1 = paper_cones[0]
    assert math.isclose(math.degrees(cone_violation_rad(np.array([0.0, 1.0]), c1)), 25.0)
    assert cone_violation_rad(np.zeros(2), c1) == 0.0
    assert signed_tension_N(np.array([-0.3, 0.4]), c1) == pytest.approx(0.5)
    assert signed_tension_N(np.array([0.3, -0.4]), c1) == pytest.approx(-0.5)


def test_cone_wider_than_half_turn_is_rejected():
    with pytest.raises(ValueError):
        Cone(0.0, math.radians(190))
