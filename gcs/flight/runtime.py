"""The GCS runtime: one asyncio loop that flies the mission over four vehicle links.

Each tick (a new box pose in lockstep; 100 Hz deadlines otherwise) it reads the box pose and the
vehicles' states, advances the mission, runs the pure core (box controller + quadrotor layer) and
sends the four attitude setpoints. Commands (mode changes, arming, landing) run as tasks so the
setpoint stream never pauses for an ACK.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from gcs.flight.box_source import MocapBoxSource
from gcs.core.control.box_controller import BoxController
from gcs.core.control.vehicles import CatenaryLayer
from gcs.core.frames import planar_angle_to_q_ned_frd, q_ned_frd_to_planar_angle
from gcs.core.failsafes import FailsafeMonitor, Thresholds, limited, outside_fence
from gcs.core.mission import DescentPlan, MissionPlan, MissionTiming, Phase, Step
from gcs.flight.preflight import run_preflight
from gcs.core.records import MissionEvent, Observer, TickRecord
from gcs.core.trajectory import Trajectory
from gcs.core.types import Cone, Tensions, VehicleState
from vehicle_bridge.link import VehicleLink

log = logging.getLogger("catenary.runtime")

RUN_COLUMNS = ("t_s", "phase", "y_m", "z_m", "theta_rad", "ref_y_m", "ref_z_m", "ref_theta_rad", "pos_err_m",
               "theta_err_deg", "T1y_B_N", "T1z_B_N", "T2y_B_N", "T2z_B_N", "tension_scale", "alloc_status",
               "mass_hat_kg", "beta1_hat_kgm", "beta2_hat", "cable1_angle_B_deg", "cable2_angle_B_deg") + tuple(
    f"v{j}_{q}" for j in range(1, 5) for q in ("y_m", "z_m", "phi_deg", "thrust_norm"))


def vehicle_state(link: VehicleLink, t_s: float) -> VehicleState | None:
    """A link's telemetry in the plane (y east, z up), or None before position and attitude arrived."""
    tel = link.telemetry()
    if tel.p_NED_m is None or tel.q_NED_FRD is None:
        return None
    _, east, down = tel.p_NED_m
    _, ve, vd = tel.v_NED_mps
    return VehicleState(t_s, (east, -down), (ve, -vd), q_ned_frd_to_planar_angle(tel.q_NED_FRD), -tel.rates_FRD_radps[0])


def cable_angles_B_rad(box, vehicles, contacts_B_m) -> tuple[float, float]:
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


@dataclass
class MissionResult:
    completed: bool = False
    preflight_passed: bool = False
    overruns: int = 0  # real time: ticks that started more than a period late
    # Loop timing, one entry per tick (s): start after its deadline (real time only), compute time,
    # and the age of the box pose when the setpoints left.
    lateness_s: list[float] = field(default_factory=list)
    compute_s: list[float] = field(default_factory=list)
    pose_age_at_send_s: list[float] = field(default_factory=list)
    phases: list[tuple[str, float]] = field(default_factory=list)
    failsafes: list[str] = field(default_factory=list)
    rows: list[tuple] = field(default_factory=list)


@dataclass(frozen=True)
class Limits:
    """Hard limits on what is sent and where the team may be (world plane, metres)."""

    geofence_y_m: tuple[float, float] = (-20.0, 20.0)
    geofence_z_m: tuple[float, float] = (-5.0, 15.0)
    thrust_max_norm: float = 0.95
    tilt_max_rad: float = math.radians(60.0)


@dataclass(frozen=True)
class RuntimeSettings:
    """Everything the runtime needs besides its collaborators (built from the TOML by ``gcs.flight.wiring``)."""

    cones: tuple[Cone, Cone]
    rate_hz: float = 100.0
    timing: MissionTiming = MissionTiming()
    limits: Limits = Limits()
    stale_s: float = 0.25
    heartbeat_timeout_s: float = 1.5
    infeasible_ticks: int = 50
    cone_margin_rad: float = math.radians(5.0)
    cone_ticks: int = 25
    deviation_m: float = 0.3
    deviation_ticks: int = 20
    descent_speed_mps: float = 0.7
    offboard_loss_action: str = "land"
    offboard_loss_timeout_s: float = 0.5
    min_battery_pct: float = 30.0
    connect_timeout_s: float = 10.0
    timeout_s: float = 300.0
    send_setpoints: bool = True  # False: --dry-run, compute only
    arm: bool = True  # False: never arm (connect without --arm)


class Runtime:
    """Flies one mission: preflight, then one ``tick`` per control period until done.

    Failsafes. Stale box pose (or every vehicle stale): stop sending, PX4's offboard-loss failsafe
    acts (we never stream a setpoint not recomputed from fresh state). A lost vehicle (link silent,
    state stale, out of OFFBOARD or disarmed in flight), allocation infeasible for N ticks, a
    measured cable angle out of its cone for N ticks, the geofence, or the operator's first
    ``abort()``: the coordinated team descent (``DescentPlan``) without the lost vehicles; a second
    ``abort()`` lands everyone at once.
    """

    def __init__(self, links: list[VehicleLink], box: MocapBoxSource, controller: BoxController, layer: CatenaryLayer,
                 track: Trajectory, settings: RuntimeSettings, lockstep: bool = False, on_progress=None,
                 observers: Sequence[Observer] = ()):
        self.links, self.box, self.controller, self.layer = links, box, controller, layer
        self.track, self.settings, self.lockstep = track, settings, lockstep
        self.timing, self.period_s = settings.timing, 1.0 / settings.rate_hz
        self.on_progress, self.observers = on_progress, list(observers)
        lim = settings.limits
        self.monitor = FailsafeMonitor(Thresholds(settings.infeasible_ticks, settings.cone_margin_rad, settings.cone_ticks,
                                                  lim.geofence_y_m, lim.geofence_z_m, settings.deviation_m,
                                                  settings.deviation_ticks), settings.cones)
        self.result = MissionResult()
        self.phase = Phase.CONNECT
        self.plan: MissionPlan | None = None
        self.descent: DescentPlan | None = None
        self.ground_pose: tuple[float, float, float] | None = None
        self.lost: set[int] = set()  # indices of vehicles we no longer command
        self._task: asyncio.Task | None = None
        self._phase_t0 = 0.0
        self._lifted = False
        self._land_sent = False
        self._failsafe_mono = 0.0
        self._aborts = self._aborts_seen = 0
        self._last_scale = 0.0
        self._modes = [""] * len(links)
        self._heard_t = [0.0] * len(links)  # box-clock time each vehicle was last heard fresh
        self._switch_t = [0.0] * len(links)  # when a lost vehicle starts its own landing
        self._side_tasks: list[asyncio.Task] = []  # commands to single vehicles (failsafe Land)
        self._engaged = [False] * len(links)  # seen armed in OFFBOARD since the plan began

    # -- events ---------------------------------------------------------------------------------
    def _enter(self, phase: Phase, t_s: float) -> None:
        if phase is not self.phase:
            self.phase, self._phase_t0 = phase, t_s
            self.result.phases.append((phase.value, t_s))
            log.info("t = %.2f s: %s", t_s, phase.value)
            self._emit(MissionEvent(t_s, "phase", phase.value))

    def _emit(self, event: MissionEvent) -> None:
        for o in self.observers:
            o.on_event(event)

    def _failsafe(self, why: str, t_s: float, vehicle: int | None = None) -> None:
        self.result.failsafes.append(why)
        log.warning("failsafe: %s", why)
        self._emit(MissionEvent(t_s, "failsafe", why, vehicle))

    def abort(self) -> None:
        """The operator's Ctrl-C: first a team descent, the second time land everyone now."""
        self._aborts += 1

    # -- the loop -------------------------------------------------------------------------------
    async def run(self) -> MissionResult:
        s = self.settings
        deadline = time.monotonic() + s.timeout_s
        self._enter(Phase.PREFLIGHT, 0.0)
        problems = await run_preflight(
            self.links, self.box, period_s=self.period_s, connect_timeout_s=s.connect_timeout_s, stale_s=s.stale_s,
            min_battery_pct=s.min_battery_pct, offboard_loss_action=s.offboard_loss_action if s.send_setpoints else None,
            offboard_loss_timeout_s=s.offboard_loss_timeout_s)
        if not problems and self.box.state is not None:
            b = self.box.state
            self.ground_pose = (float(b.p_W_m[0]), float(b.p_W_m[1]), b.theta_rad)
            problems = self._plan_outside_fence()
        if problems:
            for p in problems:
                self._failsafe(f"preflight: {p}", 0.0)
            self._enter(Phase.DONE, 0.0)
            return self.result
        self.result.preflight_passed = True
        self._enter(Phase.STREAM, self.box.state.t_s)
        loop = asyncio.get_running_loop()
        next_tick = loop.time()
        while self.phase is not Phase.DONE:
            if time.monotonic() > deadline:
                self._failsafe(f"mission timeout ({s.timeout_s:g} s)", self.box.state.t_s)
                break
            if self.lockstep:
                self.box.new_pose.clear()
                try:
                    await asyncio.wait_for(self.box.new_pose.wait(), 2.0)
                except asyncio.TimeoutError:
                    pass
                await self._vehicles_caught_up()
            else:
                next_tick += self.period_s
                late = loop.time() - next_tick
                if late > self.period_s:  # overrun by more than a period: skip ticks, keep the phase
                    self.result.overruns += 1
                    next_tick += self.period_s * int(late / self.period_s)
                await asyncio.sleep(max(0.0, next_tick - loop.time()))
                self.result.lateness_s.append(loop.time() - next_tick)
            t0 = time.perf_counter()
            self.tick()
            self.result.compute_s.append(time.perf_counter() - t0)
        return self.result

    def _plan_outside_fence(self) -> list[str]:
        """Config sanity against the geofence: the planned box and vehicle paths, sampled every 0.1 s."""
        plan = MissionPlan(self.ground_pose, self.track, 0.0, self.timing)
        th = self.monitor.th
        for k in range(int(plan.starts[Phase.LAND] / 0.1) + 1):
            t = 0.1 * k
            points = [("box", plan.reference.at(t).p_W_m)] + [
                (f"vehicle {j + 1}", p) for j, p in enumerate(self.layer.references(plan.reference, t).p_W_m)]
            for who, p in points:
                if outside_fence(p, th):
                    return [f"the planned {who} path leaves the geofence at ({p[0]:.2f}, {p[1]:.2f}) m, t = {t:.1f} s"]
        return []

    async def _vehicles_caught_up(self, timeout_s: float = 0.1) -> None:
        """Lockstep: wait for each vehicle's position of the same period as the box pose (the
        emulator sends the pose first), so box and vehicles are measured at one instant."""
        if self.box.state is None:
            return
        t_ms = self.box.state.t_s * 1e3 - 1.0  # time_boot_ms is truncated to whole milliseconds
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if all(link.telemetry().time_boot_ms >= t_ms for i, link in enumerate(self.links) if i not in self.lost):
                return
            await asyncio.sleep(0.0002)

    # -- commands -------------------------------------------------------------------------------
    def _send_idle(self) -> None:
        """Level attitude, zero thrust: proof of life for OFFBOARD before the vehicles fly."""
        if self.settings.send_setpoints:
            q = planar_angle_to_q_ned_frd(0.0)
            for link in self.links:
                link.send_attitude(q, 0.0)

    def _command_all(self, make) -> None:
        async def all_of():
            await asyncio.gather(*(make(link) for i, link in enumerate(self.links) if i not in self.lost))
        self._task = asyncio.create_task(all_of())

    def _task_done(self) -> bool | None:
        """None while running, else whether it succeeded (recording the failure)."""
        if self._task is None or not self._task.done():
            return None
        exc = self._task.exception()
        self._task = None
        if exc is not None:
            self._failsafe(f"{self.phase.value}: {exc}", self.box.state.t_s)
            return False
        return True

    def _land_all(self, t_s: float) -> None:
        self._enter(Phase.LAND, t_s)
        if not self._land_sent and self.settings.send_setpoints:
            self._land_sent = True
            self._command_all(lambda link: link.land())

    # -- checks ---------------------------------------------------------------------------------
    def _stale(self) -> str | None:
        """Why nothing can be computed any more, if so: the box pose, or every vehicle, too old."""
        if self.box.age_s() > self.settings.stale_s:
            return f"stale box pose ({self.box.age_s():.2f} s old)"
        if all(self._vehicle_lost(i) for i in range(len(self.links))):
            return "stale state from every vehicle"
        return None

    def _vehicle_lost(self, i: int, flying: bool = False) -> str | None:
        link, s = self.links[i], self.settings
        h = link.health()
        if h.heartbeat_age_s > s.heartbeat_timeout_s:
            return f"vehicle {link.sysid}: link lost (no heartbeat for {h.heartbeat_age_s:.1f} s)"
        if h.telemetry_age_s > s.stale_s:
            return f"vehicle {link.sysid}: stale state ({h.telemetry_age_s:.2f} s old)"
        t = link.telemetry()
        if not (flying and s.send_setpoints):
            return None
        # Judged on transitions only: a heartbeat (1 Hz) may still show the mode from before our commands.
        engaged = t.mode == "OFFBOARD" and t.armed
        was, self._engaged[i] = self._engaged[i], self._engaged[i] or engaged
        if was and t.mode != "OFFBOARD":
            return f"vehicle {link.sysid}: left OFFBOARD (now {t.mode})"
        if was and not t.armed:
            return f"vehicle {link.sysid}: disarmed in flight"
        return None

    def _watch_modes(self, t_s: float) -> None:
        for i, link in enumerate(self.links):
            tel = link.telemetry()
            mode = f"{tel.mode}{' armed' if tel.armed else ''}"
            if mode != self._modes[i]:
                self._modes[i] = mode
                self._emit(MissionEvent(t_s, "mode", mode, link.sysid))

    def _start_descent(self, t_s: float) -> None:
        """The coordinated team descent from wherever the mission is."""
        if self.phase in (Phase.DESCEND, Phase.RELEASE, Phase.LAND, Phase.FAILSAFE, Phase.DONE):
            return
        if self.plan is None:  # nothing flies yet: stop here
            if self.settings.send_setpoints and any(link.telemetry().armed for link in self.links):
                self._command_all(lambda link: link.disarm())
            self._enter(Phase.DONE, t_s)
            return
        s = self.settings
        self.descent = DescentPlan(self.plan.reference, t_s, self.ground_pose, self._lifted, self._last_scale,
                                   s.descent_speed_mps, self.timing.release_s, through=self._formation_point())
        self._enter(Phase.DESCEND if self._lifted else Phase.RELEASE, t_s)

    def _lose(self, i: int, why: str, t: float, flying: bool) -> None:
        """Stop commanding vehicle i; the team descends in formation with its own landing."""
        link, s = self.links[i], self.settings
        self.lost.add(i)
        h = link.health()
        if h.heartbeat_age_s <= s.heartbeat_timeout_s and h.telemetry_age_s <= s.stale_s:
            # Still heard (out of OFFBOARD, or not following): make its path predictable, Land, fly around it.
            self._switch_t[i] = t
            if flying and s.send_setpoints and link.telemetry().mode != "LAND":
                self._side_tasks.append(asyncio.create_task(link.land()))
        else:  # PX4 flies our last setpoint for COM_OF_LOSS_T, then its failsafe (Land)
            self._switch_t[i] = self._heard_t[i] + s.offboard_loss_timeout_s
        self._failsafe(why + "; team descent without it", t, link.sysid)
        self._start_descent(t)

    def _formation_point(self) -> tuple[float, float, float] | None:
        """Where the box reference must pass for a lost vehicle's own landing to stay in formation.

        PX4 flies our last setpoint for COM_OF_LOSS_T after it last heard us, then Land holds the
        horizontal position and descends: predict that point (last velocity, straight on) and
        subtract the vehicle's nominal offset from the box reference."""
        if not self.lost:
            return None
        i = min(self.lost)
        t_heard, t_switch = self._heard_t[i], self._switch_t[i]
        v = vehicle_state(self.links[i], t_heard)
        offset = self.layer.references(self.plan.reference, t_heard).p_W_m[i] - self.plan.reference.at(t_heard).p_W_m
        y = v.p_W_m[0] + v.v_W_mps[0] * (t_switch - t_heard) - offset[0]
        z = v.p_W_m[1] + v.v_W_mps[1] * (t_switch - t_heard) - offset[1]
        return float(y), float(z), t_switch

    # -- one tick -------------------------------------------------------------------------------
    def tick(self) -> None:
        box = self.box.state
        if box is None:
            return
        t = box.t_s
        self._watch_modes(t)
        if self.phase is Phase.FAILSAFE:
            # Nothing is sent any more: PX4's own offboard-loss failsafe takes over (Hold or Land).
            if all(link.telemetry().mode in ("HOLD", "LAND") or not link.telemetry().armed for link in self.links) or \
                    time.monotonic() - self._failsafe_mono > 5.0:
                self._enter(Phase.DONE, t)
            return
        why = self._stale()
        if why is not None:
            # Never keep streaming a setpoint that was not recomputed from fresh state.
            self._failsafe(why + "; no more setpoints, PX4 takes over", t)
            self._failsafe_mono = time.monotonic()
            self._enter(Phase.FAILSAFE, t)
            return
        if self._aborts > self._aborts_seen:
            self._aborts_seen = self._aborts
            if self._aborts == 1:
                self._failsafe("operator abort (Ctrl-C): team descent", t)
                self._start_descent(t)
            elif self.plan is not None:
                self._failsafe("operator abort (second Ctrl-C): land all now", t)
                self._land_all(t)
        flying = self.plan is not None and self.phase not in (Phase.LAND, Phase.DONE)
        for i in range(len(self.links)):
            if i not in self.lost and (why := self._vehicle_lost(i, flying)) is not None:
                self._lose(i, why, t, flying)
        if self.phase is Phase.DONE:
            return
        vehicles = [vehicle_state(link, t) for link in self.links]
        if any(v is None for v in vehicles):  # before the first position and attitude (kept once heard)
            return
        for i, link in enumerate(self.links):
            if i not in self.lost:
                self._heard_t[i] = t
        if self.phase in (Phase.STREAM, Phase.OFFBOARD, Phase.ARM):
            self._start_sequence(t)
            return
        self._fly(box, vehicles, t)

    def _start_sequence(self, t: float) -> None:
        """Stream idle setpoints, ask for OFFBOARD, then arm (each command a task; the stream goes on)."""
        self._send_idle()
        s = self.settings
        if not s.send_setpoints:  # dry run: straight to computing the plan, nothing sent or commanded
            self._begin_plan(t)
            return
        if self.phase is Phase.STREAM:
            if t - self._phase_t0 >= self.timing.stream_s:
                self._enter(Phase.OFFBOARD, t)
                self._command_all(lambda link: link.set_mode("OFFBOARD"))
            return
        done = self._task_done()
        if done is False:
            self._start_descent(t)
        elif done and self.phase is Phase.OFFBOARD:
            if not s.arm:
                self._failsafe("not armed: arming needs --arm", t)
                self._command_all(lambda link: link.set_mode("HOLD"))
                self._enter(Phase.DONE, t)
                return
            self._enter(Phase.ARM, t)
            self._command_all(lambda link: link.arm())
        elif done and self.phase is Phase.ARM:
            self._begin_plan(t)

    def _begin_plan(self, t: float) -> None:
        self.plan = MissionPlan(self.ground_pose, self.track, t, self.timing)
        self._enter(Phase.TAKE_UP_SLACK, t)

    def _fly(self, box, vehicles, t: float) -> None:
        plan = self.plan
        self._lifted = self._lifted or box.p_W_m[1] > self.ground_pose[1] + 0.03
        step = self.descent.step(t) if self.descent is not None else plan.step(t, self._lifted)
        if self.phase is Phase.LAND:
            step = Step(Phase.LAND, 0.0, False)
        if step.phase is Phase.LAND:
            self._land_all(t)
            if self._task_done() is False:
                log.warning("a Land command failed; PX4's offboard-loss failsafe lands that vehicle")
        else:
            self._enter(step.phase, t)
        if step.phase is Phase.LAND and all(not link.telemetry().armed for i, link in enumerate(self.links)
                                            if i not in self.lost):
            self.result.completed = not self.result.failsafes
            self._enter(Phase.DONE, t)
            return
        if hasattr(self.controller.law, "adapt"):
            self.controller.law.adapt = step.adapt  # frozen while the box rests on the ground
        reference = self.descent.reference if self.descent is not None else plan.reference
        ref = reference.at(t)
        cmd = self.controller.tick(box, ref, self.period_s)
        self._last_scale = step.tension_scale
        tensions = Tensions(cmd.allocation.tensions.T_B_N * step.tension_scale)
        # A lost vehicle's last heard state stands in for its (unknown) cable geometry.
        if step.adapt:
            self.layer.update_contacts(box, vehicles, self.period_s)
        setpoints, refs = self.layer.setpoints(reference, t, tensions, box, vehicles)
        lim = self.settings.limits
        setpoints = [limited(sp, lim.tilt_max_rad, lim.thrust_max_norm) for sp in setpoints]
        angles = cable_angles_B_rad(box, vehicles, self.layer.contacts_B_m)
        tensioned = self._lifted and step.tension_scale >= 0.999 and step.phase in (
            Phase.LIFT, Phase.TRANSFER, Phase.TRACK, Phase.RETURN)
        ref_p = refs.p_W_m
        errors = [None if j in self.lost else float(np.hypot(*(v.p_W_m - ref_p[j]))) for j, v in enumerate(vehicles)]
        if tensioned and (off := self.monitor.deviating(errors)):
            self._lose(off[0], off[1], t, flying=True)
        if self.descent is None and step.phase is not Phase.LAND:
            why = self.monitor.check(cmd.allocation.status, angles, tensioned, box.p_W_m,
                                     [v.p_W_m if i not in self.lost else None for i, v in enumerate(vehicles)])
            if why is not None:
                self._failsafe(why + "; team descent", t)
                self._start_descent(t)
        sent = []
        # Nothing is streamed once landing: should a Land command have failed, PX4's own
        # offboard-loss failsafe (Land, set in preflight) takes over rather than a stale stream.
        if self.settings.send_setpoints and step.phase is not Phase.LAND:
            for i, (link, sp) in enumerate(zip(self.links, setpoints)):
                if i not in self.lost:
                    link.send_attitude(sp.q_NED_FRD, sp.thrust_norm)
                    sent.append(sp)
            self.result.pose_age_at_send_s.append(self.box.age_s())
        self._record(t, step, box, ref, cmd, tensions, vehicles, setpoints, angles, sent)

    def _record(self, t, step, box, ref, cmd, tensions, vehicles, setpoints, angles, sent) -> None:
        est = cmd.estimates
        err = box.p_W_m - ref.p_W_m
        T = tensions.as_vector()
        row = [t, step.phase.value, box.p_W_m[0], box.p_W_m[1], box.theta_rad, ref.p_W_m[0], ref.p_W_m[1],
               ref.theta_rad, math.hypot(*err), math.degrees(box.theta_rad - ref.theta_rad), *T,
               step.tension_scale, cmd.allocation.status.value,
               est.mass_kg if est else math.nan, est.beta1_kgm if est else math.nan, est.beta2 if est else math.nan,
               math.degrees(angles[0]), math.degrees(angles[1])]
        for v, sp in zip(vehicles, setpoints):
            row += [v.p_W_m[0], v.p_W_m[1], math.degrees(v.phi_rad), sp.thrust_norm]
        self.result.rows.append(tuple(row))
        t_mission = t - self.plan.t_start_s
        if self.observers:
            record = TickRecord(
                t, step.phase.value, t_mission, box, ref, tuple(map(float, cmd.request)), cmd.allocation,
                step.tension_scale, angles, self.settings.cones, est, tuple(vehicles), tuple(sent),
                tuple(link.telemetry() for link in self.links), tuple(link.health() for link in self.links))
            for o in self.observers:
                o.on_tick(record)
        if self.on_progress is not None:
            self.on_progress(step.phase.value, t_mission, float(np.hypot(*err)), (math.hypot(T[0], T[1]), math.hypot(T[2], T[3])))
