"""Box reference trajectories with analytic first and second derivatives.

Each trajectory is a frozen dataclass with ``at(t_s) -> Reference``. Positions are [y, z] in {W}.
Each computes ``floats(t_s)``, the same values as a plain tuple in ``REFERENCE_FLOATS`` order (the
control tick's fast path: the vehicle layer evaluates the reference three times per tick).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from gcs.core.types import Reference


REFERENCE_FLOATS = ("y_m", "z_m", "vy_mps", "vz_mps", "ay_mps2", "az_mps2", "theta_rad", "omega_radps", "alpha_radps2")


class Trajectory(Protocol):
    def at(self, t_s: float) -> Reference: ...

    def floats(self, t_s: float) -> tuple[float, ...]:
        """The reference at t as nine floats, in ``REFERENCE_FLOATS`` order."""
        ...


class _Floats:
    """``at`` from ``floats``: every trajectory below computes only ``floats``."""

    def at(self, t_s: float) -> Reference:
        return Reference.from_floats(t_s, *self.floats(t_s))


@dataclass(frozen=True)
class SetPoint(_Floats):
    """A fixed pose."""

    y_m: float
    z_m: float
    theta_rad: float = 0.0

    def floats(self, t_s: float) -> tuple[float, ...]:
        return (self.y_m, self.z_m, 0.0, 0.0, 0.0, 0.0, self.theta_rad, 0.0, 0.0)


@dataclass(frozen=True)
class Circle(_Floats):
    """y = cy + r cos(w t + phase), z = cz + r sin(w t + phase); theta = theta0 + a sin(w_theta t).

    The paper's circle is the default: radius 1 m about the origin at 1 rad/s, constant angle.
    """

    center_y_m: float = 0.0
    center_z_m: float = 0.0
    radius_m: float = 1.0
    omega_radps: float = 1.0
    phase_rad: float = 0.0
    theta0_rad: float = 0.0
    theta_amplitude_rad: float = 0.0
    theta_omega_radps: float = 0.0

    def floats(self, t_s: float) -> tuple[float, ...]:
        w, r = self.omega_radps, self.radius_m
        a = w * t_s + self.phase_rad
        c, s = math.cos(a), math.sin(a)
        th, om, al = _sine(self.theta0_rad, self.theta_amplitude_rad, self.theta_omega_radps, t_s)
        return (
            self.center_y_m + r * c, self.center_z_m + r * s,
            -r * w * s, r * w * c,
            -r * w * w * c, -r * w * w * s,
            th, om, al,
        )


@dataclass(frozen=True)
class FigureEight(_Floats):
    """Lemniscate of Gerono: y = cy + a sin(w t), z = cz + (b/2) sin(2 w t); constant angle."""

    center_y_m: float = 0.0
    center_z_m: float = 0.0
    half_width_m: float = 1.0
    half_height_m: float = 0.5
    omega_radps: float = 0.5
    theta_rad: float = 0.0

    def floats(self, t_s: float) -> tuple[float, ...]:
        w, a, b = self.omega_radps, self.half_width_m, self.half_height_m
        s1, c1 = math.sin(w * t_s), math.cos(w * t_s)
        s2, c2 = math.sin(2 * w * t_s), math.cos(2 * w * t_s)
        return (
            self.center_y_m + a * s1, self.center_z_m + 0.5 * b * s2,
            a * w * c1, b * w * c2,
            -a * w * w * s1, -2.0 * b * w * w * s2,
            self.theta_rad, 0.0, 0.0,
        )


@dataclass(frozen=True)
class MinimumJerk(_Floats):
    """Minimum-jerk transfer from pose0 to pose1 over [t0_s, t0_s + duration_s]; holds outside it.

    Position, velocity and acceleration are continuous and start and end at rest:
    s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5.
    """

    start: tuple[float, float, float]  # (y_m, z_m, theta_rad)
    end: tuple[float, float, float]
    t0_s: float
    duration_s: float

    def __post_init__(self):
        if not self.duration_s > 0:
            raise ValueError("minimum-jerk duration must be positive")

    def floats(self, t_s: float) -> tuple[float, ...]:
        tau = min(max((t_s - self.t0_s) / self.duration_s, 0.0), 1.0)
        inside = 0.0 < (t_s - self.t0_s) < self.duration_s
        s = tau**3 * (10 - 15 * tau + 6 * tau**2)
        ds = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / self.duration_s if inside else 0.0
        dds = (60 * tau - 180 * tau**2 + 120 * tau**3) / self.duration_s**2 if inside else 0.0
        d = [e - b for b, e in zip(self.start, self.end)]
        q = [b + s * di for b, di in zip(self.start, d)]
        return (
            q[0], q[1], ds * d[0], ds * d[1], dds * d[0], dds * d[1], q[2], ds * d[2], dds * d[2]
        )


def _sine(offset: float, amplitude: float, omega: float, t_s: float) -> tuple[float, float, float]:
    s, c = math.sin(omega * t_s), math.cos(omega * t_s)
    return offset + amplitude * s, amplitude * omega * c, -amplitude * omega * omega * s


@dataclass(frozen=True)
class VerticalLine(_Floats):
    """Straight down (or up) at a constant speed: z(t) = z0 + vz (t - t0), y and theta fixed."""

    y_m: float
    z0_m: float
    vz_mps: float
    t0_s: float
    theta_rad: float = 0.0

    def floats(self, t_s: float) -> tuple[float, ...]:
        z = self.z0_m + self.vz_mps * (t_s - self.t0_s)
        return (self.y_m, z, 0.0, self.vz_mps, 0.0, 0.0, self.theta_rad, 0.0, 0.0)


@dataclass(frozen=True)
class Shifted(_Floats):
    """``inner`` started at ``t0_s``: at(t) = inner.at(t - t0_s), stamped with t."""

    inner: Trajectory
    t0_s: float

    def floats(self, t_s: float) -> tuple[float, ...]:
        return self.inner.floats(t_s - self.t0_s)


@dataclass(frozen=True)
class Piecewise(_Floats):
    """Segments (start time, trajectory), each in force from its start until the next one's."""

    segments: tuple[tuple[float, Trajectory], ...]

    def floats(self, t_s: float) -> tuple[float, ...]:
        active = self.segments[0][1]
        for start, traj in self.segments:
            if t_s >= start:
                active = traj
            else:
                break
        return active.floats(t_s)


def _quintic(x0, v0, a0, x1, v1, a1, T):
    """Coefficients c0..c5 of the quintic with the given position, velocity, acceleration at 0 and T."""
    c0, c1, c2 = x0, v0, 0.5 * a0
    d = x1 - (c0 + c1 * T + c2 * T * T)
    dv = v1 - (c1 + 2 * c2 * T)
    da = a1 - 2 * c2
    c3 = (10 * d - 4 * dv * T + 0.5 * da * T * T) / T**3
    c4 = (-15 * d + 7 * dv * T - da * T * T) / T**4
    c5 = (6 * d - 3 * dv * T + 0.5 * da * T * T) / T**5
    return c0, c1, c2, c3, c4, c5


@dataclass(frozen=True)
class Blend(_Floats):
    """A smooth transfer from the state of ``start`` at t0 to the state of ``end`` at t0 + duration.

    Quintic per axis (y, z, theta) matching position, velocity and acceleration at both ends, so a
    transfer can hand over to a moving reference (such as the circle) without a jump.
    """

    start: Trajectory
    end: Trajectory
    t0_s: float
    duration_s: float

    def floats(self, t_s: float) -> tuple[float, ...]:
        T = self.duration_s
        if t_s >= self.t0_s + T:
            return self.end.floats(t_s)
        if t_s <= self.t0_s:
            return self.start.floats(t_s)
        a, b = self.start.floats(self.t0_s), self.end.floats(self.t0_s + T)
        # Per axis (y, z, theta): position, velocity, acceleration at each end.
        starts = ((a[0], a[2], a[4]), (a[1], a[3], a[5]), (a[6], a[7], a[8]))
        ends = ((b[0], b[2], b[4]), (b[1], b[3], b[5]), (b[6], b[7], b[8]))
        s = t_s - self.t0_s
        out = []
        for (x0, v0, a0), (x1, v1, a1) in zip(starts, ends):
            c = _quintic(x0, v0, a0, x1, v1, a1, T)
            out.append((
                c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5])))),
                c[1] + s * (2 * c[2] + s * (3 * c[3] + s * (4 * c[4] + s * 5 * c[5]))),
                2 * c[2] + s * (6 * c[3] + s * (12 * c[4] + s * 20 * c[5])),
            ))
        (y, vy, ay), (z, vz, az), (th, om, al) = out
        return (y, z, vy, vz, ay, az, th, om, al)
