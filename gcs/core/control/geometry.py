"""Contact geometry: the wrench map D, the adaptive map A_v and the friction-cone rows.

Tensions are stacked as T = [T1y, T1z, T2y, T2z] (forces on the box, in {B}).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from gcs.core.frames import direction_angle_rad, unit, wrap_pi
from gcs.core.types import Cone

# v = A_v T with v1 = T1y + T2y, v2 = T1z + T2z, v3 = T1z - T2z (symmetric contacts, NOTES).
ADAPTIVE_MAP = np.array([[1.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 1.0], [0.0, 1.0, 0.0, -1.0]])


def wrench_matrix(p1_B_m: Sequence[float] | np.ndarray, p2_B_m: Sequence[float] | np.ndarray) -> np.ndarray:
    """D (3 x 4) with w = [f_y^B, f_z^B, tau] = D T; tau = sum_i p_i^y T_i^z - p_i^z T_i^y."""
    return np.array(
        [
            [1.0, 0.0, 1.0, 0.0],
            [0.0, 1.0, 0.0, 1.0],
            [-p1_B_m[1], p1_B_m[0], -p2_B_m[1], p2_B_m[0]],
        ]
    )


def null_direction(A: np.ndarray) -> np.ndarray:
    """Unit vector spanning the null space of a full-rank 3 x 4 map (the internal squeeze)."""
    _, _, vt = np.linalg.svd(A)
    n = vt[-1]
    return n / np.linalg.norm(n)


def normal(angle_rad: float) -> np.ndarray:
    """n(phi) = [-sin phi, cos phi]: the left normal of the ray at angle phi."""
    return np.array([-math.sin(angle_rad), math.cos(angle_rad)])


def cone_rows(cones: tuple[Cone, Cone]) -> tuple[np.ndarray, np.ndarray]:
    """Linear rows G T >= 0 that keep each cable inside its cone (NOTES' corrected form).

    For cable i: n(min) . T_i >= 0 and -n(max) . T_i >= 0. Valid for cones narrower than 180 deg.
    Returns (G, names) with G of shape (4, 4).
    """
    G = np.zeros((4, 4))
    names = []
    for i, cone in enumerate(cones):
        G[2 * i, 2 * i : 2 * i + 2] = normal(cone.min_rad)
        G[2 * i + 1, 2 * i : 2 * i + 2] = -normal(cone.max_rad)
        names += [f"cable{i + 1}_min", f"cable{i + 1}_max"]
    return G, np.array(names)


def paper_cone_rows(cones: tuple[Cone, Cone]) -> np.ndarray:
    """The paper's eq. (9) rows as written, G T >= 0: T^z >= tan(min) T^y and T^z <= tan(max) T^y.

    Kept only to show (in a regression test) that they admit the reversed cone for cable 1.
    """
    G = np.zeros((4, 4))
    for i, cone in enumerate(cones):
        G[2 * i, 2 * i : 2 * i + 2] = [-math.tan(cone.min_rad), 1.0]
        G[2 * i + 1, 2 * i : 2 * i + 2] = [math.tan(cone.max_rad), -1.0]
    return G


def cone_axis(cone: Cone) -> np.ndarray:
    """Unit vector along the cone's bisector."""
    return unit(0.5 * (cone.min_rad + cone.max_rad))


def cone_violation_rad(T_i: np.ndarray, cone: Cone, tol_N: float = 1e-9) -> float:
    """How far the pull T_i lies outside its cone, in rad (0 inside, or when there is no pull)."""
    if math.hypot(T_i[0], T_i[1]) <= tol_N:
        return 0.0
    mid = 0.5 * (cone.min_rad + cone.max_rad)
    half = 0.5 * (cone.max_rad - cone.min_rad)
    off = abs(wrap_pi(direction_angle_rad(T_i) - mid))
    return max(0.0, off - half)


def signed_tension_N(T_i: np.ndarray, cone: Cone) -> float:
    """|T_i|, negative when the pull points away from the cone (the cable would have to push)."""
    magnitude = math.hypot(T_i[0], T_i[1])
    return magnitude if float(np.dot(cone_axis(cone), T_i)) >= 0.0 else -magnitude
