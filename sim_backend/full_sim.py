"""The whole chain in-process: plant at a fixed step, GCS core at its own rate with zero-order hold
and a transport delay on measurements and on setpoints. Pure: time is simulated.

At control tick t_k the GCS sees the plant as it was at t_k - d (box pose and vehicle states
stamped with that time), evaluates the references at that timestamp, and its setpoints reach the
vehicles at t_k + d. One row per control tick is logged; ``FULL_LOG_COLUMNS`` documents them.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from gcs.control.box_controller import BoxController
from gcs.control.geometry import cone_violation_rad, signed_tension_N
from gcs.control.vehicles import CatenaryLayer
from gcs.frames import q_ned_frd_to_planar_angle, unit
from gcs.trajectory import Trajectory
from gcs.types import Cone
from sim_backend.box_sim import LOG_COLUMNS, RunLog
from sim_backend.plant import Plant

FULL_LOG_COLUMNS: dict[str, str] = {
    **{k: v for k, v in LOG_COLUMNS.items() if not k.startswith(("tension", "angle", "cone_violation"))},
    "tension1_N": "robot 1's actual pull on the box (both segments), N; negative would be a push",
    "tension2_N": "robot 2's actual pull on the box, N",
    "angle1_deg": "direction of robot 1's actual pull in {B}, deg",
    "angle2_deg": "direction of robot 2's actual pull in {B}, deg",
    "cone_violation1_deg": "how far robot 1's actual pull is outside its allocation cone, deg",
    "cone_violation2_deg": "how far robot 2's actual pull is outside its allocation cone, deg",
    "cable1_N": "tension in cable 1 (one value along the whole cable), N",
    "cable2_N": "tension in cable 2, N",
    "attached1": "1 while cable 1 holds on its edge, 0 after it came free",
    "attached2": "1 while cable 2 holds on its edge",
    **{f"v{j}_{q}": d.format(j=j) for j in range(1, 5) for q, d in (
        ("y_m", "vehicle {j} position y, m"),
        ("z_m", "vehicle {j} position z, m"),
        ("phi_deg", "vehicle {j} planar tilt, deg"),
        ("phi_sp_deg", "vehicle {j} tilt setpoint as applied onboard, deg"),
        ("thrust_norm", "vehicle {j} normalized thrust setpoint as applied onboard, 0..1"),
        ("ref_y_m", "vehicle {j} reference position y, m"),
        ("ref_z_m", "vehicle {j} reference position z, m"),
    )},
    "contact1_y_B_m": "GCS estimate of contact 1 in {B}, y, m",
    "contact1_z_B_m": "GCS estimate of contact 1 in {B}, z, m",
    "contact2_y_B_m": "GCS estimate of contact 2 in {B}, y, m",
    "contact2_z_B_m": "GCS estimate of contact 2 in {B}, z, m",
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
    measurements: collections.deque = collections.deque()
    setpoints: collections.deque = collections.deque()
    log: dict[str, list] = {k: [] for k in FULL_LOG_COLUMNS}
    cmd = refs = None
    progress_every = max(1, n_steps // 100)
    for k in range(n_steps + 1):
        t = plant.state.t_s
        while pending and pending[0].t_s <= t + 1e-9:
            pending.pop(0).apply(plant)
        if (k + delay) % every == 0:  # the measurement the GCS will use at the next tick
            measurements.append((plant.box_state(), [plant.vehicle_state(j) for j in range(4)]))
        if k % every == 0 and measurements:
            box_m, veh_m = measurements.popleft()
            ref = trajectory.at(box_m.t_s)
            cmd = controller.tick(box_m, ref, ctrl_dt)
            layer.update_contacts(box_m, veh_m, ctrl_dt)
            sps, refs = layer.setpoints(trajectory, box_m.t_s, cmd.allocation.tensions, box_m, veh_m)
            setpoints.append((k + delay, sps))
        while setpoints and setpoints[0][0] <= k:
            for j, sp in enumerate(setpoints.popleft()[1]):
                plant.set_setpoint(j, sp)
        if k % every == 0 and cmd is not None:
            _record(log, plant, trajectory.at(t), cmd, refs, layer, cones)
        if k == n_steps:
            break
        plant.step()
        if k % every == 0 and not all(math.isfinite(v) for v in plant.state.box):
            plant.events.append((t, "state diverged; run stopped"))
            break
        if on_progress is not None and k % progress_every == 0:
            on_progress(k / n_steps)
    if on_progress is not None:
        on_progress(1.0)
    columns = {
        key: np.array(v, dtype=object if key in ("alloc_status", "alloc_active") else float) for key, v in log.items()
    }
    return RunLog(name, columns, list(plant.events))


def _record(log, plant: Plant, ref, cmd, refs, layer: CatenaryLayer, cones) -> None:
    st = plant.state
    y, z, th, vy, vz, om = st.box
    T = cmd.allocation.tensions.as_vector()
    est = cmd.estimates
    p1 = plant.params.contacts[0].p_B_m
    row = {
        "t_s": st.t_s, "y_m": y, "z_m": z, "theta_rad": th, "vy_mps": vy, "vz_mps": vz, "omega_radps": om,
        "ref_y_m": ref.p_W_m[0], "ref_z_m": ref.p_W_m[1], "ref_theta_rad": ref.theta_rad,
        "pos_err_m": math.hypot(y - ref.p_W_m[0], z - ref.p_W_m[1]),
        "theta_err_deg": math.degrees(th - ref.theta_rad),
        "req_0": cmd.request[0], "req_1": cmd.request[1], "req_2": cmd.request[2],
        "T1y_B_N": T[0], "T1z_B_N": T[1], "T2y_B_N": T[2], "T2z_B_N": T[3],
        "alloc_status": cmd.allocation.status.value, "alloc_residual": cmd.allocation.residual_N,
        "alloc_solve_us": cmd.allocation.solve_time_s * 1e6, "alloc_active": "+".join(cmd.allocation.active),
        "mass_hat_kg": est.mass_kg if est else math.nan,
        "beta1_hat_kgm": est.beta1_kgm if est else math.nan,
        "beta2_hat": est.beta2 if est else math.nan,
        "mass_true_kg": plant.mass_kg,
        "beta1_true_kgm": plant.params.box_inertia_kgm2 / p1[0],
        "beta2_true": p1[1] / p1[0],
    }
    for i in range(2):
        ang = st.pull_angle_B_deg[i]
        pull = 0.0
        if st.attached[i] and st.tension_N[i] > 0.0 and math.isfinite(ang):
            # Both segments of a cable pull along nearly the same planar direction.
            pull = _robot_pull_N(plant, i)
        u = unit(math.radians(ang)) * pull if math.isfinite(ang) else np.zeros(2)
        row[f"tension{i + 1}_N"] = signed_tension_N(u, cones[i]) if pull > 0 else 0.0
        row[f"angle{i + 1}_deg"] = ang if pull > 0 else math.nan
        row[f"cone_violation{i + 1}_deg"] = math.degrees(cone_violation_rad(u, cones[i])) if pull > 0 else 0.0
        row[f"cable{i + 1}_N"] = st.tension_N[i]
        row[f"attached{i + 1}"] = 1.0 if st.attached[i] else 0.0
        py, pz = layer.contacts_B_m[i]
        row[f"contact{i + 1}_y_B_m"], row[f"contact{i + 1}_z_B_m"] = py, pz
    for j in range(4):
        v, ob = st.vehicles[j], plant.onboard[j]
        row[f"v{j + 1}_y_m"], row[f"v{j + 1}_z_m"], row[f"v{j + 1}_phi_deg"] = v[0], v[1], math.degrees(v[2])
        sp = ob.setpoint
        row[f"v{j + 1}_phi_sp_deg"] = math.degrees(q_ned_frd_to_planar_angle(sp.q_NED_FRD)) if sp else math.nan
        row[f"v{j + 1}_thrust_norm"] = sp.thrust_norm if sp else math.nan
        row[f"v{j + 1}_ref_y_m"] = refs.p_W_m[j, 0] if refs is not None else math.nan
        row[f"v{j + 1}_ref_z_m"] = refs.p_W_m[j, 1] if refs is not None else math.nan
    for key in FULL_LOG_COLUMNS:
        log[key].append(row[key])


def _robot_pull_N(plant: Plant, i: int) -> float:
    """Magnitude of robot i's pull on the box: tension times the sum of its two segment directions."""
    st, p = plant.state, plant.params
    y, z, th = st.box[0], st.box[1], st.box[2]
    c, s = math.cos(th), math.sin(th)
    py, pz = st.contact_p_B_m[i]
    cy, cz = y + c * py - s * pz, z + s * py + c * pz
    dx = p.cables[i].x_offset_m
    sy = sz = 0.0
    for j in (i, i + 2):
        vy_, vz_ = st.vehicles[j][0] - cy, st.vehicles[j][1] - cz
        seg = math.sqrt(vy_ * vy_ + vz_ * vz_ + dx * dx)
        sy += vy_ / seg
        sz += vz_ / seg
    return st.tension_N[i] * math.hypot(sy, sz)
