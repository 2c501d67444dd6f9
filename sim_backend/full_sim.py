"""The whole chain in-process: plant at a fixed step, GCS core at its own rate with zero-order hold
and a transport delay on measurements and on setpoints. Pure: time is simulated.

At control tick t_k the GCS sees the plant as it was at t_k - d (box pose and vehicle states
stamped with that time), evaluates the references at that timestamp, and its setpoints reach the
vehicles at t_k + d. Before t = 0 the box hovered at its initial state with the GCS streaming: the
ticks before the first delayed measurement arrives see the initial state, and the vehicles hold the
first tick's setpoints from the start. One row per control tick is logged; ``FULL_LOG_COLUMNS``
documents them (sim_backend/full_log.py).
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass
from typing import Callable

from gcs.core.control.box_controller import BoxController
from gcs.core.control.lead import aimed
from gcs.core.control.vehicles import CatenaryLayer
from gcs.core.trajectory import Trajectory
from gcs.core.types import Cone, Reference
from sim_backend.box_sim import RunLog
from sim_backend.full_log import FullLog
from sim_backend.plant import Plant


@dataclass(frozen=True)
class FullSimSettings:
    """From [sim] and [gcs] (sim_backend.experiments.run_full_experiment; the defaults live in gcs.config's
    SimConfig and GcsConfig)."""

    duration_s: float
    physics_rate_hz: float
    control_rate_hz: float
    delay_s: float  # each way: measurements to the GCS, setpoints to the vehicles

    def steps(self) -> tuple[int, int, int]:
        """(physics steps per control tick, delay in physics steps, total steps)."""
        every = self.physics_rate_hz / self.control_rate_hz
        delay = self.delay_s * self.physics_rate_hz
        if abs(every - round(every)) > 1e-9 or abs(delay - round(delay)) > 1e-9:
            raise ValueError("control period and delay must be whole multiples of the physics step")
        return round(every), round(delay), round(self.duration_s * self.physics_rate_hz)


@dataclass(frozen=True)
class PlantEvent:
    """A scheduled change: ``apply(plant)`` at ``t_s``."""

    t_s: float
    apply: Callable[[Plant], None]


def run_full(
    name: str,
    plant: Plant,
    controller: BoxController,
    layer: CatenaryLayer,
    trajectory: Trajectory,
    cones: tuple[Cone, Cone],
    settings: FullSimSettings,
    events: tuple[PlantEvent, ...] = (),
    on_progress: Callable[[float], None] | None = None,
) -> RunLog:
    every, delay, n_steps = settings.steps()
    ctrl_dt = every / settings.physics_rate_hz
    pending = sorted(events, key=lambda e: e.t_s)
    measurements: collections.deque = collections.deque()  # (step it reaches the GCS, plant.measured())
    latest = plant.measured()  # the pre-history: box, then the four vehicles
    setpoints: collections.deque = collections.deque()
    log = FullLog(plant, layer, cones)
    trajectory = _RecentReferences(trajectory)
    progress_every = max(1, n_steps // 100)
    k = 0
    while True:
        t = plant.state.t_s
        while pending and pending[0].t_s <= t + 1e-9:
            pending.pop(0).apply(plant)
        if (k + delay) % every == 0:  # a measurement that reaches the GCS at a tick, d later
            measurements.append((k + delay, plant.measured()))
        if k % every == 0:
            while measurements and measurements[0][0] <= k:
                latest = measurements.popleft()[1]
            box_m, veh_m = latest[0], latest[1:]
            ref = trajectory.at(box_m.t_s)
            box_lead, ref_lead = aimed(trajectory, box_m, ref, layer.gains.lead_s)
            cmd = controller.tick(box_lead, ref_lead, ctrl_dt)
            layer.update_contacts(box_m, veh_m, ctrl_dt, ref)
            sps, refs = layer.setpoints(trajectory, box_m.t_s, cmd.allocation.tensions, box_lead, veh_m)
            setpoints.append((k + delay, sps))
            if k == 0:  # the pre-history: these setpoints were streamed before t = 0 too
                for j, sp in enumerate(sps):
                    plant.set_setpoint(j, sp)
        while setpoints and setpoints[0][0] <= k:
            for j, sp in enumerate(setpoints.popleft()[1]):
                plant.set_setpoint(j, sp)
        if k % every == 0:
            log.record(trajectory.at(t), cmd, refs)
        if k == n_steps:
            break
        # Nothing happens between here and the next stop but physics: advance the plant in one call.
        stop = _next_stop(k, every, delay, n_steps, progress_every, setpoints, pending, t, plant.dt_s)
        plant.advance(stop - k)
        if k % every == 0 and not all(map(math.isfinite, plant.state.box)):
            plant.events.append((t, "state diverged; run stopped"))
            break
        if on_progress is not None and k % progress_every == 0:
            on_progress(k / n_steps)
        k = stop
    if on_progress is not None:
        on_progress(1.0)
    return RunLog(name, log.columns(), list(plant.events))


def _next_stop(k, every, delay, n_steps, progress_every, setpoints, pending, t_s, dt_s) -> int:
    """The next step index after ``k`` at which the loop has something to do besides physics:
    a control tick or logged row, a measurement, a setpoint arriving, a progress report, a plant
    event (conservatively early: its index is only estimated from its time), the end."""
    stop = min(
        (k // every + 1) * every,  # control tick
        k + 1 + (-(k + 1 + delay)) % every,  # measurement
        (k // progress_every + 1) * progress_every,
        n_steps,
    )
    if setpoints:
        stop = min(stop, setpoints[0][0])
    if pending:
        stop = min(stop, max(k + 1, k + math.floor((pending[0].t_s - t_s) / dt_s) - 1))
    return stop


class _RecentReferences:
    """The trajectory remembering its last results: at each tick the control, the vehicle layer's
    nominal path and the next tick's logged row all evaluate the reference at the same times."""

    def __init__(self, trajectory: Trajectory, size: int = 4):
        self._trajectory, self._size = trajectory, size
        self._floats: dict[float, tuple[float, ...]] = {}
        self._refs: dict[float, Reference] = {}

    def floats(self, t_s: float) -> tuple[float, ...]:
        return self._remember(self._floats, t_s, self._trajectory.floats)

    def at(self, t_s: float) -> Reference:
        return self._remember(self._refs, t_s, lambda t: Reference.from_floats(t, *self.floats(t)))

    def _remember(self, recent: dict, t_s: float, compute):
        value = recent.get(t_s)
        if value is None:
            value = recent[t_s] = compute(t_s)
            if len(recent) > self._size:
                del recent[next(iter(recent))]  # the oldest
        return value
