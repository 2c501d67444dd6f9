"""The paper's wrench controller, eqs. (6)-(8), with the feedforward of NOTES.

    f_W = Kp e + Kv edot + m g e_z [+ m rdd_d],   e = r_d - r      (6)
    tau = k_theta e_theta + k_omega e_omega [+ J thdd_d]            (7)
    f_B = R(theta)^T f_W                                           (8)

``feedforward=False`` reproduces the paper as written (a 22.8 mm lag on its circle).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs.core.frames import world_to_body_yz
from gcs.core.types import BoxState, Estimates, Reference, Wrench


@dataclass(frozen=True)
class PDGains:
    kp_Npm: float
    kv_Nspm: float
    k_theta_Nmprad: float
    k_omega_Nmsprad: float


@dataclass(frozen=True)
class WrenchPD:
    """PD wrench law on the controller's model of the box (mass, inertia)."""

    mass_kg: float
    inertia_kgm2: float
    gains: PDGains
    feedforward: bool
    gravity_mps2: float

    def wrench(self, state: BoxState, ref: Reference) -> Wrench:
        fy_B, fz_B, tau = self._wrench_B(state, ref)
        return Wrench(np.array((fy_B, fz_B)), tau)

    def request(self, state: BoxState, ref: Reference, dt_s: float) -> tuple[np.ndarray, Estimates | None]:
        """The allocation request: w = [f_B, tau] for the wrench map D."""
        return np.array(self._wrench_B(state, ref)), None

    def _wrench_B(self, state: BoxState, ref: Reference) -> tuple[float, float, float]:
        """(f_y^B N, f_z^B N, tau N m) as plain floats."""
        g, m = self.gains, self.mass_kg
        (ry, rz), (vy, vz) = ref.p_W_m.tolist(), ref.v_W_mps.tolist()
        (y, z), (sy, sz) = state.p_W_m.tolist(), state.v_W_mps.tolist()
        fy = g.kp_Npm * (ry - y) + g.kv_Nspm * (vy - sy)
        fz = g.kp_Npm * (rz - z) + g.kv_Nspm * (vz - sz) + m * self.gravity_mps2
        tau = g.k_theta_Nmprad * (ref.theta_rad - state.theta_rad) + g.k_omega_Nmsprad * (
            ref.omega_radps - state.omega_radps
        )
        if self.feedforward:
            ay, az = ref.a_W_mps2.tolist()
            fy, fz = fy + m * ay, fz + m * az
            tau += self.inertia_kgm2 * ref.alpha_radps2
        return (*world_to_body_yz(state.theta_rad, fy, fz), tau)
