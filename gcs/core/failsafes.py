"""The failsafe conditions computed from one tick's values (pure: the runtime feeds it, acts on it).

Each returns the reason as text for the run log, or None. Counters make "for N ticks" conditions
robust to a single bad tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from gcs.core.frames import planar_angle_to_q_ned_frd, q_ned_frd_to_planar_angle
from gcs.core.types import AllocationStatus, Cone, VehicleSetpoint


@dataclass(frozen=True)
class Thresholds:
    infeasible_ticks: int = 50
    cone_margin_rad: float = math.radians(5.0)
    cone_ticks: int = 25
    geofence_y_m: tuple[float, float] = (-20.0, 20.0)
    geofence_z_m: tuple[float, float] = (-5.0, 15.0)
    deviation_m: float = 0.3  # a vehicle this far from its reference ...
    deviation_ticks: int = 20  # ... for this many ticks is not following its setpoints


def outside_cone_rad(angle_rad: float, cone: Cone) -> float:
    """How far an angle lies outside a cone (0 inside), wrapping at +-pi about the cone's middle."""
    mid = 0.5 * (cone.min_rad + cone.max_rad)
    a = mid + math.remainder(angle_rad - mid, 2.0 * math.pi)
    return max(0.0, cone.min_rad - a, a - cone.max_rad)


def limited(sp: VehicleSetpoint, tilt_max_rad: float, thrust_max_norm: float) -> VehicleSetpoint:
    """A setpoint within the configured tilt and thrust limits (planar tilt about x; unchanged if inside)."""
    phi = q_ned_frd_to_planar_angle(sp.q_NED_FRD)
    if abs(phi) <= tilt_max_rad and sp.thrust_norm <= thrust_max_norm:
        return sp
    phi = max(-tilt_max_rad, min(tilt_max_rad, phi))
    return VehicleSetpoint(planar_angle_to_q_ned_frd(phi), min(sp.thrust_norm, thrust_max_norm))


def outside_fence(p_W_m: Sequence[float], th: Thresholds) -> bool:
    (y0, y1), (z0, z1) = th.geofence_y_m, th.geofence_z_m
    return not (y0 <= p_W_m[0] <= y1 and z0 <= p_W_m[1] <= z1)


class FailsafeMonitor:
    def __init__(self, thresholds: Thresholds, cones: tuple[Cone, Cone]):
        self.th, self.cones = thresholds, cones
        self._infeasible = 0
        self._outside = [0, 0]
        self._deviating: list[int] = []

    def deviating(self, errors_m: Sequence[float | None]) -> tuple[int, str] | None:
        """The first vehicle (index, reason) that has been off its reference for too long (None: skip it)."""
        th = self.th
        if len(self._deviating) != len(errors_m):
            self._deviating = [0] * len(errors_m)
        for j, e in enumerate(errors_m):
            self._deviating[j] = self._deviating[j] + 1 if e is not None and e > th.deviation_m else 0
            if self._deviating[j] >= th.deviation_ticks:
                return j, f"vehicle {j + 1}: {e:.2f} m off its reference for {self._deviating[j]} ticks"
        return None

    def check(self, status: AllocationStatus, cable_angles_B_rad: Sequence[float], tensioned: bool,
              box_p_W_m: Sequence[float], vehicles_p_W_m: Sequence[Sequence[float] | None]) -> str | None:
        """One tick: the allocation's status, each robot's measured pull angle in {B} (judged only
        while the cables carry the box), and positions for the geofence (None: a vehicle not heard)."""
        th = self.th
        self._infeasible = self._infeasible + 1 if status is AllocationStatus.INFEASIBLE_BEST_EFFORT else 0
        if self._infeasible >= th.infeasible_ticks:
            return f"allocation infeasible for {self._infeasible} ticks"
        for i, (angle, cone) in enumerate(zip(cable_angles_B_rad, self.cones)):
            out = outside_cone_rad(angle, cone) if tensioned else 0.0
            self._outside[i] = self._outside[i] + 1 if out > th.cone_margin_rad else 0
            if self._outside[i] >= th.cone_ticks:
                return f"cable {i + 1} angle {math.degrees(angle):.0f} deg outside its cone " \
                       f"[{math.degrees(cone.min_rad):.0f}, {math.degrees(cone.max_rad):.0f}] deg for {self._outside[i]} ticks"
        if outside_fence(box_p_W_m, th):
            return f"box outside the geofence at ({box_p_W_m[0]:.2f}, {box_p_W_m[1]:.2f}) m"
        for n, p in enumerate(vehicles_p_W_m, start=1):
            if p is not None and outside_fence(p, th):
                return f"vehicle {n} outside the geofence at ({p[0]:.2f}, {p[1]:.2f}) m"
        return None
