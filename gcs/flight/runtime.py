"""The GCS runtime: the asyncio shell that flies the pure mission step over four vehicle links.

Each tick (a new box pose in lockstep; deadlines at the control rate otherwise) it reads the box
pose and the links into a ``StepInput``, runs ``MissionCore.step`` and carries out its output:
the four attitude setpoints go out at once, commands run as tasks (the setpoint stream never
pauses for an ACK) and their outcomes go into a later input.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

from pymavlink.dialects.v20 import common as mavlink2

from gcs.core.frames import q_ned_frd_to_attitude
from gcs.core.mission_io import Command, CommandKind, CommandOutcome, StepInput, VehicleInput
from gcs.core.mission_step import MissionCore
from gcs.core.records import MissionEvent, Observer, TickRecord, run_row
from gcs.core.types import VehicleState
from gcs.flight.box_source import BoxSourceHealth, MocapBoxSource
from gcs.flight.origins import origin_offsets_neu_m
from gcs.flight.preflight import run_preflight
from vehicle_bridge.decode import estimator_position
from vehicle_bridge.link import VehicleLink, status_age_s

log = logging.getLogger("catenary.runtime")


def position_held(t) -> bool:
    """The estimator has a horizontal and a vertical position (or has not said otherwise)."""
    e = estimator_position(t)
    return e is None or (e.horizontal and e.vertical)


def vehicle_state(link: VehicleLink, t_s: float, offset_yz_m: tuple[float, float] = (0.0, 0.0)) -> VehicleState | None:
    """A link's telemetry in the world plane (y east, z up), or None before position and attitude
    arrived. ``offset_yz_m`` (m) is added to its position: where its EKF's local origin lies in the
    world frame (the EKF origin's east and up offsets, or the ground offset of vehicle_ground_z_m).

    The planar tilt is that of the thrust axis in the world (gcs.core.frames.q_ned_frd_to_attitude),
    whatever the vehicle's heading."""
    tel = link.telemetry()
    if tel.p_NED_m is None or tel.q_NED_FRD is None or tel.v_NED_mps is None or tel.rates_FRD_radps is None:
        return None
    _, east, down = tel.p_NED_m
    _, ve, vd = tel.v_NED_mps
    phi, _, _ = q_ned_frd_to_attitude(tel.q_NED_FRD)
    return VehicleState(t_s, (east + offset_yz_m[0], -down + offset_yz_m[1]), (ve, -vd), phi, -tel.rates_FRD_radps[0])


def vehicle_input(link: VehicleLink, t_s: float, offset_yz_m: tuple[float, float] = (0.0, 0.0)) -> VehicleInput:
    """The link's state (``vehicle_state``) with what lies out of the plane: NED north position and
    velocity (LOCAL_POSITION_NED x, vx; positive north: the mission holds it relative to each
    vehicle's start, so no origin offset applies), the thrust axis's pitch and the heading, and
    whether its estimator still has a position (SYS_STATUS and ESTIMATOR_STATUS, as preflight)."""
    tel, h = link.telemetry(), link.health()
    landed = (
        None
        if tel.landed_state == mavlink2.MAV_LANDED_STATE_UNDEFINED
        else tel.landed_state == mavlink2.MAV_LANDED_STATE_ON_GROUND
    )
    state = vehicle_state(link, t_s, offset_yz_m)
    north = north_v = pitch = yaw = 0.0
    if state is not None:
        assert tel.p_NED_m is not None and tel.v_NED_mps is not None and tel.q_NED_FRD is not None
        north, north_v = tel.p_NED_m[0], tel.v_NED_mps[0]
        _, pitch, yaw = q_ned_frd_to_attitude(tel.q_NED_FRD)
    return VehicleInput(
        link.sysid,
        state,
        status_age_s(tel, h.heartbeat_age_s),
        h.telemetry_age_s,
        tel.mode,
        tel.armed,
        landed,
        north_m=north,
        north_mps=north_v,
        pitch_rad=pitch,
        yaw_rad=yaw,
        estimator=estimator_position(tel),
    )


@dataclass(frozen=True)
class FlightSettings:
    """What the flight shell needs besides the mission step's own settings."""

    rate_hz: float
    stale_s: float
    connect_timeout_s: float
    min_battery_pct: float
    offboard_loss_action: str  # set as COM_OBL_RC_ACT in preflight (not in a dry run)
    offboard_loss_timeout_s: float
    send_setpoints: bool
    geofence: tuple[tuple[float, float], tuple[float, float]] | None = None  # preflight: vehicles start inside
    # Each vehicle's height at preflight is taken as this (m, z up, the box's frame): its EKF's ground
    # offset is removed from every later z. None: heights as reported (an EKF fusing the same mocap).
    vehicle_ground_z_m: float | None = None
    # (lat deg, lon deg, alt m) of the world frame's origin: each vehicle's EKF origin's east and up
    # offsets from it are added to every later position (excludes vehicle_ground_z_m).
    world_origin_lla: tuple[float, float, float] | None = None


@dataclass
class MissionResult:
    preflight_problems: list[str] = field(default_factory=list)
    core: MissionCore | None = None  # None when preflight failed before the box pose was known
    overruns: int = 0  # real time: ticks that started more than a period late
    # Loop timing, one entry per tick (s): start after its deadline (real time only), compute time,
    # and the age of the box pose when the setpoints left.
    lateness_s: list[float] = field(default_factory=list)
    compute_s: list[float] = field(default_factory=list)
    pose_age_at_send_s: list[float] = field(default_factory=list)
    rows: list[tuple] = field(default_factory=list)
    box_source: BoxSourceHealth | None = None  # what the box source accepted and dropped

    @property
    def preflight_passed(self) -> bool:
        return self.core is not None and not self.preflight_problems

    @property
    def phases(self) -> list[tuple[str, float]]:
        if not self.preflight_passed:
            return [("preflight", 0.0), ("done", 0.0)]
        assert self.core is not None
        return [("preflight", 0.0)] + self.core.phases

    @property
    def failsafes(self) -> list[str]:
        return [f"preflight: {p}" for p in self.preflight_problems] + (self.core.failsafes if self.core else [])


class Runtime:
    """Flies one mission: preflight, the plan checks, then one mission step per control period."""

    def __init__(
        self,
        links: list[VehicleLink],
        box: MocapBoxSource,
        make_core: Callable[[tuple[float, float, float]], MissionCore],
        settings: FlightSettings,
        lockstep: bool = False,
        on_progress=None,
        observers: Sequence[Observer] = (),
    ):
        self.links, self.box, self.make_core, self.settings = links, box, make_core, settings
        self.lockstep, self.period_s = lockstep, 1.0 / settings.rate_hz
        self.on_progress, self.observers = on_progress, list(observers)
        self.result = MissionResult()
        self._aborts = 0
        self._outcomes: list[CommandOutcome] = []
        self._tasks: set[asyncio.Task] = set()
        self._t0_box_s: float | None = None  # the box clock at the first tick (lockstep only)
        if lockstep:  # the emulator's simulated time runs ahead of ours: its stamps are bounded per step
            box.follow_source_clock()
        # Where each vehicle's EKF origin lies in the world plane (y, z; m): added to its positions.
        self._offset_yz_m = [(0.0, 0.0)] * len(links)

    def abort(self) -> None:
        """The operator's Ctrl-C: first a team descent, the second time land everyone now."""
        self._aborts += 1

    async def run(self) -> MissionResult:
        s, result = self.settings, self.result
        problems = await run_preflight(
            self.links,
            self.box,
            period_s=self.period_s,
            connect_timeout_s=s.connect_timeout_s,
            stale_s=s.stale_s,
            min_battery_pct=s.min_battery_pct,
            offboard_loss_action=s.offboard_loss_action if s.send_setpoints else None,
            offboard_loss_timeout_s=s.offboard_loss_timeout_s,
            geofence=s.geofence,
            world_origin_lla=s.world_origin_lla,
        )
        if not problems and self.box.state is not None:
            b = self.box.state
            if s.world_origin_lla is not None:
                neu = [o or (0.0, 0.0, 0.0) for o in origin_offsets_neu_m(self.links, s.world_origin_lla)]
                self._offset_yz_m = [(e, u) for _, e, u in neu]
                log.info(
                    "vehicle EKF origins from the world origin (north, east, up m; east and up applied): %s",
                    ", ".join(f"({n:+.3f}, {e:+.3f}, {u:+.3f})" for n, e, u in neu),
                )
            elif s.vehicle_ground_z_m is not None:
                starts = [vehicle_state(link, 0.0) for link in self.links]
                self._offset_yz_m = [
                    (0.0, 0.0 if v is None else s.vehicle_ground_z_m - float(v.p_W_m[1])) for v in starts
                ]
                log.info("vehicle ground offsets (m): %s", ", ".join(f"{-dz:+.2f}" for _, dz in self._offset_yz_m))
            result.core = self.make_core((float(b.p_W_m[0]), float(b.p_W_m[1]), b.theta_rad))
            problems = result.core.preflight_problems()
        result.preflight_problems = problems
        for p in problems:
            log.warning("preflight: %s", p)
            self._emit(MissionEvent(0.0, "failsafe", f"preflight: {p}"))
        if problems or result.core is None:
            result.box_source = self.box.health()
            return result
        try:
            await self._loop(result.core)
        finally:
            if self._tasks:  # a last Disarm or Land must reach the vehicles before the links close
                await asyncio.wait(self._tasks, timeout=5.0)
            result.box_source = self.box.health()
        return result

    async def _loop(self, core: MissionCore) -> None:
        loop = asyncio.get_running_loop()
        start = next_tick = loop.time()
        while True:
            if self.lockstep:
                self.box.new_pose.clear()
                try:
                    await asyncio.wait_for(self.box.new_pose.wait(), 2.0)
                except asyncio.TimeoutError:
                    pass
                await self._vehicles_caught_up(core)
            else:
                next_tick += self.period_s
                late = loop.time() - next_tick
                if late > self.period_s:  # overrun by more than a period: skip ticks, keep the phase
                    self.result.overruns += 1
                    next_tick += self.period_s * int(late / self.period_s)
                await asyncio.sleep(max(0.0, next_tick - loop.time()))
                self.result.lateness_s.append(loop.time() - next_tick)
            t0 = time.perf_counter()
            done = self._tick(core, loop.time() - start)
            self.result.compute_s.append(time.perf_counter() - t0)
            if done:
                return

    def _tick(self, core: MissionCore, wall_s: float) -> bool:
        box = self.box.state
        t = box.t_s if box is not None else 0.0
        # The mission's age is our own monotonic clock: a pose's stamp is the sender's word. Only in
        # lockstep, where the GCS follows the emulator's simulated time by design (so the timeout means
        # the same as in-process), may it run ahead on the stamps the pose gate accepted (increasing,
        # each step bounded); the wall clock still moves it should the poses stop.
        elapsed_s = wall_s
        if self.lockstep and box is not None:
            if self._t0_box_s is None:
                self._t0_box_s = t
            elapsed_s = max(wall_s, t - self._t0_box_s)
        outcomes, self._outcomes = tuple(self._outcomes), []
        inp = StepInput(
            t,
            box,
            self.box.age_s(),
            tuple(vehicle_input(link, t, off) for link, off in zip(self.links, self._offset_yz_m)),
            elapsed_s,
            self._aborts,
            outcomes,
            box_north_m=self.box.north_m,
        )
        out = core.step(inp)
        sent = False
        for link, sp in zip(self.links, out.setpoints):
            if sp is not None:
                link.send_attitude(sp.q_NED_FRD, sp.thrust_norm)
                sent = True
        if sent:
            self.result.pose_age_at_send_s.append(self.box.age_s())
        for cmd in out.commands:
            task = asyncio.create_task(self._run_command(cmd))
            self._tasks.add(task)
            task.add_done_callback(self._tasks.discard)
        for event in out.events:
            log.log(
                logging.WARNING if event.kind == "failsafe" else logging.INFO,
                "t = %.2f s: %s %s",
                event.t_s,
                event.kind,
                event.text,
            )
            self._emit(event)
        if out.record is not None:
            self._observe(out.record)
        return out.done

    async def _run_command(self, cmd: Command) -> None:
        async def one(link: VehicleLink) -> None:
            if cmd.kind is CommandKind.SET_MODE:
                assert cmd.mode is not None
                await link.set_mode(cmd.mode)
            elif cmd.kind is CommandKind.ARM:
                await link.arm(ready=lambda: position_held(link.telemetry()))
            elif cmd.kind is CommandKind.DISARM:
                await link.disarm()
            else:
                await link.land()

        results = await asyncio.gather(*(one(self.links[i]) for i in cmd.vehicles), return_exceptions=True)
        errors = [f"{exc}" for exc in results if isinstance(exc, BaseException)]
        if errors:
            log.warning("%s failed: %s", cmd.kind.value, "; ".join(errors))
        self._outcomes.append(CommandOutcome(cmd.command_id, "; ".join(errors) or None))

    async def _vehicles_caught_up(self, core: MissionCore, timeout_s: float = 0.1) -> None:
        """Lockstep: wait for each vehicle's position of the same period as the box pose (the
        emulator sends the pose first), so box and vehicles are measured at one instant."""
        if self.box.state is None:
            return
        t_ms = self.box.state.t_s * 1e3 - 1.0  # time_boot_ms is truncated to whole milliseconds
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if all(link.telemetry().time_boot_ms >= t_ms for i, link in enumerate(self.links) if i not in core.lost):
                return
            await asyncio.sleep(0.0002)

    def _emit(self, event: MissionEvent) -> None:
        for o in self.observers:
            o.on_event(event)

    def _observe(self, record: TickRecord) -> None:
        self.result.rows.append(run_row(record))
        if self.observers:
            full = dataclasses.replace(
                record,
                telemetry=tuple(link.telemetry() for link in self.links),
                health=tuple(link.health() for link in self.links),
            )
            for o in self.observers:
                o.on_tick(full)
        if self.on_progress is not None:
            err = math.hypot(*(record.box.p_W_m - record.reference.p_W_m))
            T = record.tensions.T_B_N
            self.on_progress(record.phase, record.t_s, record.t_mission_s, err, (math.hypot(*T[0]), math.hypot(*T[1])))
