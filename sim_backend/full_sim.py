"""The whole chain in-process: plant at a fixed step, GCS core at its own rate with zero-order hold
and a transport delay on measurements and on setpoints. Pure: time is simulated.

At control tick t_k the GCS sees the plant as it was at t_k - d (box pose and vehicle states
stamped with that time), evaluates the references at that timestamp, and its setpoints reach the
vehicles at t_k + d. Before t = 0 the box hovered at its initial state with the GCS streaming: the
ticks before the first delayed measurement arrives see the initial state, and the vehicles hold the
first tick's setpoints from the start. One row per control tick is logged; ``FULL_LOG_COLUMNS``
documents them.
"""

from __future__ import annotations

import collections
import functools
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from gcs.control.box_controller import BoxCommand, BoxController
from gcs.control.geometry import cone_axis, cone_violation_rad
from gcs.control.vehicles import CatenaryLayer, VehicleRefs
from gcs.trajectory import Trajectory
from gcs.types import Cone, Reference
from sim_backend.box_sim import LOG_COLUMNS, RunLog
from sim_backend.plant import Plant

FULL_LOG_COLUMNS: dict[str, str] = {
    **{k: v for k, v in LOG_COLUMNS.items() if not k.startswith(("tension", "angle", "cone_violation"))},
    **{k.format(n=n): v.format(n=n) for n in (1, 2) for k, v in (
        ("tension{n}_N", "robot {n}'s actual pull on the box (both segments), N; negative would be a push"),
        ("angle{n}_deg", "direction of robot {n}'s actual pull in {{B}}, deg"),
        ("cone_violation{n}_deg", "how far robot {n}'s actual pull is outside its allocation cone, deg"),
        ("cable{n}_N", "tension in cable {n} (one value along the whole cable), N"),
        ("attached{n}", "1 while cable {n} holds on its edge, 0 after it came free"),
        ("contact{n}_y_B_m", "GCS estimate of contact {n} in {{B}}, y, m"),
        ("contact{n}_z_B_m", "GCS estimate of contact {n} in {{B}}, z, m"),
    )},
    **{f"v{j}_{q}": d.format(j=j) for j in range(1, 5) for q, d in (
        ("y_m", "vehicle {j} position y, m"),
        ("z_m", "vehicle {j} position z, m"),
        ("phi_deg", "vehicle {j} planar tilt, deg"),
        ("phi_sp_deg", "vehicle {j} tilt setpoint as applied onboard, deg"),
        ("thrust_norm", "vehicle {j} normalized thrust setpoint as applied onboard, 0..1"),
        ("ref_y_m", "vehicle {j} reference position y, m"),
        ("ref_z_m", "vehicle {j} reference position z, m"),
    )},
}


@dataclass(frozen=True)
class FullSimSettings:
    duration_s: float = 20.0
    physics_rate_hz: float = 1000.0
    control_rate_hz: float = 100.0
    delay_s: float = 0.010  # each way: measurements to the GCS, setpoints to the vehicles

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
    measurements: collections.deque = collections.deque()  # (step it reaches the GCS, box, vehicles)
    latest = (plant.box_state(), [plant.vehicle_state(j) for j in range(4)])  # the pre-history
    setpoints: collections.deque = collections.deque()
    rows: list[dict] = []
    trajectory = _RecentReferences(trajectory)
    progress_every = max(1, n_steps // 100)
    k = 0
    while True:
        t = plant.state.t_s
        while pending and pending[0].t_s <= t + 1e-9:
            pending.pop(0).apply(plant)
        if (k + delay) % every == 0:  # a measurement that reaches the GCS at a tick, d later
            measurements.append((k + delay, plant.box_state(), [plant.vehicle_state(j) for j in range(4)]))
        if k % every == 0:
            while measurements and measurements[0][0] <= k:
                latest = measurements.popleft()[1:]
            box_m, veh_m = latest
            ref = trajectory.at(box_m.t_s)
            cmd = controller.tick(box_m, ref, ctrl_dt)
            layer.update_contacts(box_m, veh_m, ctrl_dt)
            sps, refs = layer.setpoints(trajectory, box_m.t_s, cmd.allocation.tensions, box_m, veh_m)
            setpoints.append((k + delay, sps))
            if k == 0:  # the pre-history: these setpoints were streamed before t = 0 too
                for j, sp in enumerate(sps):
                    plant.set_setpoint(j, sp)
        while setpoints and setpoints[0][0] <= k:
            for j, sp in enumerate(setpoints.popleft()[1]):
                plant.set_setpoint(j, sp)
        if k % every == 0:
            rows.append(_row(plant, trajectory.at(t), cmd, refs, layer, cones))
        if k == n_steps:
            break
        # Nothing happens between here and the next stop but physics: advance the plant in one call.
        stop = _next_stop(k, every, delay, n_steps, progress_every, setpoints, pending, t, plant.dt_s)
        if k % every == 0:
            plant.step()
            if not all(map(math.isfinite, plant.state.box)):
                plant.events.append((t, "state diverged; run stopped"))
                break
            plant.advance(stop - k - 1)
        else:
            plant.advance(stop - k)
        if on_progress is not None and k % progress_every == 0:
            on_progress(k / n_steps)
        k = stop
    if on_progress is not None:
        on_progress(1.0)
    values = list(zip(*rows)) if rows else [()] * len(FULL_LOG_COLUMNS)
    columns = {
        key: np.array(v, dtype=object if key in ("alloc_status", "alloc_active") else float)
        for key, v in zip(FULL_LOG_COLUMNS, values)
    }
    return RunLog(name, columns, list(plant.events))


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
        out = self._floats.get(t_s)
        if out is None:
            out = self._floats[t_s] = self._trajectory.floats(t_s)
            if len(self._floats) > self._size:
                del self._floats[next(iter(self._floats))]  # the oldest
        return out

    def at(self, t_s: float) -> Reference:
        ref = self._refs.get(t_s)
        if ref is None:
            ref = self._refs[t_s] = Reference.from_floats(t_s, *self.floats(t_s))
            if len(self._refs) > self._size:
                del self._refs[next(iter(self._refs))]
        return ref


def _row(plant: Plant, ref: Reference, cmd: BoxCommand, refs: VehicleRefs, layer: CatenaryLayer, cones) -> tuple:
    """One logged row at the plant's current state: its values in ``FULL_LOG_COLUMNS`` order (a tuple,
    not a dict: thousands are kept, one per tick)."""
    st = plant.state
    # Each of the state's fields read once: a read may build a fresh list (the plant keeps an array).
    t, box, vehicles = st.t_s, st.box, st.vehicles
    attached, tension, angle, contacts = st.attached, st.tension_N, st.pull_angle_B_deg, st.contact_p_B_m
    y, z, th, vy, vz, om = box
    ref_y, ref_z = ref.p_W_m.tolist()
    alloc, est = cmd.allocation, cmd.estimates
    p1 = plant.params.contacts[0].p_B_m
    row = [
        t, y, z, th, vy, vz, om, ref_y, ref_z, ref.theta_rad,
        math.hypot(y - ref_y, z - ref_z), math.degrees(th - ref.theta_rad),
        *cmd.request.tolist(), *alloc.tensions.T_B_N.ravel().tolist(),
        alloc.status.value, alloc.residual_N, alloc.solve_time_s * 1e6, "+".join(alloc.active),
        *((est.mass_kg, est.beta1_kgm, est.beta2) if est else (math.nan,) * 3),
        plant.mass_kg, plant.params.box_inertia_kgm2 / p1[0], p1[1] / p1[0],
    ]
    for i in (0, 1):  # tension, angle, violation, cable tension, attached, contact estimate y, z
        ang = angle[i]
        pull = 0.0
        if attached[i] and tension[i] > 0.0 and math.isfinite(ang):
            pull = _robot_pull_N(box, vehicles, contacts[i], plant.params.cables[i].x_offset_m, tension[i], i)
        if pull > 0:
            # Both segments of a cable pull along nearly the same planar direction, at ``ang`` in {B}.
            a = math.radians(ang)
            u = (math.cos(a) * pull, math.sin(a) * pull)
            axis_y, axis_z = _cone_axis(cones[i])
            magnitude = math.hypot(u[0], u[1])  # as the box-level log computes it from the pull's components
            row += (magnitude if axis_y * u[0] + axis_z * u[1] >= 0.0 else -magnitude,  # negative: a push
                    ang, math.degrees(cone_violation_rad(u, cones[i])))
        else:
            row += (0.0, math.nan, 0.0)
        row += (tension[i], 1.0 if attached[i] else 0.0, *layer.contacts_B_m[i])
    P = refs.p_flat_W_m
    for j in range(4):  # position, tilt, tilt setpoint and thrust as applied onboard, reference position
        v, ob = vehicles[j], plant.onboard[j]
        sp = ob.setpoint
        row += (v[0], v[1], math.degrees(v[2]),
                math.degrees(ob.tilt_sp_rad) if sp else math.nan,  # decoded onboard from the quaternion
                sp.thrust_norm if sp else math.nan, P[2 * j], P[2 * j + 1])
    return tuple(row)


@functools.lru_cache(maxsize=8)
def _cone_axis(cone: Cone) -> tuple[float, float]:
    return tuple(cone_axis(cone).tolist())


def _robot_pull_N(box, vehicles, contact_B_m, x_offset_m: float, tension_N: float, i: int) -> float:
    """Magnitude of robot i's pull on the box: tension times the sum of its two segment directions."""
    y, z, th = box[0], box[1], box[2]
    c, s = math.cos(th), math.sin(th)
    py, pz = contact_B_m
    cy, cz = y + c * py - s * pz, z + s * py + c * pz
    dx = x_offset_m
    sy = sz = 0.0
    for j in (i, i + 2):
        vy_, vz_ = vehicles[j][0] - cy, vehicles[j][1] - cz
        seg = math.sqrt(vy_ * vy_ + vz_ * vz_ + dx * dx)
        sy += vy_ / seg
        sz += vz_ / seg
    return tension_N * math.hypot(sy, sz)
