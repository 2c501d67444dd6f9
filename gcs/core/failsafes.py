"""The failsafe conditions computed from one tick's values (pure: the mission step feeds it, acts on it).

Each returns the reason as text for the run log, or None. Counters make "for N ticks" conditions
robust to a single bad tick. A NaN anywhere counts as a violation, never as inside a limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from gcs.core.frames import attitude_q_ned_frd, q_ned_frd_to_attitude
from gcs.core.types import AllocationStatus, Cone, EstimatorPosition, VehicleSetpoint


@dataclass(frozen=True)
class Limits:
    """Hard limits on what is sent and where the team may be (world plane, metres)."""

    geofence_y_m: tuple[float, float]
    geofence_z_m: tuple[float, float]
    thrust_max_norm: float
    tilt_max_rad: float


@dataclass(frozen=True)
class Thresholds:
    infeasible_ticks: int  # consecutive best-effort allocations
    cone_margin_rad: float  # a cable angle (allocated or measured) this far outside its cone ...
    cone_ticks: int  # ... for this many ticks
    deviation_m: float  # a vehicle this far from its reference ...
    deviation_ticks: int  # ... for this many ticks is not following its setpoints
    saturation_s: float  # a vehicle's thrust at the limit this long: the team cannot carry the box
    lift_clearance_m: float  # the box must be this far above its rest height at the end of the lift
    out_of_plane_m: float = 1.0  # a vehicle or the box this far north or south of its start: team descent
    estimator_loss_s: float = 0.5  # a flying vehicle's estimator without a position this long: it is lost


def outside_cone_rad(angle_rad: float, cone: Cone) -> float:
    """How far an angle lies outside a cone (0 inside, NaN for NaN), wrapping at +-pi about the cone's middle."""
    mid = 0.5 * (cone.min_rad + cone.max_rad)
    a = mid + math.remainder(angle_rad - mid, 2.0 * math.pi)
    if math.isnan(a):
        return math.nan
    return max(0.0, cone.min_rad - a, a - cone.max_rad)


def limited(sp: VehicleSetpoint, tilt_max_rad: float, thrust_max_norm: float) -> VehicleSetpoint | None:
    """A setpoint within the configured tilt and thrust limits: planar tilt and pitch each within the
    tilt limit, the heading kept (unchanged if inside).

    None for a setpoint with a non-finite component: there is nothing safe to send. Clipping a NaN
    tilt gave the maximum tilt with the thrust kept; any stand-in (level at hover thrust, level at
    zero thrust) is a guess at a state the GCS no longer knows. Sending nothing hands the vehicle to
    PX4's offboard-loss failsafe (COM_OF_LOSS_T, then Land, set in preflight), as a stale box pose
    does, and the mission step treats it as that failsafe."""
    if not all(math.isfinite(c) for c in (*sp.q_NED_FRD, sp.thrust_norm)):
        return None
    phi, pitch, yaw = q_ned_frd_to_attitude(sp.q_NED_FRD)
    if abs(phi) <= tilt_max_rad and abs(pitch) <= tilt_max_rad and sp.thrust_norm <= thrust_max_norm:
        return sp
    phi = max(-tilt_max_rad, min(tilt_max_rad, phi))
    pitch = max(-tilt_max_rad, min(tilt_max_rad, pitch))
    return VehicleSetpoint(attitude_q_ned_frd(phi, pitch, yaw), min(sp.thrust_norm, thrust_max_norm))


def outside_fence(p_W_m: Sequence[float], limits: Limits) -> bool:
    (y0, y1), (z0, z1) = limits.geofence_y_m, limits.geofence_z_m
    return not (y0 <= p_W_m[0] <= y1 and z0 <= p_W_m[1] <= z1)


class FailsafeMonitor:
    def __init__(self, thresholds: Thresholds, limits: Limits, cones: tuple[Cone, Cone]):
        self.th, self.limits, self.cones = thresholds, limits, cones
        self._infeasible = 0
        self._outside = {"allocated": [0, 0], "measured": [0, 0]}
        self._deviating: list[int] = []
        self._saturated_since: list[float | None] = []
        self._no_position_since: dict[int, float] = {}  # per vehicle index: since when (s, mission clock)

    def deviating(self, errors_m: Sequence[float | None]) -> tuple[int, str] | None:
        """The first vehicle (index, reason) that has been off its reference for too long (None: skip it)."""
        th = self.th
        if len(self._deviating) != len(errors_m):
            self._deviating = [0] * len(errors_m)
        for j, e in enumerate(errors_m):
            self._deviating[j] = self._deviating[j] + 1 if e is not None and not e <= th.deviation_m else 0
            if self._deviating[j] >= th.deviation_ticks:
                return j, f"vehicle {j + 1}: {e:.2f} m off its reference for {self._deviating[j]} ticks"
        return None

    def saturated(self, t_s: float, thrusts_norm: Sequence[float | None]) -> str | None:
        """Thrust asked at or beyond the limit by one vehicle for ``saturation_s`` (None: not commanded)."""
        if len(self._saturated_since) != len(thrusts_norm):
            self._saturated_since = [None] * len(thrusts_norm)
        limit = self.limits.thrust_max_norm
        for j, thrust in enumerate(thrusts_norm):
            at_limit = thrust is not None and not thrust < limit
            since = self._saturated_since[j]
            since = (t_s if since is None else since) if at_limit else None  # set exactly when at the limit
            self._saturated_since[j] = since
            if since is not None and t_s - since >= self.th.saturation_s:
                return f"thrust saturated: vehicle {j + 1} at the {limit:g} limit for {t_s - since:.1f} s"
        return None

    def position_lost(self, t_s: float, j: int, estimator: EstimatorPosition | None) -> str | None:
        """Vehicle j's estimator without a horizontal or vertical position for ``estimator_loss_s``
        (None: not reported, never judged). PX4 flies OFFBOARD attitude on without a position and does
        not failsafe: the GCS would steer the team on a dead-reckoned, drifting position."""
        if estimator is None or (estimator.horizontal and estimator.vertical):
            self._no_position_since.pop(j, None)
            return None
        since = self._no_position_since.setdefault(j, t_s)
        if t_s - since < self.th.estimator_loss_s:
            return None
        return f"estimator lost its position ({estimator.why or 'no position'}) for {t_s - since:.1f} s"

    def saturating(self, j: int) -> bool:
        """Whether vehicle j's thrust is at its limit now (its deviation is then the saturation's doing)."""
        return j < len(self._saturated_since) and self._saturated_since[j] is not None

    def _cone(self, kind: str, angles_B_rad: Sequence[float | None]) -> str | None:
        counts = self._outside[kind]
        for i, (angle, cone) in enumerate(zip(angles_B_rad, self.cones)):
            out = 0.0 if angle is None else outside_cone_rad(angle, cone)
            counts[i] = counts[i] + 1 if not out <= self.th.cone_margin_rad else 0
            if counts[i] >= self.th.cone_ticks:
                assert angle is not None  # a count grows only on a judged angle (cone_ticks >= 1)
                return (
                    f"{kind} cable {i + 1} angle {math.degrees(angle):.0f} deg outside its cone "
                    f"[{math.degrees(cone.min_rad):.0f}, {math.degrees(cone.max_rad):.0f}] deg for {counts[i]} ticks"
                )
        return None

    def check(
        self,
        status: AllocationStatus,
        allocated_angles_B_rad: Sequence[float | None],
        measured_angles_B_rad: Sequence[float | None],
        box_p_W_m: Sequence[float],
        vehicles_p_W_m: Sequence[Sequence[float] | None],
    ) -> str | None:
        """One tick: the allocation's status; each robot's allocated pull angle in {B} (None: no pull asked),
        which leaves the cone before the cable does; its measured angle (None: not judged, e.g. while the
        cables do not carry the box); positions for the geofence (None: a vehicle not heard)."""
        th = self.th
        self._infeasible = self._infeasible + 1 if status is AllocationStatus.INFEASIBLE_BEST_EFFORT else 0
        if self._infeasible >= th.infeasible_ticks:
            return f"allocation infeasible for {self._infeasible} ticks"
        why = self._cone("allocated", allocated_angles_B_rad) or self._cone("measured", measured_angles_B_rad)
        if why is not None:
            return why
        if outside_fence(box_p_W_m, self.limits):
            return f"box outside the geofence at ({box_p_W_m[0]:.2f}, {box_p_W_m[1]:.2f}) m"
        for n, p in enumerate(vehicles_p_W_m, start=1):
            if p is not None and outside_fence(p, self.limits):
                return f"vehicle {n} outside the geofence at ({p[0]:.2f}, {p[1]:.2f}) m"
        return None
