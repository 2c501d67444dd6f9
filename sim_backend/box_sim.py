"""Box-level closed loop: RK4 plant at a fixed step, controller at its own rate, zero-order hold.

Pure: time is simulated, and the caller receives the log as arrays. One row is logged per control
tick; ``LOG_COLUMNS`` documents every column (docs/run-log.md lists them; a test keeps both in step).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from gcs.core.control.box_controller import BoxController
from gcs.core.control.geometry import cone_violation_rad, signed_tension_N
from gcs.core.frames import direction_angle_rad
from gcs.core.records import ESTIMATE_COLUMNS, estimate_values, truth_values
from gcs.core.trajectory import Trajectory
from gcs.core.types import BoxState, Cone
from sim_backend.box_plant import BoxTruth, State, rk4_step
from sim_backend.events import Event

LOG_COLUMNS: dict[str, str] = {
    "t_s": "simulation time at the control tick, s",
    "y_m": "box position y in {W}, m",
    "z_m": "box position z in {W} (up), m",
    "theta_rad": "box angle about +x, rad",
    "vy_mps": "box velocity y, m/s",
    "vz_mps": "box velocity z, m/s",
    "omega_radps": "box angular rate, rad/s",
    "ref_y_m": "reference y, m",
    "ref_z_m": "reference z, m",
    "ref_theta_rad": "reference angle, rad",
    "pos_err_m": "|r - r_d|, m",
    "theta_err_deg": "theta - theta_d, deg",
    "req_0": "allocation request 0: f_y^B (N) for D, or v1 (N) for the adaptive map",
    "req_1": "allocation request 1: f_z^B (N), or v2 (N)",
    "req_2": "allocation request 2: tau (N m), or v3 (N)",
    "T1y_B_N": "cable 1 force on the box, y in {B}, N (both quadrotors of robot 1)",
    "T1z_B_N": "cable 1 force on the box, z in {B}, N",
    "T2y_B_N": "cable 2 force on the box, y in {B}, N",
    "T2z_B_N": "cable 2 force on the box, z in {B}, N",
    "tension1_N": "cable 1 pull magnitude, N; negative if it points away from its cone (a push)",
    "tension2_N": "cable 2 pull magnitude, N; negative as above",
    "angle1_deg": "direction of cable 1's pull in {B}, atan2(T1z, T1y), deg",
    "angle2_deg": "direction of cable 2's pull in {B}, deg",
    "cone_violation1_deg": "how far cable 1's pull is outside its cone, deg (0 inside)",
    "cone_violation2_deg": "how far cable 2's pull is outside its cone, deg",
    "alloc_status": "allocation status: optimal | relaxed | infeasible-best-effort",
    "alloc_residual": "allocation residual ||A T - request||",
    "alloc_solve_us": "allocation wall time, microseconds (diagnostic only)",
    "alloc_active": "constraints at their bound, separated by '+'",
    "mass_hat_kg": "adaptive mass estimate, kg (empty without adaptation)",
    "inertia_hat_kgm2": "adaptive inertia estimate, kg m^2 (symmetric law: beta1 times the model's p_y)",
    "p1y_hat_m": "adaptive estimate of contact 1 in {B}, y, m (symmetric law: the model's p_y)",
    "p1z_hat_m": "adaptive estimate of contact 1 in {B}, z, m (symmetric law: beta2 times the model's p_y)",
    "p2y_hat_m": "adaptive estimate of contact 2 in {B}, y, m (symmetric law: -p1y_hat_m)",
    "p2z_hat_m": "adaptive estimate of contact 2 in {B}, z, m (symmetric law: p1z_hat_m)",
    "beta1_hat_kgm": "inertia_hat_kgm2 / p1y_hat_m, kg m (the symmetric law's beta1)",
    "beta2_hat": "p1z_hat_m / p1y_hat_m (the symmetric law's beta2)",
    "mass_true_kg": "true box mass, kg",
    "inertia_true_kgm2": "true box inertia, kg m^2",
    "p1y_true_m": "true contact 1 in {B}, y, m",
    "p1z_true_m": "true contact 1 in {B}, z, m",
    "p2y_true_m": "true contact 2 in {B}, y, m",
    "p2z_true_m": "true contact 2 in {B}, z, m",
    "beta1_true_kgm": "true J/p1_y, kg m",
    "beta2_true": "true p1_z/p1_y",
}

SLIP_THRESHOLD_DEG = 0.1  # a box-level "slip event": a pull leaving its cone by more than this


@dataclass(frozen=True)
class SimSettings:
    """From [sim] (sim_backend.experiments.run_experiment; the defaults live in gcs.config.SimConfig)."""

    duration_s: float
    physics_rate_hz: float
    control_rate_hz: float

    def control_every(self) -> int:
        """Physics steps per control tick (the control period must be a multiple of the step)."""
        ratio = self.physics_rate_hz / self.control_rate_hz
        n = round(ratio)
        if n < 1 or abs(ratio - n) > 1e-9:
            raise ValueError("physics_rate_hz must be an integer multiple of control_rate_hz")
        return n


@dataclass
class RunLog:
    """The logged columns of one run, and its discrete events as (t_s, text)."""

    name: str
    columns: dict[str, np.ndarray]
    events: list[tuple[float, str]] = field(default_factory=list)


def run_box(
    name: str,
    box: BoxTruth,
    cones: tuple[Cone, Cone],
    controller: BoxController,
    trajectory: Trajectory,
    initial: State,
    settings: SimSettings,
    events: tuple[Event, ...] = (),
    on_progress: Callable[[float], None] | None = None,
) -> RunLog:
    """Simulate one run and return its log. ``on_progress`` receives the fraction done."""
    dt = 1.0 / settings.physics_rate_hz
    every = settings.control_every()
    n_steps = int(round(settings.duration_s * settings.physics_rate_hz))
    pending = sorted(events, key=lambda e: e.t_s)
    log: dict[str, list] = {k: [] for k in LOG_COLUMNS}
    notes: list[tuple[float, str]] = []
    x = initial
    T = (0.0, 0.0, 0.0, 0.0)
    outside = [False, False]
    progress_every = max(1, n_steps // 100)
    for k in range(n_steps + 1):
        t = k * dt
        while pending and pending[0].t_s <= t + 1e-12:
            ev = pending.pop(0)
            box = ev.apply(box)
            notes.append((t, ev.describe()))
        if k % every == 0:
            state = BoxState(t, x[0:2], x[2], x[3:5], x[5])
            ref = trajectory.at(t)
            cmd = controller.tick(state, ref, every * dt)
            T = tuple(float(v) for v in cmd.allocation.tensions.as_vector())
            _record(log, state, ref, cmd, T, cones, box)
            for i in range(2):
                now_outside = log[f"cone_violation{i + 1}_deg"][-1] > SLIP_THRESHOLD_DEG
                if now_outside and not outside[i]:
                    notes.append((t, f"cable {i + 1} pull left its cone"))
                outside[i] = now_outside
        if k == n_steps:
            break
        x = rk4_step(x, T, box, dt)
        if not all(math.isfinite(v) for v in x):
            notes.append((t, "state diverged; run stopped"))
            break
        if on_progress is not None and k % progress_every == 0:
            on_progress(k / n_steps)
    if on_progress is not None:
        on_progress(1.0)
    columns = {}
    for key, values in log.items():
        columns[key] = np.array(values, dtype=object if key in ("alloc_status", "alloc_active") else float)
    return RunLog(name, columns, notes)


def _record(log, state: BoxState, ref, cmd, T, cones, box: BoxTruth) -> None:
    err = state.p_W_m - ref.p_W_m
    row = {
        "t_s": state.t_s,
        "y_m": state.p_W_m[0],
        "z_m": state.p_W_m[1],
        "theta_rad": state.theta_rad,
        "vy_mps": state.v_W_mps[0],
        "vz_mps": state.v_W_mps[1],
        "omega_radps": state.omega_radps,
        "ref_y_m": ref.p_W_m[0],
        "ref_z_m": ref.p_W_m[1],
        "ref_theta_rad": ref.theta_rad,
        "pos_err_m": math.hypot(err[0], err[1]),
        "theta_err_deg": math.degrees(state.theta_rad - ref.theta_rad),
        "req_0": cmd.request[0],
        "req_1": cmd.request[1],
        "req_2": cmd.request[2],
        "T1y_B_N": T[0],
        "T1z_B_N": T[1],
        "T2y_B_N": T[2],
        "T2z_B_N": T[3],
        "alloc_status": cmd.allocation.status.value,
        "alloc_residual": cmd.allocation.residual_N,
        "alloc_solve_us": cmd.allocation.solve_time_s * 1e6,
        "alloc_active": "+".join(cmd.allocation.active),
        **truth_values(box.mass_kg, box.inertia_kgm2, box.p1_B_m, box.p2_B_m),
    }
    for i in range(2):
        T_i = np.array(T[2 * i : 2 * i + 2])
        row[f"tension{i + 1}_N"] = signed_tension_N(T_i, cones[i])
        row[f"angle{i + 1}_deg"] = math.degrees(direction_angle_rad(T_i))
        row[f"cone_violation{i + 1}_deg"] = math.degrees(cone_violation_rad(T_i, cones[i]))
    row.update(zip(ESTIMATE_COLUMNS, estimate_values(cmd.estimates)))
    for key in LOG_COLUMNS:
        log[key].append(row[key])
