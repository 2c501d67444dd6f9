"""The whole mission in-process: the GCS's mission step against the plant and four PX4 models.

Pure: time is simulated. The plant and the flight stacks (``FlightStacks``) step at the physics
rate; at each control tick the mission step sees them as they were ``delay_s`` ago (box pose,
vehicle states, modes, armed and landed), and its setpoints and commands reach the vehicles
``delay_s`` later. A command's acknowledgement comes back ``delay_s`` after it arrived. Nothing
else differs from a mission flown by ``catenary launch``: same step, same failsafes, same verdict.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field, replace
from typing import Callable, Sequence

from gcs.core.mission_io import Command, CommandKind, CommandOutcome, StepInput, VehicleInput
from gcs.core.mission_step import MissionCore
from gcs.core.px4_modes import Px4Mode
from gcs.core.records import Observer, run_row
from gcs.core.verdict import Truth
from sim_backend import px4_model as px4
from sim_backend.flight_stacks import FlightStacks

RATES_IGNORED = 0b111  # SET_ATTITUDE_TARGET type_mask as the GCS sends it: attitude and thrust only


@dataclass(frozen=True)
class MissionSimSettings:
    control_rate_hz: float
    delay_s: float  # transport delay, each way
    max_duration_s: float  # simulated; a mission still running then is cut off (the step's own timeout acts first)


@dataclass(frozen=True)
class WorldEvent:
    """A change to the simulated world at ``t_s``: ``apply(stacks)`` (wind, a mass step, a pilot's switch...)."""

    t_s: float
    apply: Callable[[FlightStacks], None]
    text: str = ""


@dataclass
class MissionSimResult:
    core: MissionCore
    rows: list[tuple] = field(default_factory=list)
    truth: Truth | None = None
    events: list[tuple[float, str]] = field(default_factory=list)  # the plant's and the vehicles' own
    ticks: int = 0


def _command_params(cmd: Command) -> tuple[int, list[float]]:
    """COMMAND_LONG (MAV_CMD, params) for a mission command, as the MAVLink links send it."""
    if cmd.kind is CommandKind.SET_MODE:
        main, sub = Px4Mode[cmd.mode or ""].value
        return px4.MAV_CMD_DO_SET_MODE, [float(px4.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub)]
    if cmd.kind is CommandKind.ARM:
        return px4.MAV_CMD_COMPONENT_ARM_DISARM, [1.0]
    if cmd.kind is CommandKind.DISARM:
        return px4.MAV_CMD_COMPONENT_ARM_DISARM, [0.0]
    return px4.MAV_CMD_NAV_LAND, []


def truth_of(stacks: FlightStacks) -> Truth:
    plant, st = stacks.plant, stacks.plant.state
    slips = sum("slipped" in text for _, text in plant.events)
    return Truth(
        float(st.box[1]),
        float(st.box[2]),
        slips,
        tuple(bool(a) for a in st.attached),
        tuple(stacks.landed(j) for j in range(4)),
        tuple(v.armed for v in stacks.vehicles),
    )


def run_mission(
    core: MissionCore,
    stacks: FlightStacks,
    settings: MissionSimSettings,
    world: Sequence[WorldEvent] = (),
    on_progress: Callable[[float], None] | None = None,
    observers: Sequence[Observer] = (),
) -> MissionSimResult:
    """Fly ``core`` against ``stacks`` until the mission is done (or ``max_duration_s``); ``on_progress``
    gets the simulated time (s) every hundred ticks; ``observers`` every tick record and event (the
    run folder's mission.mcap)."""
    dt = stacks.plant.dt_s
    every, delay = round(1.0 / (settings.control_rate_hz * dt)), round(settings.delay_s / dt)
    if abs(every * dt * settings.control_rate_hz - 1.0) > 1e-9 or abs(delay * dt - settings.delay_s) > 1e-9:
        raise ValueError("control period and delay must be whole multiples of the physics step")
    n_max = round(settings.max_duration_s / dt)
    pending = sorted(world, key=lambda e: e.t_s)
    result = MissionSimResult(core)
    measured: collections.deque = collections.deque()  # (step it reaches the GCS, what the GCS sees)
    latest, latest_k = _measure(stacks), 0  # the pre-history: what the GCS saw before t = 0
    to_vehicles: collections.deque = collections.deque()  # (step it arrives, setpoints or a command)
    acks: collections.deque = collections.deque()  # (step the GCS hears it, CommandOutcome)
    k = 0
    while k <= n_max:
        t = stacks.t_s
        while pending and pending[0].t_s <= t + 1e-9:
            event = pending.pop(0)
            event.apply(stacks)
            result.events.append((t, event.text or "world event"))
        if (k + delay) % every == 0:
            measured.append((k + delay, _measure(stacks)))
        while to_vehicles and to_vehicles[0][0] <= k:
            _, what = to_vehicles.popleft()
            if isinstance(what, Command):
                acks.append((k + delay, _execute(stacks, what)))
            else:
                for j, sp in enumerate(what):
                    if sp is not None:
                        stacks.attitude_target(j, sp.q_NED_FRD, sp.thrust_norm, RATES_IGNORED)
        if k % every == 0:
            while measured and measured[0][0] <= k:
                latest_k, latest = measured.popleft()
            outcomes = []
            while acks and acks[0][0] <= k:
                outcomes.append(acks.popleft()[1])
            box, vehicles = latest
            age_s = (k - latest_k) * dt
            vehicles = tuple(replace(v, heartbeat_age_s=age_s, telemetry_age_s=age_s) for v in vehicles)
            out = core.step(StepInput(box.t_s, box, age_s, vehicles, t, 0, tuple(outcomes)))
            result.ticks += 1
            if out.record is not None:
                result.rows.append(run_row(out.record))
            for o in observers:
                for e in out.events:
                    o.on_event(e)
                if out.record is not None:
                    o.on_tick(out.record)
            for cmd in out.commands:
                to_vehicles.append((k + delay, cmd))
            if any(sp is not None for sp in out.setpoints):
                to_vehicles.append((k + delay, out.setpoints))
            if on_progress is not None and result.ticks % 100 == 0:
                on_progress(t)
            if out.done:
                break
        # Physics alone until the next thing happens: a tick, a measurement, an arrival, a world event.
        stop = min((k // every + 1) * every, k + 1 + (-(k + 1 + delay)) % every, n_max + 1)
        if to_vehicles:
            stop = min(stop, to_vehicles[0][0])
        if pending:
            stop = min(stop, max(k + 1, k + math.floor((pending[0].t_s - t) / dt)))
        stacks.advance(stop - k)
        if not all(map(math.isfinite, stacks.plant.state.box)):
            stacks.plant.events.append((stacks.t_s, "state diverged; run stopped"))
            break
        k = stop
    result.truth = truth_of(stacks)
    result.events += list(stacks.plant.events)
    result.events += [(t, f"vehicle {j + 1}: {text}") for j, v in enumerate(stacks.vehicles) for t, text in v.events]
    result.events.sort(key=lambda e: e[0])
    return result


def _measure(stacks: FlightStacks):
    """What the GCS would receive now: the box pose and each vehicle's state, mode and flags."""
    box, *states = stacks.plant.measured()
    vehicles = tuple(
        VehicleInput(j + 1, st, 0.0, 0.0, v.mode.name, v.armed, stacks.landed(j), north_m=north_of(stacks, j))
        for j, (st, v) in enumerate(zip(states, stacks.vehicles))
    )
    return box, vehicles


def north_of(stacks: FlightStacks, j: int) -> float:
    """Vehicle j's NED north in the planar plant: fixed, beyond its edge's end (as the emulator reports
    it in LOCAL_POSITION_NED); vehicles 1 and 2 north of the plane, 3 and 4 south. The box is at 0."""
    p = stacks.plant.params
    x = 0.5 * p.box_depth_m + p.cables[j % 2].x_offset_m
    return x if j < 2 else -x


def _execute(stacks: FlightStacks, cmd: Command) -> CommandOutcome:
    command, params = _command_params(cmd)
    errors = []
    for j in cmd.vehicles:
        ack = stacks.command(j, command, params)
        if ack.result != px4.MAV_RESULT_ACCEPTED:
            errors.append(f"vehicle {j + 1}: command {command}: MAV_RESULT {ack.result}")
    return CommandOutcome(cmd.command_id, "; ".join(errors) or None)
