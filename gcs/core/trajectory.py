"""Box reference trajectories with analytic first and second derivatives.

Each trajectory is a frozen dataclass with ``at(t_s) -> Reference``. Positions are [y, z] in {W}.
Each computes ``floats(t_s)``, the same values as a plain tuple in ``REFERENCE_FLOATS`` order (the
control tick's fast path: the vehicle layer evaluates the reference three times per tick).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from typing import Protocol, Sequence

import numpy as np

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

    def floats(self, t_s: float) -> tuple[float, ...]:
        raise NotImplementedError  # each trajectory below defines it


@dataclass(frozen=True)
class SetPoint(_Floats):
    """A fixed pose."""

    y_m: float
    z_m: float
    theta_rad: float

    def floats(self, t_s: float) -> tuple[float, ...]:
        return (self.y_m, self.z_m, 0.0, 0.0, 0.0, 0.0, self.theta_rad, 0.0, 0.0)


@dataclass(frozen=True)
class Circle(_Floats):
    """y = cy + r cos(w t + phase), z = cz + r sin(w t + phase); theta = theta0 + a sin(w_theta t).

    The paper's circle (radius 1 m about the origin at 1 rad/s, constant angle) is gcs.config.CircleConfig's
    default; gcs.build.trajectory_of fills every field.
    """

    center_y_m: float
    center_z_m: float
    radius_m: float
    omega_radps: float
    phase_rad: float
    theta0_rad: float
    theta_amplitude_rad: float
    theta_omega_radps: float

    def floats(self, t_s: float) -> tuple[float, ...]:
        w, r = self.omega_radps, self.radius_m
        a = w * t_s + self.phase_rad
        c, s = math.cos(a), math.sin(a)
        th, om, al = _sine(self.theta0_rad, self.theta_amplitude_rad, self.theta_omega_radps, t_s)
        return (
            self.center_y_m + r * c,
            self.center_z_m + r * s,
            -r * w * s,
            r * w * c,
            -r * w * w * c,
            -r * w * w * s,
            th,
            om,
            al,
        )


@dataclass(frozen=True)
class FigureEight(_Floats):
    """Lemniscate of Gerono: y = cy + a sin(w t), z = cz + (b/2) sin(2 w t); constant angle."""

    center_y_m: float
    center_z_m: float
    half_width_m: float
    half_height_m: float
    omega_radps: float
    theta_rad: float

    def floats(self, t_s: float) -> tuple[float, ...]:
        w, a, b = self.omega_radps, self.half_width_m, self.half_height_m
        s1, c1 = math.sin(w * t_s), math.cos(w * t_s)
        s2, c2 = math.sin(2 * w * t_s), math.cos(2 * w * t_s)
        return (
            self.center_y_m + a * s1,
            self.center_z_m + 0.5 * b * s2,
            a * w * c1,
            b * w * c2,
            -a * w * w * s1,
            -2.0 * b * w * w * s2,
            self.theta_rad,
            0.0,
            0.0,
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
        return (q[0], q[1], ds * d[0], ds * d[1], dds * d[0], dds * d[1], q[2], ds * d[2], dds * d[2])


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


def _smoothstep7(tau: float) -> tuple[float, float, float]:
    """s = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7 and its first two derivatives in tau.

    s', s'' and s''' vanish at both ends: whatever s weights joins its neighbours through jerk (C3).
    """
    u = 1.0 - tau
    return tau**4 * (35 - 84 * tau + 70 * tau**2 - 20 * tau**3), 140 * (tau * u) ** 3, 420 * (tau * u) ** 2 * (u - tau)


def _convex(a: Sequence[float], b: Sequence[float], tau: float, T: float) -> tuple[float, ...]:
    """(1 - s) a + s b for nine reference floats, derivatives by the product rule (s = s(tau), tau = (t - t0) / T)."""
    s, ds, dds = _smoothstep7(tau)
    ds, dds = ds / T, dds / (T * T)  # d/dt = (1/T) d/dtau
    q = [x + s * (y - x) for x, y in zip(a, b)]  # (1 - s) A + s B, every float
    d = [y - x for x, y in zip(a, b)]  # B - A
    # Per axis: r' = (1-s)A' + sB' + s'(B-A), r'' = (1-s)A'' + sB'' + 2s'(B'-A') + s''(B-A).
    return (
        q[0],
        q[1],
        q[2] + ds * d[0],
        q[3] + ds * d[1],
        q[4] + 2 * ds * d[2] + dds * d[0],
        q[5] + 2 * ds * d[3] + dds * d[1],
        q[6],
        q[7] + ds * d[6],
        q[8] + 2 * ds * d[7] + dds * d[6],
    )


_AXES = ((0, 2, 4), (1, 3, 5), (6, 7, 8))  # (position, velocity, acceleration) of y, z, theta in the floats


@dataclass(frozen=True)
class Blend(_Floats):
    """A handover from ``start`` (until t0) to ``end`` (from t0 + duration), both moving meanwhile.

    r(t) = (1 - s(tau)) A(t) + s(tau) B(t), tau = (t - t0) / T, s the degree-7 smoothstep, the same
    weight for y, z and theta; velocity and acceleration by the product rule. Why a convex blend and
    not a polynomial fitted to the end states: at every instant each coordinate lies between the two
    trajectories' (a transfer from a hover point onto a circle never dips below the lower of the two,
    where the per-axis quintic undershot by up to a metre), and since s', s'', s''' vanish at both
    ends the handover is continuous through jerk (C3): the vehicle layer, which differentiates a
    reference that depends on the box acceleration, sees no jerk step at a phase switch.
    """

    start: Trajectory
    end: Trajectory
    t0_s: float
    duration_s: float

    def __post_init__(self):
        if not self.duration_s > 0:
            raise ValueError("blend duration must be positive")

    def floats(self, t_s: float) -> tuple[float, ...]:
        tau = (t_s - self.t0_s) / self.duration_s
        if tau >= 1.0:
            return self.end.floats(t_s)
        if tau <= 0.0:
            return self.start.floats(t_s)
        return _convex(self.start.floats(t_s), self.end.floats(t_s), tau, self.duration_s)


def _septic(
    x0: float, v0: float, a0: float, x1: float, v1: float, a1: float, T: float
) -> tuple[float, float, float, float, float, float, float, float]:
    """Coefficients c0..c7 in tau of the septic with these position, velocity, acceleration at tau = 0
    and 1 (t0 and t0 + T) and zero jerk at both."""
    c0, c1, c2 = x0, v0 * T, 0.5 * a0 * T * T
    d, dv, da = x1 - (c0 + c1 + c2), v1 * T - (c1 + 2 * c2), a1 * T * T - 2 * c2
    return (
        c0,
        c1,
        c2,
        0.0,
        35 * d - 15 * dv + 2.5 * da,
        -84 * d + 39 * dv - 7 * da,
        70 * d - 34 * dv + 6.5 * da,
        -20 * d + 10 * dv - 2 * da,
    )


def _residual(now: tuple[float, ...], ref: tuple[float, ...], dt_s: float) -> list[float]:
    """A trajectory's floats ``now`` less its own parabola through ``ref``, its floats dt_s earlier."""
    out = [0.0] * 9
    for p, v, a in _AXES:
        out[p] = now[p] - (ref[p] + dt_s * (ref[v] + 0.5 * dt_s * ref[a]))
        out[v] = now[v] - (ref[v] + dt_s * ref[a])
        out[a] = now[a] - ref[a]
    return out


@dataclass(frozen=True)
class Handover(_Floats):
    """From ``start``'s state at t0 onto ``end``'s at t0 + duration: per axis (y, z, theta) the septic
    that matches both in position, velocity and acceleration with zero jerk, plus each trajectory's
    deviation from its own tangent parabola at its end, blended out as in ``Blend``. That deviation
    carries their jerk, so the handover is continuous through jerk (C3) at both ends without a third
    derivative of either.

    Why not a ``Blend``: a convex blend keeps following ``start``'s motion for a while and then makes
    up for it, so braking a reference that accelerates upwards onto a line going down at a given speed
    overshoots that speed by up to 40%; the septic changes speed at once (monotonically, for a line at
    the natural height: see ``DescentPlan``). Its cost: fitted to the end states, it can overshoot in
    position, which is why a transfer between two distant moving paths is a ``Blend``.
    """

    start: Trajectory
    end: Trajectory
    t0_s: float
    duration_s: float
    # Set in __post_init__ (not arguments; left out of repr and comparisons):
    _a0: tuple[float, ...] = field(init=False, repr=False, compare=False)  # start's floats at t0
    _b1: tuple[float, ...] = field(init=False, repr=False, compare=False)  # end's floats at t0 + duration
    _coeffs: tuple[tuple[float, ...], ...] = field(init=False, repr=False, compare=False)  # per axis, c0..c7

    def __post_init__(self):
        if not self.duration_s > 0:
            raise ValueError("handover duration must be positive")
        # Both end states are fixed: evaluate them once.
        object.__setattr__(self, "_a0", self.start.floats(self.t0_s))
        object.__setattr__(self, "_b1", self.end.floats(self.t0_s + self.duration_s))
        a0, b1 = self._a0, self._b1
        object.__setattr__(
            self,
            "_coeffs",
            tuple(_septic(a0[p], a0[v], a0[a], b1[p], b1[v], b1[a], self.duration_s) for p, v, a in _AXES),
        )

    def floats(self, t_s: float) -> tuple[float, ...]:
        T = self.duration_s
        tau = (t_s - self.t0_s) / T
        if tau >= 1.0:
            return self.end.floats(t_s)
        if tau <= 0.0:
            return self.start.floats(t_s)
        out = list(
            _convex(
                _residual(self.start.floats(t_s), self._a0, t_s - self.t0_s),
                _residual(self.end.floats(t_s), self._b1, t_s - self.t0_s - T),
                tau,
                T,
            )
        )
        for (p, v, a), c in zip(_AXES, self._coeffs):
            x = dx = ddx = 0.0
            for k in range(7, -1, -1):  # Horner for the septic and its two derivatives in tau
                ddx, dx, x = ddx * tau + 2 * dx, dx * tau + x, x * tau + c[k]
            out[p] += x
            out[v] += dx / T
            out[a] += ddx / (T * T)
        return tuple(out)


def _quintic(x0: float, v0: float, a0: float, x1: float, v1: float, a1: float, T: float) -> tuple[float, ...]:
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
class Brake(_Floats):
    """From ``start``'s state at t0 onto ``end``'s at t0 + duration: per axis the quintic matching both in
    position, velocity and acceleration (continuous to acceleration, not through jerk).

    The team descent brakes with it onto the lost vehicle's landing line: it brakes more gently than
    a septic ``Handover`` (whose zero-jerk ends make it change speed later and harder), and the box
    must stay in formation with a vehicle that PX4's own position loop brakes. Measured in-process
    (emulator config, vehicle 2 switched to Hold at t = 20-24 s): with ``Handover`` both cables
    slipped in 3 of 5 cases, with ``Brake`` in none.
    """

    start: Trajectory
    end: Trajectory
    t0_s: float
    duration_s: float
    _coeffs: tuple[tuple[float, ...], ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        if not self.duration_s > 0:
            raise ValueError("brake duration must be positive")
        a, b = self.start.floats(self.t0_s), self.end.floats(self.t0_s + self.duration_s)
        coeffs = tuple(_quintic(a[p], a[v], a[acc], b[p], b[v], b[acc], self.duration_s) for p, v, acc in _AXES)
        object.__setattr__(self, "_coeffs", coeffs)

    def floats(self, t_s: float) -> tuple[float, ...]:
        if t_s >= self.t0_s + self.duration_s:
            return self.end.floats(t_s)
        if t_s <= self.t0_s:
            return self.start.floats(t_s)
        s = t_s - self.t0_s
        out = [0.0] * 9
        for (p, v, acc), c in zip(_AXES, self._coeffs):
            out[p] = c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5]))))
            out[v] = c[1] + s * (2 * c[2] + s * (3 * c[3] + s * (4 * c[4] + s * 5 * c[5])))
            out[acc] = 2 * c[2] + s * (6 * c[3] + s * (12 * c[4] + s * 20 * c[5]))
        return tuple(out)


MAX_WAYPOINTS = 200  # the spline's dense solve is (8 n)^2: 200 points solve in milliseconds
SPLINE_ORDER = {"jerk": 3, "snap": 4}  # the derivative whose integral squared the spline minimizes


def _derivative_row(order: int, tau: float, degree: int) -> np.ndarray:
    """d^order/dtau^order of (1, tau, ..., tau^degree) at tau (0 or 1): a row of the spline's system."""
    row = np.zeros(degree + 1)
    for j in range(order, degree + 1):
        row[j] = math.factorial(j) / math.factorial(j - order) * tau ** (j - order)
    return row


def _spline_coefficients(values: np.ndarray, durations_s: np.ndarray, loop: bool, m: int) -> np.ndarray:
    """The spline through ``values`` (points x axes) minimizing the integral of the squared m-th
    derivative: per segment i and axis, the polynomial of degree 2m - 1 in tau = (t - t_i) / T_i
    (c0 first). It meets every point, is continuous through derivative 2m - 2 at interior points
    (the optimum's own condition there), and is at rest at both ends (derivatives 1 to m - 1 zero),
    or, if ``loop`` (``values`` then ends with the first point again), continuous through the wrap
    as at an interior point. Shape (segments, axes, 2m)."""
    n, k = len(durations_s), 2 * m  # segments, coefficients per segment
    A = np.zeros((k * n, k * n))
    b = np.zeros((k * n, values.shape[1]))
    row = 0
    for i in range(n):  # each segment meets its two points
        A[row, k * i : k * i + k] = _derivative_row(0, 0.0, k - 1)
        A[row + 1, k * i : k * i + k] = _derivative_row(0, 1.0, k - 1)
        b[row], b[row + 1] = values[i], values[i + 1]
        row += 2
    joints = [(i, i + 1) for i in range(n - 1)] + ([(n - 1, 0)] if loop else [])
    for i, j in joints:  # d^d/dt^d equal on both sides; each row scaled by T_i^d for conditioning
        for d in range(1, k - 1):
            A[row, k * i : k * i + k] = _derivative_row(d, 1.0, k - 1)
            A[row, k * j : k * j + k] -= (durations_s[i] / durations_s[j]) ** d * _derivative_row(d, 0.0, k - 1)
            row += 1
    if not loop:  # at rest at both ends
        for d in range(1, m):
            A[row, 0:k] = _derivative_row(d, 0.0, k - 1)
            A[row + 1, k * n - k :] = _derivative_row(d, 1.0, k - 1)
            row += 2
    return np.linalg.solve(A, b).reshape(n, k, values.shape[1]).transpose(0, 2, 1)


@dataclass(frozen=True)
class Waypoints(_Floats):
    """A smooth path through ``points`` (y_m, z_m, theta_rad) at ``times_s`` (one per point, strictly
    increasing; with ``loop`` one more, when it is back at the first point).

    Per axis (y, z, theta) the spline of least squared snap (``minimize = "snap"``: degree 7 per
    segment, continuous through the sixth derivative at interior points) or jerk (degree 5, through
    the fourth), solved once here. Not looped: at rest at the first and last points (velocity,
    acceleration and, minimizing snap, jerk zero), holding the first before ``times_s[0]`` and the
    last after the end. Looped: periodic, continuous through the wrap, repeated before and after (so
    a ``Blend`` onto it follows its motion, as onto a circle). Evaluated by Horner's rule per tick.

    Why snap by default: the vehicle layer's references depend on the box acceleration, so a jerk
    step where a minimum-jerk path leaves or reaches rest is a step in the vehicles' commands (0.005
    of thrust in one tick at the start of configs/full_waypoints.toml's track); with zero jerk at rest
    the path joins the hover hold through jerk, as the mission's blends do.
    """

    points: tuple[tuple[float, float, float], ...]
    times_s: tuple[float, ...]
    loop: bool = False
    minimize: str = "snap"  # "snap" or "jerk"
    # Set in __post_init__ (not arguments; left out of repr and comparisons):
    _coeffs: tuple[tuple[tuple[float, ...], ...], ...] = field(init=False, repr=False, compare=False)
    _durations_s: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        n_points = len(self.points)
        if not 2 <= n_points <= MAX_WAYPOINTS:
            raise ValueError(f"a waypoint path needs 2 to {MAX_WAYPOINTS} points, got {n_points}")
        if len(self.times_s) != n_points + (1 if self.loop else 0):
            raise ValueError("a waypoint path needs one time per point (looped: one more, back at the first)")
        if self.minimize not in SPLINE_ORDER:
            raise ValueError(f"a waypoint path minimizes snap or jerk, not {self.minimize!r}")
        if not all(math.isfinite(v) for p in self.points for v in p) or not all(map(math.isfinite, self.times_s)):
            raise ValueError("waypoints and their times must be finite")
        durations = np.diff(np.array(self.times_s, dtype=float))
        if not (durations > 0).all():
            raise ValueError("waypoint times must be strictly increasing")
        values = np.array(self.points + ((self.points[0],) if self.loop else ()), dtype=float)
        coeffs = _spline_coefficients(values, durations, self.loop, SPLINE_ORDER[self.minimize])
        object.__setattr__(self, "_coeffs", tuple(tuple(tuple(map(float, c)) for c in seg) for seg in coeffs))
        object.__setattr__(self, "_durations_s", tuple(map(float, durations)))

    @property
    def duration_s(self) -> float:
        """From the first point to the last (looped: one period)."""
        return self.times_s[-1] - self.times_s[0]

    def floats(self, t_s: float) -> tuple[float, ...]:
        t0 = self.times_s[0]
        if self.loop:
            t_s = t0 + (t_s - t0) % self.duration_s
        elif t_s <= t0:
            y, z, th = self.points[0]
            return (y, z, 0.0, 0.0, 0.0, 0.0, th, 0.0, 0.0)
        elif t_s >= self.times_s[-1]:
            y, z, th = self.points[-1]
            return (y, z, 0.0, 0.0, 0.0, 0.0, th, 0.0, 0.0)
        i = min(bisect.bisect_right(self.times_s, t_s) - 1, len(self._durations_s) - 1)
        T = self._durations_s[i]
        tau = (t_s - self.times_s[i]) / T
        out = []
        for c in self._coeffs[i]:
            x = dx = ddx = 0.0
            for ck in reversed(c):  # Horner for the polynomial and its two derivatives in tau
                ddx, dx, x = ddx * tau + 2 * dx, dx * tau + x, x * tau + ck
            out.append((x, dx / T, ddx / (T * T)))
        (y, vy, ay), (z, vz, az), (th, om, al) = out
        return (y, z, vy, vz, ay, az, th, om, al)


def waypoint_times(
    points: Sequence[tuple[float, float, float]],
    speed_mps: float,
    angular_speed_radps: float,
    loop: bool = False,
    minimize: str = "snap",
    t0_s: float = 0.0,
    samples_per_segment: int = 400,
) -> tuple[float, ...]:
    """Times for ``Waypoints`` through ``points`` whose peak speed is ``speed_mps`` and peak angular
    rate at most ``angular_speed_radps`` (or the other way round, whichever binds).

    Each segment first gets a duration in proportion to its length at that speed (or its turn at
    that rate, whichever is longer); then all are scaled by one factor. Scaling every time by k
    turns the optimal spline p(t) into p(t / k) (the conditions and the optimum are invariant), so
    its peak speed divides by k exactly: k is the sampled peak over the limit.
    """
    if not (speed_mps > 0 and angular_speed_radps > 0):
        raise ValueError("waypoint speed limits must be positive")
    pts = list(points) + ([points[0]] if loop else [])
    durations = []
    for (y0, z0, th0), (y1, z1, th1) in zip(pts, pts[1:]):
        d = max(math.hypot(y1 - y0, z1 - z0) / speed_mps, abs(th1 - th0) / angular_speed_radps)
        if not d > 0:
            raise ValueError("consecutive waypoints must differ (in position or angle) to be timed by speed")
        durations.append(d)
    times = tuple(float(t) for t in np.concatenate([[0.0], np.cumsum(durations)]))
    path = Waypoints(tuple(points), times, loop, minimize)
    peak_v = peak_w = 0.0
    for t in np.linspace(0.0, times[-1], samples_per_segment * len(durations) + 1):
        f = path.floats(float(t))
        peak_v, peak_w = max(peak_v, math.hypot(f[2], f[3])), max(peak_w, abs(f[7]))
    k = max(peak_v / speed_mps, peak_w / angular_speed_radps)
    return tuple(t0_s + k * t for t in times)
