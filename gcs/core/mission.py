"""The mission as a pure plan: phases, the box reference through all of them, tension and adaptation.

Time-driven once every vehicle is armed in OFFBOARD (t = t_start):
take up slack (box reference on the ground, cable tension fed forward at a small fraction) ->
lift (tension ramps to full, then the reference rises) -> transfer (quintic blend onto the tracking
trajectory, matching its velocity) -> track -> return (blend to a hover point above the ground) ->
set down -> release (tension ramps to zero) -> land. Adaptation is frozen while the box rests on
the ground.

A failsafe replaces the rest of the plan by a ``DescentPlan``: from wherever the reference is, the
box goes straight down to the ground at a bounded speed, the tension is released, and all land.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


from gcs.core.trajectory import Blend, Piecewise, SetPoint, Shifted, Trajectory, VerticalLine


class Phase(str, enum.Enum):
    CONNECT = "connect"
    PREFLIGHT = "preflight"
    STREAM = "stream"
    OFFBOARD = "offboard"
    ARM = "arm"
    TAKE_UP_SLACK = "take_up_slack"
    LIFT = "lift"
    TRANSFER = "transfer"
    TRACK = "track"
    RETURN = "return"
    DESCEND = "descend"  # failsafe: the team lowers the box straight down, then releases and lands
    SET_DOWN = "set_down"
    RELEASE = "release"
    LAND = "land"
    DONE = "done"
    FAILSAFE = "failsafe"  # nothing is sent any more: PX4's own offboard-loss failsafe acts


@dataclass(frozen=True)
class MissionTiming:
    stream_s: float = 1.5
    slack_s: float = 3.0
    ramp_s: float = 2.0
    lift_height_m: float = 0.4
    lift_s: float = 3.0
    transfer_s: float = 5.0
    track_s: float = 20.0
    return_s: float = 5.0
    set_down_s: float = 3.0
    release_s: float = 2.0
    slack_tension_fraction: float = 0.15


@dataclass(frozen=True)
class Step:
    """What the plan asks for at one instant."""

    phase: Phase
    tension_scale: float
    adapt: bool


class MissionPlan:
    """The reference and the phase schedule from the moment all vehicles fly in OFFBOARD."""

    def __init__(self, ground_pose: tuple[float, float, float], track: Trajectory, t_start_s: float,
                 timing: MissionTiming = MissionTiming()):
        self.timing, self.t_start_s = timing, t_start_s
        y, z, th = ground_pose
        k = timing
        ground = SetPoint(y, z, th)
        hover = SetPoint(y, z + k.lift_height_m, th)
        below = SetPoint(y, z - 0.01, th)  # set down with a little pressure on the ground
        t = t_start_s
        self.starts: dict[Phase, float] = {}
        for phase, duration in (
            (Phase.TAKE_UP_SLACK, k.slack_s),
            (Phase.LIFT, k.ramp_s + k.lift_s),
            (Phase.TRANSFER, k.transfer_s),
            (Phase.TRACK, k.track_s),
            (Phase.RETURN, k.return_s),
            (Phase.SET_DOWN, k.set_down_s),
            (Phase.RELEASE, k.release_s),
        ):
            self.starts[phase] = t
            t += duration
        self.starts[Phase.LAND] = t
        s = self.starts
        tracking = Shifted(track, s[Phase.TRACK])
        segments = [
            (s[Phase.TAKE_UP_SLACK], ground),
            (s[Phase.LIFT] + k.ramp_s, Blend(ground, hover, s[Phase.LIFT] + k.ramp_s, k.lift_s)),
            (s[Phase.TRANSFER], Blend(hover, tracking, s[Phase.TRANSFER], k.transfer_s)),
            (s[Phase.TRACK], tracking),
            (s[Phase.RETURN], Blend(tracking, hover, s[Phase.RETURN], k.return_s)),
            (s[Phase.SET_DOWN], Blend(hover, below, s[Phase.SET_DOWN], k.set_down_s)),
            (s[Phase.RELEASE], below),
        ]
        self.reference = Piecewise(tuple(segments))

    def step(self, t_s: float, box_lifted: bool) -> Step:
        k, s = self.timing, self.starts
        phase = Phase.TAKE_UP_SLACK
        for p, start in s.items():
            if t_s >= start:
                phase = p
        if phase is Phase.TAKE_UP_SLACK:
            scale = k.slack_tension_fraction
        elif phase is Phase.LIFT:
            frac = min(1.0, (t_s - s[Phase.LIFT]) / k.ramp_s)
            scale = k.slack_tension_fraction + (1.0 - k.slack_tension_fraction) * frac
        elif phase is Phase.RELEASE:
            scale = max(0.0, 1.0 - (t_s - s[Phase.RELEASE]) / k.release_s)
        elif phase is Phase.LAND:
            scale = 0.0
        else:
            scale = 1.0
        adapt = box_lifted and phase in (Phase.LIFT, Phase.TRANSFER, Phase.TRACK, Phase.RETURN)
        return Step(phase, scale, adapt)


class DescentPlan:
    """The failsafe's coordinated team descent, from the plan's reference at t0.

    It does what PX4's Land does to a vehicle that lost its link (COM_OBL_RC_ACT = Land), so the
    team stays in formation with it: hold the horizontal position of t0 (a quintic brakes the
    reference there, overshooting and coming back as a position loop would) while the vertical speed
    goes to ``speed_mps`` (PX4's MPC_LAND_SPEED) within ``ramp_s``; straight down; a quintic slow-down
    of ``ramp_s`` into the box's resting pose (level, 1 cm into the ground). Release: the tension
    ramps from ``scale0`` to zero; then land. A box that never left the ground is only released.
    """

    def __init__(self, reference: Trajectory, t0_s: float, ground_pose: tuple[float, float, float],
                 lifted: bool, scale0: float, speed_mps: float, release_s: float, ramp_s: float = 1.0,
                 through: tuple[float, float, float] | None = None):
        """``through`` (y_m, z_m, t_s): a point the descent line must pass, to fly in formation with a
        vehicle that lost its link and lands on its own (its predicted path, less its offset)."""
        now = reference.at(t0_s)
        self.t0_s, self.scale0, self.release_s = t0_s, scale0, release_s
        (y, z), vz, theta = map(float, now.p_W_m), float(now.v_W_mps[1]), float(now.theta_rad)
        if not lifted:
            self.reference: Trajectory = SetPoint(y, z, theta)
            self.release_start_s, self.land_start_s = t0_s, t0_s + release_s
            return
        t1 = t0_s + ramp_s
        if through is None:
            z1 = z + 0.5 * (vz - speed_mps) * ramp_s  # where the speed-up ends
        else:
            y, z1 = through[0], through[1] - speed_mps * (t1 - through[2])
        rest = SetPoint(y, ground_pose[1] - 0.01, ground_pose[2])
        line = VerticalLine(y, z1, -speed_mps, t1, theta)
        # The slow-down covers speed * ramp / 2; start it that far above the resting height.
        t2 = max(t1, t1 + (z1 - rest.z_m - 0.5 * speed_mps * ramp_s) / speed_mps)
        end = t2 + ramp_s
        self.reference = Piecewise(((t0_s, Blend(reference, line, t0_s, ramp_s)), (t1, line),
                                    (t2, Blend(line, rest, t2, ramp_s)), (end, rest)))
        self.release_start_s, self.land_start_s = end, end + release_s

    def step(self, t_s: float) -> Step:
        if t_s < self.release_start_s:
            return Step(Phase.DESCEND, self.scale0, False)
        if t_s < self.land_start_s:
            frac = (t_s - self.release_start_s) / self.release_s
            return Step(Phase.RELEASE, self.scale0 * max(0.0, 1.0 - frac), False)
        return Step(Phase.LAND, 0.0, False)
