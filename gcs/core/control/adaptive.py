"""Slotine-Li adaptive box controller with parameter projection (NOTES, "Adaptive controller").

Assumes symmetric contacts p_1 = [p_y, p_z], p_2 = [-p_y, p_z] with p_y > 0 and adapts
m, beta1 = J / p_y and beta2 = p_z / p_y. Its output v = [v1, v2, v3] is allocated through
A_v (``gcs.core.control.geometry.ADAPTIVE_MAP``), which needs no contact points:

    e = r - r_d, s = edot + lam e, a_r = rdd_d - lam edot, phi = a_r + g e_z
    F_W = mhat phi - K_D s, [v1, v2] = R^T F_W,            mhat_dot = Proj(-gam_m s . phi)
    s_th = edot_th + lam_th e_th, alpha_r = thdd_d - lam_th edot_th
    v3 = b1hat alpha_r + b2hat v1 - k3 s_th,   b1hat_dot = Proj(-gam_1 s_th alpha_r),
                                               b2hat_dot = Proj(-gam_2 s_th v1)

Estimates are integrated with forward Euler over the controller period. ``adapt=False`` freezes
them (used while the box rests on the ground, and for the non-adaptive comparison). They are
reported physically (``Estimates``): J = beta1 p_y and p_z = beta2 p_y with p_y the model's, and
p_2 the mirror of p_1. ``gcs.core.control.adaptive_contacts`` adapts both contacts independently.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs.core.control.geometry import ADAPTIVE_MAP
from gcs.core.frames import world_to_body_yz
from gcs.core.types import BoxState, Estimates, Reference


@dataclass(frozen=True)
class AdaptiveGains:
    lam_radps: float
    k_d_Nspm: float
    lam_theta_radps: float
    k3: float
    gamma_mass: float
    gamma_beta1: float
    gamma_beta2: float


@dataclass(frozen=True)
class EstimateBounds:
    """Projection box for the estimates ([adaptive]'s defaults suit the paper's p_z > 0)."""

    mass_kg: tuple[float, float]
    beta1_kgm: tuple[float, float]
    beta2: tuple[float, float]

    def __post_init__(self):
        for name in ("mass_kg", "beta1_kgm", "beta2"):
            lo, hi = getattr(self, name)
            if not lo < hi:
                raise ValueError(f"estimate bound {name} must have lower < upper")


def estimates_from_model(mass_kg: float, inertia_kgm2: float, p1_B_m, p2_B_m) -> Estimates:
    """Initial estimates from a guessed box model (both laws start from it)."""
    p1 = (float(p1_B_m[0]), float(p1_B_m[1]))
    p2 = (float(p2_B_m[0]), float(p2_B_m[1]))
    if not p1[0] > 0:
        raise ValueError("the adaptive law needs p1_y > 0 (contact 1 on the +y side)")
    return Estimates(float(mass_kg), float(inertia_kgm2), p1, p2)


def project(value: float, rate: float, dt_s: float, bounds: tuple[float, float]) -> float:
    """One Euler step of value_dot = rate, held inside [lo, hi] (the rate is cut where it points out)."""
    lo, hi = bounds
    if (value <= lo and rate < 0.0) or (value >= hi and rate > 0.0):
        rate = 0.0
    return min(max(value + rate * dt_s, lo), hi)


def sliding_terms(
    state: BoxState, ref: Reference, lam_radps: float, gravity_mps2: float
) -> tuple[tuple[float, float], tuple[float, float]]:
    """The translational Slotine-Li terms both laws share: s = edot + lam e (m/s) and
    phi = rdd_d - lam edot + g e_z (m/s^2), as (y, z) float pairs (numpy on 2-vectors costs more
    than the arithmetic)."""
    (y, z), (vy, vz) = state.p_W_m.tolist(), state.v_W_mps.tolist()
    (ry, rz), (rvy, rvz), (ray, raz) = ref.p_W_m.tolist(), ref.v_W_mps.tolist(), ref.a_W_mps2.tolist()
    edot = (vy - rvy, vz - rvz)
    s = (edot[0] + lam_radps * (y - ry), edot[1] + lam_radps * (z - rz))
    return s, (ray - lam_radps * edot[0], raz - lam_radps * edot[1] + gravity_mps2)


class SlotineLiAdaptive:
    """Stateful adaptive law: ``request`` returns v and updates the estimates.

    ``initial`` is physical; the law keeps m, beta1 = J / p_y and beta2 = p_z / p_y with p_y =
    ``initial.p1_B_m[0]`` (the model's) and allocates through the fixed A_v."""

    matrix = ADAPTIVE_MAP  # the allocation matrix; it never changes
    varying_matrix = False

    def __init__(
        self,
        initial: Estimates,
        gains: AdaptiveGains,
        bounds: EstimateBounds,
        gravity_mps2: float,
        adapt: bool,
    ):
        self.gains, self.bounds, self.gravity_mps2 = gains, bounds, gravity_mps2
        self.adapt = adapt
        self.p_y_m = p_y = initial.p1_B_m[0]
        if not p_y > 0:
            raise ValueError("the adaptive law needs p1_y > 0 (contact 1 on the +y side)")
        self._m = min(max(initial.mass_kg, bounds.mass_kg[0]), bounds.mass_kg[1])
        self._b1 = min(max(initial.inertia_kgm2 / p_y, bounds.beta1_kgm[0]), bounds.beta1_kgm[1])
        self._b2 = min(max(initial.p1_B_m[1] / p_y, bounds.beta2[0]), bounds.beta2[1])
        self.estimates = self._physical()

    def _physical(self) -> Estimates:
        p_y = self.p_y_m
        p_z = self._b2 * p_y
        return Estimates(self._m, self._b1 * p_y, (p_y, p_z), (-p_y, p_z))

    @property
    def parameters(self) -> tuple[float, float, float]:
        """The law's own state (m kg, beta1 kg m, beta2), exactly as it computes with."""
        return self._m, self._b1, self._b2

    def nominal_request(self, ay_mps2: float, az_mps2: float, theta_rad: float, alpha_radps2: float):
        """v on the reference alone (no feedback): the vehicle layer's nominal path."""
        v1, v2 = world_to_body_yz(theta_rad, self._m * ay_mps2, self._m * (az_mps2 + self.gravity_mps2))
        return v1, v2, self._b1 * alpha_radps2 + self._b2 * v1

    def request(self, state: BoxState, ref: Reference, dt_s: float) -> tuple[np.ndarray, Estimates]:
        g, est = self.gains, self.estimates
        m, b1, b2 = self._m, self._b1, self._b2
        s, phi = sliding_terms(state, ref, g.lam_radps, self.gravity_mps2)
        F_W = (m * phi[0] - g.k_d_Nspm * s[0], m * phi[1] - g.k_d_Nspm * s[1])
        v1, v2 = world_to_body_yz(state.theta_rad, *F_W)
        e_th = state.theta_rad - ref.theta_rad
        edot_th = state.omega_radps - ref.omega_radps
        s_th = edot_th + g.lam_theta_radps * e_th
        alpha_r = ref.alpha_radps2 - g.lam_theta_radps * edot_th
        v3 = b1 * alpha_r + b2 * v1 - g.k3 * s_th
        if self.adapt and dt_s > 0.0:
            b = self.bounds
            # s . phi through numpy's dot, as it was written first: BLAS may fuse the multiply-add,
            # and the estimates (hence every logged run) are kept bit for bit.
            s_phi = float(np.dot(np.array(s), np.array(phi)))
            self._m = project(m, -g.gamma_mass * s_phi, dt_s, b.mass_kg)
            self._b1 = project(b1, -g.gamma_beta1 * s_th * alpha_r, dt_s, b.beta1_kgm)
            self._b2 = project(b2, -g.gamma_beta2 * s_th * v1, dt_s, b.beta2)
            self.estimates = self._physical()
        return np.array([v1, v2, v3]), est
