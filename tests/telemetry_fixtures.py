"""A representative TickRecord (mid-track, adaptive law, four healthy links) for telemetry tests and benches."""

from __future__ import annotations

import math

import numpy as np

from gcs.config import TelemetryConfig
from gcs.core.frames import planar_angle_to_q_ned_frd
from gcs.core.records import TickRecord
from gcs.core.types import (
    AllocationResult,
    AllocationStatus,
    BoxState,
    Cone,
    Estimates,
    Reference,
    Tensions,
    VehicleSetpoint,
    VehicleState,
)
from gcs.telemetry.publisher import MissionInfo
from vehicle_bridge.link import LinkHealth, VehicleTelemetry

OFFBOARD = 6 << 16
CONES = (Cone(math.radians(115), math.radians(165)), Cone(math.radians(25), math.radians(75)))
BOUNDS = {"mass_kg": [0.02, 2.0], "beta1_kgm": [0.01, 5.0], "beta2": [-5.0, 5.0]}


def sample_record(t_s: float = 12.5, healthy: bool = True, phase: str = "track") -> TickRecord:
    box = BoxState(t_s, (0.51, 2.49), 0.004, (0.1, -0.02), 0.01)
    ref = Reference(t_s, (0.5, 2.5), (0.1, 0.0), (0.0, -1.0), 0.0, 0.0, 0.0)
    alloc = AllocationResult(
        Tensions.from_vector(np.array([-0.4, 0.5, 0.4, 0.5])), AllocationStatus.OPTIMAL, 2e-7, ("cap1",), 2.1e-4
    )
    vehicles = tuple(VehicleState(t_s, (0.5 + (-1) ** j * 1.5, 4.4), (0.1, 0.0), 0.05, 0.0) for j in range(4))
    setpoints = tuple(VehicleSetpoint(planar_angle_to_q_ned_frd(0.05), 0.52) for _ in range(4))
    telemetry = tuple(
        VehicleTelemetry(
            j + 1,
            1.0,
            True,
            OFFBOARD,
            4,
            2,
            1.0,
            int(t_s * 1e3),
            (0.0, 0.5, -4.4),
            (0.0, 0.1, 0.0),
            1.0,
            planar_angle_to_q_ned_frd(0.05),
            (-0.0, 0.0, 0.0),
            16.0,
            90,
            True,
        )
        for j in range(4)
    )
    health = tuple(LinkHealth(0.3 if healthy else 9.0, 0.01, 0.0, 5000, 0, False) for _ in range(4))
    return TickRecord(
        t_s,
        phase,
        t_s - 3.0,
        box,
        ref,
        (0.1, 1.0, 0.02),
        alloc,
        1.0,
        alloc.tensions,
        (math.radians(140), math.radians(40)),
        CONES,
        Estimates(0.098, 0.1, (0.5, -0.8), (-0.5, -0.8)),
        vehicles,
        setpoints,
        setpoints,
        telemetry,
        health,
    )


def sample_info(mission_id: str = "test") -> MissionInfo:
    return MissionInfo(
        mission_id, "adaptive", BOUNDS, 1.5, {"path": "configs/emulator.toml", "title": "test", "digest": "sha256:0"}
    )


def loopback_telemetry(port: int, **changes) -> TelemetryConfig:
    """[telemetry] peer listening on 127.0.0.1:port (never the default 7447 in tests)."""
    return TelemetryConfig(listen=[f"tcp/127.0.0.1:{port}"], **changes)
