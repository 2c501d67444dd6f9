"""The mission as a pure plan: phases, the box reference through all of them, tension and adaptation.

Time-driven once every vehicle is armed in OFFBOARD (t = t_start):
take up slack (box reference on the ground, cable tension fed forward at a small fraction) ->
lift (tension ramps to full, then the reference rises) -> transfer (quintic blend onto the tracking
trajectory, matching its velocity) -> track -> return (blend to a hover point above the ground) ->
set down -> release (tension ramps to zero) -> land. Adaptation is frozen while the box rests on
the ground.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from gcs.trajectory import Blend, Piecewise, SetPoint, Shifted, Trajectory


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
    SET_DOWN = "set_down"
    RELEASE = "release"
    LAND = "land"
    DONE = "done"
    FAILSAFE = "failsafe"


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
