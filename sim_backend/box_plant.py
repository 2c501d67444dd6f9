"""Rigid planar box driven by ideal cable tensions (NOTES, "Frames and dynamics").

    m rdd = R(theta) (T_1 + T_2) + f_wind - m g e_z,   J thdd = sum_i p_i^y T_i^z - p_i^z T_i^y

State x = (y, z, theta, vy, vz, omega) in m, rad, m/s, rad/s, as a tuple of floats; tensions
T = [T1y, T1z, T2y, T2z] in {B}, held constant over a step. Integrated with classical RK4.
Plain floats: this runs thousands of times per simulated second.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

State = tuple[float, float, float, float, float, float]


@dataclass(frozen=True)
class BoxTruth:
    """The true box the plant simulates (may change at run time through events)."""

    mass_kg: float
    inertia_kgm2: float
    p1_B_m: tuple[float, float]
    p2_B_m: tuple[float, float]
    gravity_mps2: float = 9.81
    wind_W_N: tuple[float, float] = (0.0, 0.0)  # a force on the box at its centre of mass, (y, z) in {W}


def derivative(x: State, T, box: BoxTruth) -> State:
    """dx/dt for tensions T (4 floats, {B})."""
    _, _, th, vy, vz, om = x
    fy, fz = T[0] + T[2], T[1] + T[3]
    c, s = math.cos(th), math.sin(th)
    (p1y, p1z), (p2y, p2z) = box.p1_B_m, box.p2_B_m
    tau = p1y * T[1] - p1z * T[0] + p2y * T[3] - p2z * T[2]
    return (
        vy,
        vz,
        om,
        (c * fy - s * fz + box.wind_W_N[0]) / box.mass_kg,
        (s * fy + c * fz + box.wind_W_N[1]) / box.mass_kg - box.gravity_mps2,
        tau / box.inertia_kgm2,
    )


def rk4_step(x: State, T, box: BoxTruth, dt_s: float) -> State:
    """One classical Runge-Kutta step of length dt_s with T held constant."""
    k1 = derivative(x, T, box)
    k2 = derivative(tuple(a + 0.5 * dt_s * b for a, b in zip(x, k1)), T, box)
    k3 = derivative(tuple(a + 0.5 * dt_s * b for a, b in zip(x, k2)), T, box)
    k4 = derivative(tuple(a + dt_s * b for a, b in zip(x, k3)), T, box)
    return tuple(a + dt_s / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4))
