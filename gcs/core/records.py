"""What the mission step reports each tick and on each event, for whoever observes a mission.

Observers (the run log, the Zenoh publisher, the progress line) get these values by a plain call on
the control loop: they must return at once (queue or drop), never block or do I/O inline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

from gcs.core.types import (
    AllocationResult,
    BoxState,
    Cone,
    Estimates,
    Reference,
    Tensions,
    VehicleSetpoint,
    VehicleState,
)


@dataclass(frozen=True, eq=False)
class TickRecord:
    """One control tick: the state it read, what it computed and what it sent (t_s: box pose time)."""

    t_s: float
    phase: str
    t_mission_s: float  # since all vehicles flew in OFFBOARD
    box: BoxState
    reference: Reference
    request: tuple[float, float, float]  # what was allocated: wrench [N, N, N m] (PD) or adaptive v [N, N, N]
    allocation: AllocationResult  # before the mission's tension scale
    tension_scale: float  # 0..1, the mission's ramp on the allocated tensions
    tensions: Tensions  # what the vehicles were asked to realise: the allocation times the scale
    cable_angles_B_rad: tuple[float, float]  # of each robot's measured pull direction (box frame)
    cones: tuple[Cone, Cone]
    estimates: Estimates | None
    vehicles: tuple[VehicleState, ...]
    commanded: tuple[VehicleSetpoint, ...]  # after the limits, whether sent or not (dry run, lost vehicle)
    setpoints: tuple[VehicleSetpoint, ...]  # as sent; empty when nothing was sent
    # The links' own telemetry and health values (vehicle_bridge.link), added by the flight runtime
    # for the telemetry publisher; empty in simulation.
    telemetry: tuple[Any, ...] = ()
    health: tuple[Any, ...] = ()
    # Out of the plane (m, NED north positive): each vehicle's and the box's north position less
    # its north when the plan began.
    out_of_plane_m: tuple[float, ...] = ()
    box_out_of_plane_m: float = 0.0


@dataclass(frozen=True)
class MissionEvent:
    """Something an operator should hear about (kind: phase, failsafe, mode, slip, command, info)."""

    t_s: float
    kind: str
    text: str
    vehicle: int | None = None  # sysid, when it concerns one vehicle


class Observer(Protocol):
    def on_tick(self, record: TickRecord) -> None: ...

    def on_event(self, event: MissionEvent) -> None: ...


# The adaptive estimates in every run log: physical for both laws (the symmetric law's J = beta1 p_y,
# p_z = beta2 p_y with the model's p_y), then the symmetric law's own beta1 = J / p1_y, beta2 = p1_z / p1_y.
ESTIMATE_COLUMNS = (
    "mass_hat_kg",
    "inertia_hat_kgm2",
    "p1y_hat_m",
    "p1z_hat_m",
    "p2y_hat_m",
    "p2z_hat_m",
    "beta1_hat_kgm",
    "beta2_hat",
)
TRUTH_COLUMNS = tuple(c.replace("_hat", "_true") for c in ESTIMATE_COLUMNS)


def estimate_values(est: Estimates | None) -> tuple[float, ...]:
    """The ``ESTIMATE_COLUMNS`` of one estimate (NaN without adaptation)."""
    if est is None:
        return (math.nan,) * len(ESTIMATE_COLUMNS)
    (p1y, p1z), (p2y, p2z) = est.p1_B_m, est.p2_B_m
    return (est.mass_kg, est.inertia_kgm2, p1y, p1z, p2y, p2z, est.beta1_kgm, est.beta2)


def truth_values(mass_kg: float, inertia_kgm2: float, p1_B_m, p2_B_m) -> dict[str, float]:
    """The ``TRUTH_COLUMNS`` of a true box."""
    return dict(zip(TRUTH_COLUMNS, estimate_values(Estimates(mass_kg, inertia_kgm2, tuple(p1_B_m), tuple(p2_B_m)))))


RUN_COLUMNS = (
    "t_s",
    "phase",
    "y_m",
    "z_m",
    "theta_rad",
    "ref_y_m",
    "ref_z_m",
    "ref_theta_rad",
    "pos_err_m",
    "theta_err_deg",
    "T1y_B_N",
    "T1z_B_N",
    "T2y_B_N",
    "T2z_B_N",
    "tension_scale",
    "alloc_status",
    *ESTIMATE_COLUMNS,
    "cable1_angle_B_deg",
    "cable2_angle_B_deg",
) + tuple(f"v{j}_{q}" for j in range(1, 5) for q in ("y_m", "z_m", "phi_deg", "thrust_norm"))
RUN_COLUMNS += ("box_out_of_plane_m",) + tuple(f"v{j}_out_of_plane_m" for j in range(1, 5))
TEXT_COLUMNS = ("phase", "alloc_status")


def run_row(r: TickRecord) -> tuple:
    """One mission.csv row (``RUN_COLUMNS``) of a tick (docs/run-log.md)."""
    box, ref, est = r.box, r.reference, r.estimates
    ey, ez = box.p_W_m[0] - ref.p_W_m[0], box.p_W_m[1] - ref.p_W_m[1]
    row = [
        r.t_s,
        r.phase,
        box.p_W_m[0],
        box.p_W_m[1],
        box.theta_rad,
        ref.p_W_m[0],
        ref.p_W_m[1],
        ref.theta_rad,
        math.hypot(ey, ez),
        math.degrees(box.theta_rad - ref.theta_rad),
        *r.tensions.T_B_N.ravel().tolist(),
        r.tension_scale,
        r.allocation.status.value,
        *estimate_values(est),
        math.degrees(r.cable_angles_B_rad[0]),
        math.degrees(r.cable_angles_B_rad[1]),
    ]
    for v, sp in zip(r.vehicles, r.commanded):
        row += [v.p_W_m[0], v.p_W_m[1], math.degrees(v.phi_rad), sp.thrust_norm]
    oop = r.out_of_plane_m or (math.nan,) * len(r.vehicles)
    row += [r.box_out_of_plane_m, *oop]
    return tuple(float(x) if not isinstance(x, str) else x for x in row)
