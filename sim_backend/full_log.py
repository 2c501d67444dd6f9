"""The full-plant run log: at each control tick ``FullLog.record`` keeps the raw values (a copy of the
plant's state and the tick's immutable results, a few microseconds); ``columns`` derives every column
of ``FULL_LOG_COLUMNS`` at the end, over the whole run at once (numpy over each column).
"""

from __future__ import annotations

import math

import numpy as np

from gcs.core.control.box_controller import BoxCommand
from gcs.core.control.geometry import cone_axis, cone_violation_rad
from gcs.core.control.vehicles import CatenaryLayer, VehicleRefs
from gcs.core.records import ESTIMATE_COLUMNS, estimate_values, truth_values
from gcs.core.types import Cone, Reference
from sim_backend.box_sim import LOG_COLUMNS
from sim_backend.plant import Plant, snapshot_fields

FULL_LOG_COLUMNS: dict[str, str] = {
    **{k: v for k, v in LOG_COLUMNS.items() if not k.startswith(("tension", "angle", "cone_violation"))},
    **{
        k.format(n=n): v.format(n=n)
        for n in (1, 2)
        for k, v in (
            ("tension{n}_N", "robot {n}'s actual pull on the box (both segments), N; negative would be a push"),
            ("angle{n}_deg", "direction of robot {n}'s actual pull in {{B}}, deg"),
            ("cone_violation{n}_deg", "how far robot {n}'s actual pull is outside its allocation cone, deg"),
            ("cable{n}_N", "tension in cable {n} (one value along the whole cable), N"),
            ("attached{n}", "1 while cable {n} holds on its edge, 0 after it came free"),
            ("contact{n}_y_B_m", "the vehicle layer's (geometric) estimate of contact {n} in {{B}}, y, m"),
            ("contact{n}_z_B_m", "the vehicle layer's (geometric) estimate of contact {n} in {{B}}, z, m"),
        )
    },
    **{
        f"v{j}_{q}": d.format(j=j)
        for j in range(1, 5)
        for q, d in (
            ("y_m", "vehicle {j} position y, m"),
            ("z_m", "vehicle {j} position z, m"),
            ("phi_deg", "vehicle {j} planar tilt, deg"),
            ("phi_sp_deg", "vehicle {j} tilt setpoint as applied onboard, deg"),
            ("thrust_norm", "vehicle {j} normalized thrust setpoint as applied onboard, 0..1"),
            ("ref_y_m", "vehicle {j} reference position y, m"),
            ("ref_z_m", "vehicle {j} reference position z, m"),
        )
    },
}
TEXT_COLUMNS = ("alloc_status", "alloc_active")


class FullLog:
    def __init__(self, plant: Plant, layer: CatenaryLayer, cones: tuple[Cone, Cone]):
        self._plant, self._layer, self._cones = plant, layer, cones
        self._states: list[np.ndarray] = []
        self._ticks: list[tuple] = []

    def record(self, ref: Reference, cmd: BoxCommand, refs: VehicleRefs) -> None:
        """One row at the plant's current state (the reference is the box's at that time)."""
        onboard = self._plant.onboard
        self._states.append(self._plant.snapshot())
        self._ticks.append(
            (
                ref,
                cmd,
                refs.p_flat_W_m,
                tuple(self._layer.contacts_B_m),
                (onboard[0].setpoint, onboard[1].setpoint, onboard[2].setpoint, onboard[3].setpoint),
            )
        )

    def columns(self) -> dict[str, np.ndarray]:
        """Every column of ``FULL_LOG_COLUMNS``, one value per recorded row."""
        n = len(self._ticks)
        if n == 0:
            return {key: np.array([], dtype=object if key in TEXT_COLUMNS else float) for key in FULL_LOG_COLUMNS}
        s = snapshot_fields(np.array(self._states))
        refs, cmds, vehicle_refs, contacts, setpoints = zip(*self._ticks)
        box, vehicles = s["box"], s["vehicles"]
        y, z, th = box[:, 0], box[:, 1], box[:, 2]
        ref_p = np.array([r.p_W_m for r in refs])
        ref_th = np.array([r.theta_rad for r in refs])
        allocations = [c.allocation for c in cmds]
        estimates = [c.estimates for c in cmds]
        p1, p2 = self._plant.params.contacts[0].p_B_m, self._plant.params.contacts[1].p_B_m
        out = {
            "t_s": s["t_s"],
            "y_m": y,
            "z_m": z,
            "theta_rad": th,
            "vy_mps": box[:, 3],
            "vz_mps": box[:, 4],
            "omega_radps": box[:, 5],
            "ref_y_m": ref_p[:, 0],
            "ref_z_m": ref_p[:, 1],
            "ref_theta_rad": ref_th,
            "pos_err_m": np.hypot(y - ref_p[:, 0], z - ref_p[:, 1]),
            "theta_err_deg": np.degrees(th - ref_th),
        }
        request = np.array([c.request for c in cmds])
        tensions = np.array([a.tensions.T_B_N for a in allocations]).reshape(n, 4)
        out.update({f"req_{k}": request[:, k] for k in range(3)})
        out.update(zip(("T1y_B_N", "T1z_B_N", "T2y_B_N", "T2z_B_N"), tensions.T))
        out["alloc_status"] = np.array([a.status.value for a in allocations], dtype=object)
        out["alloc_residual"] = np.array([a.residual_N for a in allocations])
        out["alloc_solve_us"] = np.array([a.solve_time_s for a in allocations]) * 1e6
        out["alloc_active"] = np.array(["+".join(a.active) for a in allocations], dtype=object)
        out.update(zip(ESTIMATE_COLUMNS, np.array([estimate_values(e) for e in estimates]).reshape(n, -1).T))
        truth = truth_values(self._plant.params.box_mass_kg, self._plant.params.box_inertia_kgm2, p1, p2)
        out.update({key: np.full(n, value) for key, value in truth.items()})
        out["mass_true_kg"] = s["box_mass_kg"]
        cos_th, sin_th = np.cos(th), np.sin(th)
        contact_estimates = np.array(contacts)  # (n, 2, 2)
        for i in (0, 1):
            number = i + 1
            out.update(self._cable_columns(i, s, cos_th, sin_th, vehicles))
            out[f"cable{number}_N"] = s["tension_N"][:, i]
            out[f"attached{number}"] = np.where(s["attached"][:, i] != 0.0, 1.0, 0.0)
            out[f"contact{number}_y_B_m"] = contact_estimates[:, i, 0]
            out[f"contact{number}_z_B_m"] = contact_estimates[:, i, 1]
        P = np.array(vehicle_refs)  # (n, 8): [y1, z1, ..., y4, z4]
        for j in range(4):
            number, held = j + 1, [sp is not None for sp in (row[j] for row in setpoints)]
            out[f"v{number}_y_m"], out[f"v{number}_z_m"] = vehicles[:, j, 0], vehicles[:, j, 1]
            out[f"v{number}_phi_deg"] = np.degrees(vehicles[:, j, 2])
            # The tilt setpoint as the vehicle decoded it from the quaternion; NaN before any arrived.
            out[f"v{number}_phi_sp_deg"] = np.where(held, np.degrees(s["tilt_sp_rad"][:, j]), math.nan)
            out[f"v{number}_thrust_norm"] = np.array([row[j].thrust_norm if row[j] else math.nan for row in setpoints])
            out[f"v{number}_ref_y_m"], out[f"v{number}_ref_z_m"] = P[:, 2 * j], P[:, 2 * j + 1]
        return {key: out[key] for key in FULL_LOG_COLUMNS}

    def _cable_columns(self, i: int, s: dict, cos_th, sin_th, vehicles) -> dict[str, np.ndarray]:
        """Robot i's actual pull on the box: its magnitude (negative would be a push), direction in
        {B} and how far it lies outside its cone; (0, NaN, 0) while the cable is slack or off."""
        box, tension, angle = s["box"], s["tension_N"][:, i], s["pull_angle_B_deg"][:, i]
        py, pz = self._plant.state.contact_p_B_m[i]  # the true contact
        half_depth = 0.5 * self._plant.params.box_depth_m
        with np.errstate(all="ignore"):  # rows without a pull compute garbage, masked out below
            cy = box[:, 0] + cos_th * py - sin_th * pz
            cz = box[:, 1] + sin_th * py + cos_th * pz
            sy = sz = 0.0
            for j in (i, i + 2):  # the cable's two segments, to its front and back vehicle
                dy, dz = vehicles[:, j, 0] - cy, vehicles[:, j, 1] - cz
                dx = s["north_m"][:, j] - (half_depth if j < 2 else -half_depth)  # from its edge's end
                seg = np.sqrt(dy * dy + dz * dz + dx * dx)
                sy, sz = sy + dy / seg, sz + dz / seg
            pulling = (s["attached"][:, i] != 0.0) & (tension > 0.0) & np.isfinite(angle)
            pull = np.where(pulling, tension * np.hypot(sy, sz), 0.0)
            pulling &= pull > 0.0
            a = np.radians(np.where(pulling, angle, 0.0))
            # Both segments pull along nearly the same planar direction, ``angle`` in {B}.
            uy, uz = np.cos(a) * pull, np.sin(a) * pull
        axis_y, axis_z = cone_axis(self._cones[i]).tolist()
        magnitude = np.hypot(uy, uz)
        cone = self._cones[i]
        violation = [
            math.degrees(cone_violation_rad((u, w), cone)) if p else 0.0
            for u, w, p in zip(uy.tolist(), uz.tolist(), pulling.tolist())
        ]
        number = i + 1
        return {
            f"tension{number}_N": np.where(
                pulling, np.where(axis_y * uy + axis_z * uz >= 0.0, magnitude, -magnitude), 0.0
            ),
            f"angle{number}_deg": np.where(pulling, angle, math.nan),
            f"cone_violation{number}_deg": np.array(violation),
        }
