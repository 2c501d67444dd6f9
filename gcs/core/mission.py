"""The mission as a pure plan: phases, the box reference through all of them, tension and adaptation.

Time-driven once every vehicle is armed in OFFBOARD (t = t_start):
take up slack (box reference on the ground, cable tension fed forward at a small fraction) ->
lift (tension ramps to full, then the reference rises) -> transfer (convex blend from the hover point
onto the moving tracking trajectory, ``Blend``: never below the lower of the two, continuous through
jerk) -> track -> return (blend back to the hover point) ->
set down -> release (tension ramps to zero) -> land. Adaptation is frozen while the box rests on
the ground.

A failsafe replaces the rest of the plan by a ``DescentPlan``: from wherever the reference is, the
box goes straight down to the ground at a bounded speed, the tension is released, and all land.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from gcs.core.trajectory import Blend, Brake, Handover, Piecewise, SetPoint, Shifted, Trajectory, VerticalLine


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
    """Phase durations (s), lift height and slack tension fraction; gcs.build.mission_timing_of fills them
    from [mission] (the defaults live in gcs.config.MissionConfig alone)."""

    stream_s: float
    slack_s: float
    ramp_s: float
    lift_height_m: float
    lift_s: float
    transfer_s: float
    track_s: float
    return_s: float
    set_down_s: float
    release_s: float
    slack_tension_fraction: float


def planned_flight_s(k: MissionTiming) -> float:
    """From the start of the plan (all vehicles armed in OFFBOARD) to the landing, s."""
    return k.slack_s + k.ramp_s + k.lift_s + k.transfer_s + k.track_s + k.return_s + k.set_down_s + k.release_s


@dataclass(frozen=True)
class Step:
    """What the plan asks for at one instant."""

    phase: Phase
    tension_scale: float
    adapt: bool


class MissionPlan:
    """The reference and the phase schedule from the moment all vehicles fly in OFFBOARD."""

    def __init__(
        self, ground_pose: tuple[float, float, float], track: Trajectory, t_start_s: float, timing: MissionTiming
    ):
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
        segments: list[tuple[float, Trajectory]] = [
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


@dataclass(frozen=True)
class LandBraking:
    """How PX4's Land brakes a vehicle from its vertical speed onto the landing speed: its trajectory
    smoother, jerk-limited (MPC_JERK_AUTO) and acceleration-limited (MPC_ACC_UP_MAX, MPC_ACC_DOWN_MAX;
    PX4 v1.16's defaults), from zero acceleration to zero acceleration. The speed profile is symmetric,
    so the vehicle covers the mean of the two speeds times the braking time."""

    jerk_mps3: float = 4.0
    acc_up_mps2: float = 4.0
    acc_down_mps2: float = 3.0

    def duration_s(self, vz0_mps: float, vz1_mps: float) -> float:
        """Time to change the vertical speed (up +) from vz0 to vz1."""
        dv = abs(vz1_mps - vz0_mps)
        acc = self.acc_up_mps2 if vz1_mps > vz0_mps else self.acc_down_mps2
        if math.sqrt(dv * self.jerk_mps3) <= acc:  # the acceleration peaks below its limit
            return 2.0 * math.sqrt(dv / self.jerk_mps3)
        return dv / acc + acc / self.jerk_mps3


@dataclass(frozen=True)
class LostLanding:
    """A vehicle that lost its link, as the box must follow it: where the box would be (the vehicle's
    predicted position less its nominal offset, m) when PX4's failsafe switches it to Land at ``t_s``,
    and the vehicle's vertical speed then (m/s, up +)."""

    y_m: float
    z_m: float
    t_s: float
    vz_mps: float = 0.0


class DescentPlan:
    """The failsafe's coordinated team descent, from the plan's reference at t0.

    It does what PX4's Land does to a vehicle that lost its link (COM_OBL_RC_ACT = Land), so the
    team stays in formation with it: within ``ramp_s`` a ``Handover`` brakes the reference from its
    state at t0 onto a vertical line through the horizontal position of t0 (overshooting and coming
    back, as a position loop would) going down at ``speed_mps`` (PX4's MPC_LAND_SPEED); straight
    down; a ``Handover`` of ``ramp_s`` into the box's resting pose (level, 1 cm into the ground).
    Release: the tension ramps from ``scale0`` to zero; then land. A box that never left the ground
    is only released. Every piece joins the next through jerk.

    Heights (T = ramp_s, v = speed_mps), so that the box never goes below its resting pose nor down
    faster than v (or than the reference already was): the line is at z + (vz - v) T / 2 +
    max(az, 0) T^2 / 10 at t1, where braking from z, vz, az at t0 naturally ends (the septic's speed
    is then the quintic smoothstep from vz to -v plus the fading of an upward az; a downward az, if
    counted, would carry it past -v); the slow-down covers v T / 2 and starts that far above the
    resting height; the line covers v c in between: v (T + c) = z - z_rest + vz T / 2 +
    max(az, 0) T^2 / 10 =: drop. Too low for c >= 0 at full speed, the box descends slower (c = 0);
    with drop <= v T / 10 (the end of a set-down), where the septic would follow the reference's
    deceleration below the ground, it is blended (``Blend``: never below the lower of the two)
    straight into the resting pose. Braking is not a ``Blend``: that would follow the reference's
    motion for a while, then make up for it, up to 40% faster down than asked.

    With a lost vehicle (``through``), formation comes first. Until PX4 switches it to Land it flies
    our last setpoint, carried on as the plan was: so does the box. Then PX4 brakes it onto the
    landing speed (``braking``) and holds its horizontal position: the box brakes with it, by a
    ``Brake`` (a quintic: continuous to acceleration, gentler than the septic) of the longer of
    ``ramp_s`` and the vehicle's braking time, onto the line the vehicle descends on, whatever the
    box's height (the line starts no lower than the resting height). A line that ignored the braking
    (straight down from the switch) was measured 0.3-0.4 m below the lost vehicle of a climbing
    team: its cable tilted the box by 20-30 deg.
    """

    def __init__(
        self,
        reference: Trajectory,
        t0_s: float,
        ground_pose: tuple[float, float, float],
        lifted: bool,
        scale0: float,
        speed_mps: float,
        release_s: float,
        ramp_s: float = 1.0,
        through: LostLanding | None = None,
        braking: LandBraking = LandBraking(),
    ):
        """``through``: the vehicle that lost its link and lands on its own, for the box to fly in
        formation with (its predicted path, less its offset)."""
        y, z, _, vz, _, az, theta, _, _ = reference.floats(t0_s)
        self.t0_s, self.scale0, self.release_s = t0_s, scale0, release_s
        if not lifted:
            self.reference: Trajectory = SetPoint(y, z, theta)
            self.release_start_s, self.land_start_s = t0_s, t0_s + release_s
            return
        T, t_brake, rest_z, v = ramp_s, t0_s, ground_pose[1] - 0.01, speed_mps
        z1 = None  # the line's height at t1
        brake: type[Brake] | type[Handover] = Handover
        if through is not None:  # formation with the lost vehicle first, however low
            t_brake = max(t0_s, through.t_s)
            braking_s = braking.duration_s(through.vz_mps, -v)
            T = max(ramp_s, braking_s)
            # Where the vehicle is at the end of the box's braking: braked, then straight down.
            z_end = through.z_m + 0.5 * (through.vz_mps - v) * braking_s - v * (T - braking_s)
            y, z1 = through.y_m, max(rest_z, z_end)
            brake = Brake
            v = min(v, 2.0 * (z1 - rest_z) / T)  # the slow-down (v T / 2) must fit above the resting height
        t1 = t_brake + T
        rest = SetPoint(y, rest_z, ground_pose[2])
        if z1 is None:
            drop_m = z - rest_z + 0.5 * vz * T + 0.1 * max(az, 0.0) * T * T  # drop, see above
            if drop_m <= 0.1 * v * T:
                self.reference = Piecewise(((t0_s, Blend(reference, rest, t0_s, T)), (t1, rest)))
                self.release_start_s, self.land_start_s = t1, t1 + release_s
                return
            v = min(v, drop_m / T)
            z1 = z + 0.5 * (vz - v) * T + 0.1 * max(az, 0.0) * T * T
        line = VerticalLine(y, z1, -v, t1, theta)
        t2 = max(t1, t1 + (z1 - rest_z - 0.5 * v * T) / v) if v > 0.0 else t1
        end = t2 + T
        pieces: list[tuple[float, Trajectory]] = []
        if t_brake > t0_s:  # the lost vehicle flies our last setpoint until then: the plan flies on
            pieces.append((t0_s, reference))
        pieces += [(t_brake, brake(reference, line, t_brake, T)), (t1, line), (t2, Handover(line, rest, t2, T))]
        self.reference = Piecewise((*pieces, (end, rest)))
        self.release_start_s, self.land_start_s = end, end + release_s

    def step(self, t_s: float) -> Step:
        if t_s < self.release_start_s:
            return Step(Phase.DESCEND, self.scale0, False)
        if t_s < self.land_start_s:
            frac = (t_s - self.release_start_s) / self.release_s
            return Step(Phase.RELEASE, self.scale0 * max(0.0, 1.0 - frac), False)
        return Step(Phase.LAND, 0.0, False)


def lowest_point(plan: MissionPlan, until_phase: Phase = Phase.SET_DOWN, dt_s: float = 0.02) -> tuple[float, float]:
    """(z_min_m, t_s): the lowest planned box reference from the plan's start until ``until_phase``
    starts, sampled every ``dt_s`` (for a preflight check to refuse a plan that goes below rest)."""
    t0_s, t1_s = plan.t_start_s, plan.starts[until_phase]
    n = max(1, math.ceil((t1_s - t0_s) / dt_s))
    return min((plan.reference.floats(t)[1], t) for t in (t0_s + i * (t1_s - t0_s) / n for i in range(n)))
