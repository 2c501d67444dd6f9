"""The mission as one pure step: from this tick's measurements to setpoints, commands and events.

``MissionCore.step`` is the whole mission logic, shared by flight (gcs/flight/runtime.py, an asyncio
shell around it) and the in-process simulation (sim_backend/mission_sim.py). It owns no socket,
clock or task: time and every measurement come in ``StepInput``; commands go out as values and
their outcomes come back in a later input.

Phases: stream idle setpoints -> OFFBOARD -> arm -> the time-driven plan (gcs.core.mission) ->
land -> done. Failsafes:
- stale box pose, or every vehicle stale: stop streaming; PX4's offboard-loss failsafe acts (we
  never stream a setpoint not recomputed from fresh state);
- a lost vehicle (link silent, state stale, out of OFFBOARD or disarmed in flight, off its
  reference, its estimator without a position for ``estimator_loss_s``), allocation infeasible,
  a cable's allocated or measured angle out of its cone, a vehicle's thrust saturated, the
  geofence, the box not lifted by the end of the lift, the mission timeout, a vehicle or the box
  farther out of the plane (north or south of where it was when the plan began) than
  ``out_of_plane_m`` or the operator's first abort: the coordinated team descent
  (``DescentPlan``) without the lost vehicles; a second abort lands everyone at once.
"""

from __future__ import annotations

import itertools
import math

from gcs.core.checks import MassCapacity, box_mass_model_kg, plan_checks
from gcs.core.control.box_controller import BoxController
from gcs.core.control.lead import aimed
from gcs.core.control.vehicles import CatenaryLayer, OutOfPlane
from gcs.core.failsafes import FailsafeMonitor, limited
from gcs.core.frames import planar_angle_to_q_ned_frd
from gcs.core.mission import DescentPlan, LostLanding, MissionPlan, Phase, Step
from gcs.core.mission_io import Command, CommandKind, MissionSettings, StepInput, StepOutput, VehicleInput
from gcs.core.records import MissionEvent, TickRecord
from gcs.core.trajectory import Trajectory
from gcs.core.types import BoxState, Cone, Tensions, VehicleSetpoint, VehicleState
from gcs.core.verdict import MissionFacts

IDLE = VehicleSetpoint(planar_angle_to_q_ned_frd(0.0), 0.0)  # level, no thrust: proof of life for OFFBOARD
FLYING_PHASES = (Phase.LIFT, Phase.TRANSFER, Phase.TRACK, Phase.RETURN)
ENDED_PHASES = (Phase.DESCEND, Phase.RELEASE, Phase.LAND, Phase.FAILSAFE, Phase.DONE)
LIFT_DETECT_M = 0.03  # the box counts as off the ground this far above its rest height (adaptation on)
SATURATION_EXCUSE_S = 1.0  # a vehicle saturated this recently is not blamed for being off its reference


def cable_angles_B_rad(box: BoxState, vehicles, contacts_B_m) -> tuple[float, float]:
    """Each robot's measured pull direction in {B}: from its contact to the mean of its two vehicles."""
    c, s = math.cos(box.theta_rad), math.sin(box.theta_rad)
    out = []
    for i in range(2):
        py, pz = contacts_B_m[i]
        cy, cz = box.p_W_m[0] + c * py - s * pz, box.p_W_m[1] + s * py + c * pz
        dy = 0.5 * (vehicles[i].p_W_m[0] + vehicles[i + 2].p_W_m[0]) - cy
        dz = 0.5 * (vehicles[i].p_W_m[1] + vehicles[i + 2].p_W_m[1]) - cz
        out.append(math.atan2(dz, dy) - box.theta_rad)
    return out[0], out[1]


def allocated_angles_B_rad(tensions: Tensions, min_pull_N: float = 1e-3) -> tuple[float | None, float | None]:
    """Each robot's allocated pull direction in {B} (None where it is asked for no pull)."""
    T = tensions.T_B_N
    out = [math.atan2(T[i, 1], T[i, 0]) if not math.hypot(T[i, 0], T[i, 1]) < min_pull_N else None for i in range(2)]
    return out[0], out[1]


class MissionCore:
    """One mission from the moment preflight passed; ``step`` once per control tick."""

    def __init__(
        self,
        settings: MissionSettings,
        controller: BoxController,
        layer: CatenaryLayer,
        track: Trajectory,
        cones: tuple[Cone, Cone],
        ground_pose: tuple[float, float, float],
        sysids: tuple[int, ...],
    ):
        self.settings, self.controller, self.layer, self.track, self.cones = settings, controller, layer, track, cones
        self.ground_pose, self.sysids = ground_pose, sysids
        self.period_s = 1.0 / settings.rate_hz
        self.monitor = FailsafeMonitor(settings.thresholds, settings.limits, cones)
        n = len(sysids)
        self.phase = Phase.STREAM
        self.phases: list[tuple[str, float]] = []
        self.failsafes: list[str] = []
        self.facts = MissionFacts(ground_z_m=ground_pose[1], ground_theta_rad=ground_pose[2])
        self.plan: MissionPlan | None = None
        self.descent: DescentPlan | None = None
        self.lost: set[int] = set()  # vehicles no longer commanded
        self._ids = itertools.count(1)
        self._awaited: int | None = None  # the group command the start sequence waits for
        self._awaited_result: str | None | bool = None  # True: accepted; a str: why it failed
        self._phase_t0 = math.nan
        self._lifted = False
        self._lift_judged = False
        self._land_sent = False
        self._timed_out = False
        self._failsafe_elapsed_s = 0.0
        self._aborts_seen = 0
        self._last_scale = 0.0
        self._modes = [""] * n
        self._heard: list[VehicleState | None] = [None] * n  # each vehicle's last fresh state
        self._switch_t = [0.0] * n  # when a lost vehicle starts its own landing
        self._engaged = [False] * n  # seen armed in OFFBOARD since the plan began
        self._last_saturated_t = [-math.inf] * n
        self._capacity: MassCapacity | None = None  # relative to the plan's start
        self._too_heavy_since: float | None = None
        self._events: list[MissionEvent] = []
        self._commands: list[Command] = []
        self._vehicles_in: tuple[VehicleInput, ...] = ()
        # Out of the plane: each vehicle's north and heading and the box's north when the plan began.
        self._box_north_m = 0.0
        self.north_ref_m: list[float] = [0.0] * n
        self.yaw_ref_rad: list[float] = [0.0] * n
        self.box_north_ref_m = 0.0

    def preflight_problems(self) -> list[str]:
        """The plan checks of gcs.core.checks for a mission starting from the ground pose (it also
        keeps the plan's mass capacity, for the in-flight check of the mass estimate)."""
        plan = MissionPlan(self.ground_pose, self.track, 0.0, self.settings.timing)
        problems, self._capacity = plan_checks(
            plan, self.layer, self.settings.limits, box_mass_model_kg(self.controller)
        )
        return problems

    # -- the step -------------------------------------------------------------------------------
    def step(self, inp: StepInput) -> StepOutput:
        self._events, self._commands, self._vehicles_in = [], [], inp.vehicles
        self._box_north_m = inp.box_north_m
        setpoints: tuple[VehicleSetpoint | None, ...] = (None,) * len(self.sysids)
        record = None
        if not self.phases:
            self._enter(Phase.STREAM, inp.t_s)
        if inp.box is not None and self.phase is not Phase.DONE:
            setpoints, record = self._tick(inp)
        if record is not None:
            self.facts.observe(record)
        self.facts.final_vehicles = inp.vehicles
        if inp.box is not None:
            self.facts.final_box = inp.box
        return StepOutput(
            setpoints, tuple(self._commands), tuple(self._events), record, self.phase, self.phase is Phase.DONE
        )

    def _tick(self, inp: StepInput):
        t, s = inp.t_s, self.settings
        nothing: tuple[VehicleSetpoint | None, ...] = (None,) * len(self.sysids)
        self._read_outcomes(inp)
        self._watch_modes(inp)
        if self.phase is Phase.FAILSAFE:
            # Nothing is sent any more: PX4's own offboard-loss failsafe takes over (Hold or Land).
            if (
                all(v.mode in ("HOLD", "LAND") or not v.armed for v in inp.vehicles)
                or inp.elapsed_s - self._failsafe_elapsed_s > s.failsafe_wait_s
            ):
                self._enter(Phase.DONE, t)
            return nothing, None
        why = self._stale(inp)
        if why is not None:
            self._failsafe(why + "; no more setpoints, PX4 takes over", t)
            self._failsafe_elapsed_s = inp.elapsed_s
            self._enter(Phase.FAILSAFE, t)
            return nothing, None
        if inp.elapsed_s > s.timeout_s and not self._timed_out:
            self._timed_out = True
            self._failsafe(f"mission timeout ({s.timeout_s:g} s): team descent", t)
            self._start_descent(t)
        if inp.aborts > self._aborts_seen:
            self._aborts_seen = inp.aborts
            if inp.aborts == 1:
                self._failsafe("operator abort (Ctrl-C): team descent", t)
                self._start_descent(t)
            elif self.plan is not None:
                self._failsafe("operator abort (second Ctrl-C): land all now", t)
                self._land_all(t)
        flying = self.plan is not None and self.phase not in (Phase.LAND, Phase.DONE)
        for i, v in enumerate(inp.vehicles):
            if i not in self.lost and (why := self._vehicle_lost(i, v, t, flying)) is not None:
                self._lose(i, v, why, t, flying)
        if self.phase is Phase.DONE:
            return nothing, None
        states = [v.state for v in inp.vehicles]
        if any(st is None for st in states):  # before the first position and attitude (kept once heard)
            return nothing, None
        for i, st in enumerate(states):
            if i not in self.lost:
                self._heard[i] = st
        if self.phase in (Phase.STREAM, Phase.OFFBOARD, Phase.ARM):
            self._start_sequence(t)
            idle = (IDLE,) * len(self.sysids) if s.send_setpoints else nothing
            return idle, None
        assert inp.box is not None  # step() ticks only on a box pose
        out = self._fly(inp.box, states, t)
        if self.phase is Phase.FAILSAFE:  # a non-finite setpoint stopped the stream this tick
            self._failsafe_elapsed_s = inp.elapsed_s
        return out

    # -- bookkeeping ----------------------------------------------------------------------------
    def _enter(self, phase: Phase, t_s: float) -> None:
        if phase is not self.phase or not self.phases:
            self.phase, self._phase_t0 = phase, t_s
            self.phases.append((phase.value, t_s))
            self._events.append(MissionEvent(t_s, "phase", phase.value))

    def _failsafe(self, why: str, t_s: float, vehicle: int | None = None) -> None:
        self.failsafes.append(why)
        self._events.append(MissionEvent(t_s, "failsafe", why, vehicle))

    def _command(self, kind: CommandKind, vehicles, mode: str | None = None, awaited: bool = True) -> None:
        cmd = Command(next(self._ids), kind, tuple(vehicles), mode)
        self._commands.append(cmd)
        if awaited:
            self._awaited, self._awaited_result = cmd.command_id, None

    def _command_all(self, kind: CommandKind, mode: str | None = None) -> None:
        self._command(kind, [i for i in range(len(self.sysids)) if i not in self.lost], mode)

    def _read_outcomes(self, inp: StepInput) -> None:
        for outcome in inp.outcomes:
            if outcome.command_id == self._awaited:
                self._awaited_result = True if outcome.error is None else outcome.error

    def _awaited_done(self, t_s: float) -> bool | None:
        """None while the awaited command runs, else whether it succeeded (recording the failure)."""
        result = self._awaited_result
        if self._awaited is None or result is None:
            return None
        self._awaited, self._awaited_result = None, None
        if result is not True:
            self._failsafe(f"{self.phase.value}: {result}", t_s)
            return False
        return True

    def _watch_modes(self, inp: StepInput) -> None:
        for i, v in enumerate(inp.vehicles):
            mode = f"{v.mode}{' armed' if v.armed else ''}"
            if mode != self._modes[i]:
                self._modes[i] = mode
                self._events.append(MissionEvent(inp.t_s, "mode", mode, v.sysid))

    # -- checks ---------------------------------------------------------------------------------
    def _stale(self, inp: StepInput) -> str | None:
        """Why nothing can be computed any more, if so: the box pose, or every vehicle, too old."""
        if not inp.box_age_s <= self.settings.stale_s:
            return f"stale box pose ({inp.box_age_s:.2f} s old)"
        if all(self._link_lost(v) for v in inp.vehicles):
            return "stale state from every vehicle"
        return None

    def _link_lost(self, v: VehicleInput) -> str | None:
        s = self.settings
        if not v.heartbeat_age_s <= s.heartbeat_timeout_s:
            return f"vehicle {v.sysid}: link lost (no HEARTBEAT or CURRENT_MODE for {v.heartbeat_age_s:.1f} s)"
        if not v.telemetry_age_s <= s.stale_s:
            return f"vehicle {v.sysid}: stale state ({v.telemetry_age_s:.2f} s old)"
        return None

    def _vehicle_lost(self, i: int, v: VehicleInput, t_s: float, flying: bool) -> str | None:
        why = self._link_lost(v)
        if why is not None or not (flying and self.settings.send_setpoints):
            return why
        # Judged from arming on (preflight refuses an unhealthy estimator before): its position is
        # dead-reckoned and drifting, the team must not be steered on it.
        if (lost := self.monitor.position_lost(t_s, i, v.estimator)) is not None:
            return f"vehicle {v.sysid}: {lost}"
        # Judged on transitions only: a heartbeat (1 Hz) may still show the mode from before our commands.
        engaged = v.mode == "OFFBOARD" and v.armed
        was, self._engaged[i] = self._engaged[i], self._engaged[i] or engaged
        if was and v.mode != "OFFBOARD":
            return f"vehicle {v.sysid}: left OFFBOARD (now {v.mode})"
        if was and not v.armed:
            return f"vehicle {v.sysid}: disarmed in flight"
        return None

    # -- failsafe actions -----------------------------------------------------------------------
    def _land_all(self, t_s: float) -> None:
        self._enter(Phase.LAND, t_s)
        if not self._land_sent and self.settings.send_setpoints:
            self._land_sent = True
            self._command_all(CommandKind.LAND)

    def _start_descent(self, t_s: float) -> None:
        """The coordinated team descent from wherever the mission is."""
        if self.phase in ENDED_PHASES:
            return
        if self.plan is None:  # nothing flies yet: stop here
            if self.settings.send_setpoints:
                self._command_all(CommandKind.DISARM)
            self._enter(Phase.DONE, t_s)
            return
        s = self.settings
        self.descent = DescentPlan(
            self.plan.reference,
            t_s,
            self.ground_pose,
            self._lifted,
            self._last_scale,
            s.descent_speed_mps,
            s.timing.release_s,
            through=self._formation_point(),
        )
        self._enter(Phase.DESCEND if self._lifted else Phase.RELEASE, t_s)

    def _lose(self, i: int, v: VehicleInput, why: str, t_s: float, flying: bool) -> None:
        """Stop commanding vehicle i; the team descends in formation with its own landing."""
        self.lost.add(i)
        if self._link_lost(v) is None:
            # Still heard (out of OFFBOARD, or not following): make its path predictable, Land, fly around it.
            self._switch_t[i] = t_s
            if flying and self.settings.send_setpoints and v.mode != "LAND":
                self._command(CommandKind.LAND, [i], awaited=False)
        else:  # PX4 flies our last setpoint for COM_OF_LOSS_T, then its failsafe (Land)
            heard = self._heard[i]
            self._switch_t[i] = (heard.t_s if heard else t_s) + self.settings.offboard_loss_timeout_s
        self._failsafe(why + "; team descent without it", t_s, v.sysid)
        self._start_descent(t_s)

    def _formation_point(self) -> LostLanding | None:
        """Where the box reference must pass for a lost vehicle's own landing to stay in formation.

        PX4 flies our last setpoint for COM_OF_LOSS_T after it last heard us (attitude and thrust:
        about the acceleration it was planned to have then), then Land holds the horizontal position
        and brakes onto the landing speed: predict its position and vertical speed at the switch
        (last velocity and planned acceleration, straight on) and subtract the vehicle's nominal
        offset from the box reference."""
        lost = sorted(i for i in self.lost if self._heard[i] is not None)
        if not lost or self.plan is None:
            return None
        i = lost[0]
        v, t_switch = self._heard[i], self._switch_t[i]
        assert v is not None
        t_heard = v.t_s
        refs = self.layer.references(self.plan.reference, t_heard)
        offset = refs.p_W_m[i] - self.plan.reference.at(t_heard).p_W_m
        dt = t_switch - t_heard
        y, z = v.p_W_m + v.v_W_mps * dt + 0.5 * refs.a_W_mps2[i] * dt * dt - offset
        vz = v.v_W_mps[1] + refs.a_W_mps2[i][1] * dt
        return LostLanding(float(y), float(z), t_switch, float(vz))

    # -- flying ---------------------------------------------------------------------------------
    def _start_sequence(self, t_s: float) -> None:
        """Idle setpoints stream; ask for OFFBOARD, then arm (the stream goes on while they run)."""
        s = self.settings
        if not s.send_setpoints:  # dry run: straight to computing the plan, nothing sent or commanded
            self._begin_plan(t_s)
            return
        if self.phase is Phase.STREAM:
            if t_s - self._phase_t0 >= s.timing.stream_s:
                self._enter(Phase.OFFBOARD, t_s)
                self._command_all(CommandKind.SET_MODE, "OFFBOARD")
            return
        done = self._awaited_done(t_s)
        if done is False:
            self._start_descent(t_s)
        elif done and self.phase is Phase.OFFBOARD:
            if not s.arm:
                self._failsafe("not armed: arming needs --arm", t_s)
                self._command_all(CommandKind.SET_MODE, "HOLD")
                self._enter(Phase.DONE, t_s)
                return
            self._enter(Phase.ARM, t_s)
            self._command_all(CommandKind.ARM)
        elif done and self.phase is Phase.ARM:
            self._begin_plan(t_s)

    def _begin_plan(self, t_s: float) -> None:
        if self._capacity is None:
            self.preflight_problems()
        self.plan = MissionPlan(self.ground_pose, self.track, t_s, self.settings.timing)
        # The plane's references out of it: where each vehicle and the box are now, on the ground.
        self.north_ref_m = [v.north_m for v in self._vehicles_in]
        self.yaw_ref_rad = [v.yaw_rad for v in self._vehicles_in]
        self.box_north_ref_m = self._box_north_m
        self._enter(Phase.TAKE_UP_SLACK, t_s)

    def _plan_step(self, box: BoxState, t_s: float) -> Step:
        plan = self.plan
        assert plan is not None
        clearance = box.p_W_m[1] - self.ground_pose[1]
        self._lifted = self._lifted or clearance > LIFT_DETECT_M
        if self.descent is not None:
            return self.descent.step(t_s)
        if not self._lift_judged and t_s >= plan.starts[Phase.TRANSFER] and self.settings.send_setpoints:
            self._lift_judged = True
            needed = self.settings.thresholds.lift_clearance_m
            self.facts.lift_clearance_m = clearance
            if not clearance >= needed:
                self._failsafe(
                    f"box did not lift: too heavy or not held ({clearance:+.2f} m above its rest "
                    f"height at the end of the lift, needed {needed:.2f} m); set down and land",
                    t_s,
                )
                self._start_descent(t_s)
                return self._plan_step(box, t_s)
        return plan.step(t_s, self._lifted)

    def _fly(self, box: BoxState, vehicles: list, t: float):
        s, plan = self.settings, self.plan
        assert plan is not None  # flying begins with the plan (_begin_plan)
        step = self._plan_step(box, t)
        if self.phase is Phase.LAND:
            step = Step(Phase.LAND, 0.0, False)
        if step.phase is Phase.LAND:
            self._land_all(t)
        else:
            self._enter(step.phase, t)
        if step.phase is Phase.LAND and all(not v.armed for i, v in enumerate(self._vehicles_in) if i not in self.lost):
            self._enter(Phase.DONE, t)
            return (None,) * len(self.sysids), None
        if hasattr(self.controller.law, "adapt"):
            self.controller.law.adapt = step.adapt  # frozen while the box rests on the ground
        reference = self.descent.reference if self.descent is not None else plan.reference
        ref = reference.at(t)
        box_lead, ref_lead = aimed(reference, box, ref, self.layer.gains.lead_s)  # feedforward where it will act
        cmd = self.controller.tick(box_lead, ref_lead, self.period_s)
        self._last_scale = step.tension_scale
        tensions = Tensions(cmd.allocation.tensions.T_B_N * step.tension_scale)
        if step.adapt:
            self.layer.update_contacts(box, vehicles, self.period_s, ref)
        north_err = [v.north_m - r for v, r in zip(self._vehicles_in, self.north_ref_m)]
        box_north_err = self._box_north_m - self.box_north_ref_m
        out_of_plane = [
            OutOfPlane(e, v.north_mps, v.pitch_rad, yaw)
            for e, v, yaw in zip(north_err, self._vehicles_in, self.yaw_ref_rad)
        ]
        raw, refs = self.layer.setpoints(reference, t, tensions, box_lead, vehicles, out_of_plane)
        lim = s.limits
        clipped = [limited(sp, lim.tilt_max_rad, lim.thrust_max_norm) for sp in raw]
        broken = [self.sysids[i] for i, sp in enumerate(clipped) if sp is None and i not in self.lost]
        if broken and step.phase is not Phase.LAND:
            # Nothing safe to stream (a NaN state or estimate): stop, as for a stale box pose, and let
            # PX4's offboard-loss failsafe land every vehicle together (gcs.core.failsafes.limited).
            which = ", ".join(map(str, broken))
            self._failsafe(f"non-finite setpoint for vehicle {which}; no more setpoints, PX4 takes over", t)
            self._enter(Phase.FAILSAFE, t)
            return (None,) * len(self.sysids), None
        commanded = [sp if sp is not None else raw_sp for sp, raw_sp in zip(clipped, raw)]  # lost: not sent
        angles = cable_angles_B_rad(box, vehicles, self.layer.contacts_B_m)
        if self.descent is None and step.phase is not Phase.LAND:
            self._judge_flight(
                t, step, box, vehicles, raw, refs, cmd.allocation, tensions, angles, north_err, box_north_err
            )
        sent: list[VehicleSetpoint] = []
        out: list[VehicleSetpoint | None] = [None] * len(self.sysids)
        # Nothing is streamed once landing: should a Land command have failed, PX4's own
        # offboard-loss failsafe (Land, set in preflight) takes over rather than a stale stream.
        if s.send_setpoints and step.phase is not Phase.LAND:
            for i, sp in enumerate(commanded):
                if i not in self.lost:
                    out[i] = sp
                    sent.append(sp)
        w0, w1, w2 = map(float, cmd.request)  # three numbers: the wrench (PD) or the adaptive v
        record = TickRecord(
            t,
            step.phase.value,
            t - plan.t_start_s,
            box,
            ref,
            (w0, w1, w2),
            cmd.allocation,
            step.tension_scale,
            tensions,
            angles,
            self.cones,
            cmd.estimates,
            tuple(vehicles),
            tuple(commanded),
            tuple(sent),
            out_of_plane_m=tuple(north_err),
            box_out_of_plane_m=box_north_err,
        )
        return tuple(out), record

    def _too_heavy(self, t: float, step: Step) -> str | None:
        """The adaptive mass estimate beyond what the rest of the plan can carry, for ``saturation_s``:
        the vehicles would saturate later on the plan (the box tips and slips while they do)."""
        est = getattr(self.controller.law, "estimates", None)
        if est is None or not step.adapt or self._capacity is None or self.plan is None:
            self._too_heavy_since = None
            return None
        capacity = self._capacity.at(t - self.plan.t_start_s)
        if est.mass_kg <= capacity:
            self._too_heavy_since = None
            return None
        since = self._too_heavy_since = t if self._too_heavy_since is None else self._too_heavy_since
        if t - since < self.settings.thresholds.saturation_s:
            return None
        return (
            f"box too heavy: mass estimate {est.mass_kg:.2f} kg, the rest of the plan carries at most "
            f"{capacity:.2f} kg within the {self.settings.limits.thrust_max_norm:g} thrust limit"
        )

    def _out_of_plane(self, north_err: list[float], box_north_err: float) -> str | None:
        """The first vehicle, or else the box, farther out of the plane than allowed (sign: north +)."""
        limit = self.settings.thresholds.out_of_plane_m
        for j, e in enumerate(north_err):
            if j not in self.lost and not abs(e) <= limit:
                return (
                    f"vehicle {self.sysids[j]}: {abs(e):.1f} m out of the plane ({e:+.2f} m north, limit {limit:g} m)"
                )
        if not abs(box_north_err) <= limit:
            return f"box: {abs(box_north_err):.1f} m out of the plane ({box_north_err:+.2f} m north, limit {limit:g} m)"
        return None

    def _judge_flight(
        self, t, step, box, vehicles, raw, refs, allocation, tensions, angles, north_err, box_north_err
    ) -> None:
        """The in-flight failsafes of the plan (the descent has none but the links'). In a dry run
        the vehicles do not fly our setpoints: only what does not depend on their response is judged."""
        mon = self.monitor
        if not self.settings.send_setpoints:
            why = mon.check(
                allocation.status,
                allocated_angles_B_rad(tensions),
                (None, None),
                box.p_W_m,
                [v.p_W_m for v in vehicles],
            )
            if why is not None:
                self._failsafe(why + "; team descent", t)
                self._start_descent(t)
            return
        if (off_plane := self._out_of_plane(north_err, box_north_err)) is not None:
            self._failsafe(off_plane + "; team descent", t)
            self._start_descent(t)
            return
        thrusts = [None if j in self.lost else sp.thrust_norm for j, sp in enumerate(raw)]
        saturated = mon.saturated(t, thrusts)
        for j in range(len(raw)):
            if mon.saturating(j):
                self._last_saturated_t[j] = t
        if saturated is not None:
            self._failsafe(saturated + "; team descent", t)
            self._start_descent(t)
            return
        if (heavy := self._too_heavy(t, step)) is not None:
            self._failsafe(heavy + "; team descent", t)
            self._start_descent(t)
            return
        tensioned = self._lifted and step.tension_scale >= 0.999 and step.phase in FLYING_PHASES
        if tensioned:
            ref_p = refs.p_W_m
            errors = [
                None
                if j in self.lost or t - self._last_saturated_t[j] < SATURATION_EXCUSE_S
                else math.hypot(*(v.p_W_m - ref_p[j]))
                for j, v in enumerate(vehicles)
            ]
            if (off := mon.deviating(errors)) is not None:
                self._lose(off[0], self._vehicles_in[off[0]], off[1], t, flying=True)
                return
        allocated = allocated_angles_B_rad(tensions) if step.tension_scale > 0.0 else (None, None)
        measured = angles if tensioned else (None, None)
        why = mon.check(
            allocation.status,
            allocated,
            measured,
            box.p_W_m,
            [v.p_W_m if i not in self.lost else None for i, v in enumerate(vehicles)],
        )
        if why is not None:
            self._failsafe(why + "; team descent", t)
            self._start_descent(t)
