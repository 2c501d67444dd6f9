"""What flows into and out of the mission step (``gcs.core.mission_step.MissionCore.step``).

The flight runtime fills ``StepInput`` from its MAVLink links and the mocap source; the in-process
simulation fills it from the plant and its PX4 models. Both carry out ``StepOutput`` the same way:
send the setpoints, issue the commands, report each command's outcome in a later input.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from gcs.core.failsafes import Limits, Thresholds
from gcs.core.mission import MissionTiming, Phase
from gcs.core.records import MissionEvent, TickRecord
from gcs.core.types import BoxState, EstimatorPosition, VehicleSetpoint, VehicleState


@dataclass(frozen=True)
class VehicleInput:
    """One vehicle as the GCS sees it at this tick."""

    sysid: int
    state: VehicleState | None  # in the plane; None before the first position and attitude
    heartbeat_age_s: float  # of the newest HEARTBEAT or CURRENT_MODE (the autopilot's status); inf before one
    telemetry_age_s: float  # age of the newest position or attitude
    mode: str  # PX4 mode name (gcs.core.px4_modes), e.g. "OFFBOARD", "HOLD", "LAND"
    armed: bool
    landed: bool | None = None  # EXTENDED_SYS_STATE's landed state, None where not reported
    # Out of the plane (NED north, positive north; 0 in the planar simulation's own frame), with
    # ``state``: north position and velocity (LOCAL_POSITION_NED x, vx), and the pitch of the thrust
    # axis and the heading (gcs.core.frames.q_ned_frd_to_attitude of ATTITUDE_QUATERNION).
    north_m: float = 0.0
    north_mps: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    estimator: EstimatorPosition | None = None  # None where the vehicle reports nothing of it


class CommandKind(str, enum.Enum):
    SET_MODE = "set_mode"
    ARM = "arm"
    DISARM = "disarm"
    LAND = "land"


@dataclass(frozen=True)
class Command:
    """A command to some vehicles (indices 0-3), answered by one ``CommandOutcome`` in a later input."""

    command_id: int
    kind: CommandKind
    vehicles: tuple[int, ...]
    mode: str | None = None  # SET_MODE: the PX4 mode name


@dataclass(frozen=True)
class CommandOutcome:
    command_id: int
    error: str | None = None  # None: every vehicle accepted it


@dataclass(frozen=True)
class StepInput:
    t_s: float  # the box pose's timestamp: the mission's clock
    box: BoxState | None
    box_age_s: float  # how long ago the pose arrived (inf: never)
    vehicles: tuple[VehicleInput, ...]
    elapsed_s: float  # since the mission loop began (wall time in flight, simulated time in simulation)
    aborts: int = 0  # operator aborts (Ctrl-C) so far
    outcomes: tuple[CommandOutcome, ...] = ()  # commands finished since the last step
    box_north_m: float = 0.0  # the box's NED north (ATT_POS_MOCAP x): out of the plane, positive north


@dataclass(frozen=True)
class StepOutput:
    setpoints: tuple[VehicleSetpoint | None, ...]  # per vehicle; None: send it nothing this tick
    commands: tuple[Command, ...]
    events: tuple[MissionEvent, ...]
    record: TickRecord | None  # None on ticks that computed no control (start sequence, failsafe)
    phase: Phase
    done: bool


@dataclass(frozen=True)
class MissionSettings:
    """Everything the mission step needs besides its collaborators (built from the TOML by gcs.build)."""

    rate_hz: float
    timing: MissionTiming
    limits: Limits
    thresholds: Thresholds
    stale_s: float  # box pose or vehicle state older than this: stop streaming
    heartbeat_timeout_s: float
    descent_speed_mps: float
    offboard_loss_timeout_s: float  # PX4's COM_OF_LOSS_T, as set in preflight
    timeout_s: float  # the whole mission: then a team descent
    failsafe_wait_s: float  # after the stream stopped: how long to watch PX4 take over before ending
    send_setpoints: bool  # False: dry run, compute only
    arm: bool  # False: never arm (connect without --arm)
