"""What the runtime reports each tick and on each event, for whoever observes a mission.

Observers (the run log, the Zenoh publisher, the progress line) get these values by a plain call on
the control loop: they must return at once (queue or drop), never block or do I/O inline.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from gcs.core.types import AllocationResult, BoxState, Cone, Estimates, Reference, VehicleSetpoint, VehicleState
from vehicle_bridge.link import LinkHealth, VehicleTelemetry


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
    cable_angles_B_rad: tuple[float, float]  # of each robot's measured pull direction (box frame)
    cones: tuple[Cone, Cone]
    estimates: Estimates | None
    vehicles: tuple[VehicleState, ...]
    setpoints: tuple[VehicleSetpoint, ...]  # as sent (after the limits); empty when nothing was sent
    telemetry: tuple[VehicleTelemetry, ...]
    health: tuple[LinkHealth, ...]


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
