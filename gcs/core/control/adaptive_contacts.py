"""Slotine-Li adaptive box controller with both contacts adapted independently (docs/control.md).

Adapts m, J and p_1, p_2 in {B}, each projected onto a box. The request w = [F_B, tau_d] is
allocated through the wrench map D(p1hat, p2hat) (``geometry.wrench_matrix``), which moves with the
contact estimates: the allocator takes ``matrix`` before each solve (``BoxController``).

    e = r - r_d, s = edot + lam e, a_r = rdd_d - lam edot, phi = a_r + g e_z
    F_W = mhat phi - K_D s, F_B = R^T F_W,                  mhat_dot = Proj(-gam_m s . phi)
    s_th = edot_th + lam_th e_th, alpha_r = thdd_d - lam_th edot_th
    tau_d = Jhat alpha_r - k3 s_th,                         Jhat_dot = Proj(-gam_J s_th alpha_r)
    ahat = [-p1z, p1y, -p2z, p2y] (hat),                    ahat_dot = Proj(+gam_p s_th T)

with T the tensions allocated this tick (``learn``): the true torque is a(p)^T T and the allocation
makes ahat^T T = tau_d, so J s_th_dot = Jt alpha_r - k3 s_th - at^T T and the Lyapunov function
1/2 J s_th^2 + Jt^2 / (2 gam_J) + |at|^2 / (2 gam_p) decreases as -k3 s_th^2. Forward Euler over the
controller period; ``adapt=False`` freezes the estimates.

When the vehicle layer also places each cable at its contact estimate (``placement_lengths_m`` set,
the full plant), cable i's update is scaled by kappa_i = 1 + (p_i . u_i) / L_i (u_i its direction,
L_i its length): moving the estimate moves the vehicle and turns the cable about the true contact,
which changes the torque by kappa_i times what the allocation alone would (docs/control.md). For
bottom contacts kappa_i < 0: without it the update feeds the tilt.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gcs.core.control.adaptive import project, sliding_terms
from gcs.core.control.geometry import wrench_matrix
from gcs.core.frames import world_to_body_yz
from gcs.core.types import BoxState, Estimates, Reference, Tensions

Interval = tuple[float, float]


@dataclass(frozen=True)
class ContactGains:
    lam_radps: float
    k_d_Nspm: float
    lam_theta_radps: float
    k3: float  # N m s / rad
    gamma_mass: float
    gamma_inertia: float
    gamma_contacts: float  # m / (N rad) per second: contact rate per unit s_th T


@dataclass(frozen=True)
class ContactBounds:
    """Projection box of each estimate; contact boxes as ((y_lo, y_hi), (z_lo, z_hi)) in {B}, m."""

    mass_kg: Interval
    inertia_kgm2: Interval
    p1_B_m: tuple[Interval, Interval]
    p2_B_m: tuple[Interval, Interval]

    def __post_init__(self):
        named = {
            "mass_kg": self.mass_kg,
            "inertia_kgm2": self.inertia_kgm2,
            "p1_y": self.p1_B_m[0],
            "p1_z": self.p1_B_m[1],
            "p2_y": self.p2_B_m[0],
            "p2_z": self.p2_B_m[1],
        }
        for name, (lo, hi) in named.items():
            if not lo < hi:
                raise ValueError(f"estimate bound {name} must have lower < upper")
        if not self.p1_B_m[0][0] > self.p2_B_m[0][1]:
            raise ValueError("contact bounds must keep p1_y > p2_y (else D may lose rank)")

    @classmethod
    def around(
        cls, model: Estimates, mass_kg: Interval, inertia_kgm2: Interval, half_width_m: float
    ) -> "ContactBounds":
        """Boxes of +-``half_width_m`` per coordinate around the model's contacts."""
        h = half_width_m
        box = lambda p: ((p[0] - h, p[0] + h), (p[1] - h, p[1] + h))  # noqa: E731
        return cls(mass_kg, inertia_kgm2, box(model.p1_B_m), box(model.p2_B_m))


def _clamp(value: float, bounds: Interval) -> float:
    return min(max(value, bounds[0]), bounds[1])


class IndependentContactsAdaptive:
    """Stateful adaptive law: ``request`` returns w = [F_B, tau_d] for ``matrix``, ``learn`` takes the
    tensions allocated for it and moves J and the contacts (the mass moves in ``request``)."""

    varying_matrix = True

    def __init__(
        self, initial: Estimates, gains: ContactGains, bounds: ContactBounds, gravity_mps2: float, adapt: bool
    ):
        self.gains, self.bounds, self.gravity_mps2 = gains, bounds, gravity_mps2
        self.adapt = adapt
        b = bounds
        self._m = _clamp(initial.mass_kg, b.mass_kg)
        self._J = _clamp(initial.inertia_kgm2, b.inertia_kgm2)
        self._p = [
            _clamp(initial.p1_B_m[0], b.p1_B_m[0]),
            _clamp(initial.p1_B_m[1], b.p1_B_m[1]),
            _clamp(initial.p2_B_m[0], b.p2_B_m[0]),
            _clamp(initial.p2_B_m[1], b.p2_B_m[1]),
        ]
        self._boxes = (b.p1_B_m[0], b.p1_B_m[1], b.p2_B_m[0], b.p2_B_m[1])
        self._pending: tuple[float, float] | None = None  # (s_th, dt_s) of the last request, for learn
        # Set when the vehicle layer places each cable at the contact estimate (gcs.build.build_layer):
        # each cable's planar length from its contact to its vehicles, m.
        self.placement_lengths_m: tuple[float, float] | None = None
        self._refresh()

    def _refresh(self) -> None:
        p1y, p1z, p2y, p2z = self._p
        self.estimates = Estimates(self._m, self._J, (p1y, p1z), (p2y, p2z))
        self.matrix = wrench_matrix((p1y, p1z), (p2y, p2z))

    def set_contacts(self, contacts_B_m) -> None:
        """Move the contact estimates to ``contacts_B_m`` ((y, z) twice, {B}, m), projected onto their
        boxes: another estimator's correction (the vehicle layer's, along each cable)."""
        (p1y, p1z), (p2y, p2z) = contacts_B_m
        self._p = [_clamp(float(v), box) for v, box in zip((p1y, p1z, p2y, p2z), self._boxes)]
        self._refresh()

    def nominal_request(self, ay_mps2: float, az_mps2: float, theta_rad: float, alpha_radps2: float):
        """w on the reference alone (no feedback): the vehicle layer's nominal path, for ``matrix``."""
        f_B = world_to_body_yz(theta_rad, self._m * ay_mps2, self._m * (az_mps2 + self.gravity_mps2))
        return (*f_B, self._J * alpha_radps2)

    def request(self, state: BoxState, ref: Reference, dt_s: float) -> tuple[np.ndarray, Estimates]:
        g, est, m = self.gains, self.estimates, self._m
        s, phi = sliding_terms(state, ref, g.lam_radps, self.gravity_mps2)
        f_B = world_to_body_yz(state.theta_rad, m * phi[0] - g.k_d_Nspm * s[0], m * phi[1] - g.k_d_Nspm * s[1])
        edot_th = state.omega_radps - ref.omega_radps
        s_th = edot_th + g.lam_theta_radps * (state.theta_rad - ref.theta_rad)
        alpha_r = ref.alpha_radps2 - g.lam_theta_radps * edot_th
        tau = self._J * alpha_r - g.k3 * s_th
        self._pending = None
        if self.adapt and dt_s > 0.0:
            self._m = project(m, -g.gamma_mass * (s[0] * phi[0] + s[1] * phi[1]), dt_s, self.bounds.mass_kg)
            self._J = project(self._J, -g.gamma_inertia * s_th * alpha_r, dt_s, self.bounds.inertia_kgm2)
            self._pending = (s_th, dt_s)
            self.estimates = Estimates(self._m, self._J, est.p1_B_m, est.p2_B_m)
        return np.array([f_B[0], f_B[1], tau]), est

    def _placement_factor(self, i: int, ty: float, tz: float) -> float:
        """kappa_i = 1 + (p_i . u_i) / L_i: how a contact estimate's error turns the box when the
        layer also places cable i at it (docs/control.md); 1 when the tensions act as allocated."""
        mag = math.hypot(ty, tz)
        if mag <= 1e-9 or self.placement_lengths_m is None:
            return 1.0
        py, pz = self._p[2 * i], self._p[2 * i + 1]
        return 1.0 + (py * ty + pz * tz) / (mag * self.placement_lengths_m[i])

    def learn(self, tensions: Tensions) -> None:
        """Move the contacts with the tensions allocated for the last request (a no-op if frozen)."""
        if self._pending is None:
            return
        s_th, dt_s = self._pending
        self._pending = None
        T1y, T1z, T2y, T2z = tensions.T_B_N.ravel().tolist()
        k = self.gains.gamma_contacts * s_th
        k1 = k2 = k
        if self.placement_lengths_m is not None:
            k1 *= self._placement_factor(0, T1y, T1z)
            k2 *= self._placement_factor(1, T2y, T2z)
        # ahat = [-p1z, p1y, -p2z, p2y]: ahat_dot = k T, so p1y_dot = k T1z, p1z_dot = -k T1y, ...
        rates = (k1 * T1z, -k1 * T1y, k2 * T2z, -k2 * T2y)
        self._p = [project(p, r, dt_s, box) for p, r, box in zip(self._p, rates, self._boxes)]
        self._refresh()
