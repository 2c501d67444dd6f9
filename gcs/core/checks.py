"""Checks of the planned mission before take-off (pure): each problem is one line; none means go.

The plan is sampled from the start of the take-up of slack to the landing:
- every planned box and vehicle position inside the geofence;
- the box reference never below its rest height before set-down (a plan must not fly it into
  the ground);
- thrust margin: each vehicle's force at its planned acceleration, carrying half its robot's
  nominal pull on the model of the box (the configured model, or the adaptive law's estimates),
  within ``thrust_max_norm``.

The thrust margin also gives ``MassCapacity``: the heaviest box the rest of the plan can carry.
The nominal pull is linear in the box mass (the allocation is positively homogeneous in its
request, and the request scales with the mass; a rotational feedforward scales with the
inertia estimate instead, which the capacity holds at its planning value), so each vehicle's force
is ``A + m B`` and the largest admissible mass solves ``|A + m B| = thrust_max_norm * F_max``.
In flight the mission step compares the adaptive mass estimate with it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from gcs.core.control.vehicles import ROBOT_OF_VEHICLE, CatenaryLayer
from gcs.core.failsafes import Limits, outside_fence
from gcs.core.mission import MissionPlan, Phase

BELOW_REST_TOLERANCE_M = 1e-6  # round-off: the plan starts and ends exactly at rest height
SAMPLE_S = 0.05


def box_mass_model_kg(controller) -> float:
    """The box mass the GCS plans with: the adaptive estimate, or the PD law's model."""
    law = controller.law
    est = getattr(law, "estimates", None)
    return float(est.mass_kg if est is not None else law.mass_kg)


def _largest_mass_kg(a: tuple[float, float], b: tuple[float, float], limit_N: float) -> float:
    """The largest m >= 0 with |a + m b| <= limit (inf if every m is; 0 if none is)."""
    bb, ab, aa = b[0] ** 2 + b[1] ** 2, a[0] * b[0] + a[1] * b[1], a[0] ** 2 + a[1] ** 2 - limit_N**2
    if aa > 0.0:
        return 0.0
    if bb == 0.0:
        return math.inf
    return (-ab + math.sqrt(max(ab * ab - bb * aa, 0.0))) / bb


@dataclass(frozen=True)
class MassCapacity:
    """The heaviest box (kg) the plan can still carry from each instant on within the thrust limit."""

    t0_s: float
    dt_s: float
    from_sample_kg: tuple[float, ...]  # the minimum over this and every later sample

    def at(self, t_s: float) -> float:
        k = min(max(int((t_s - self.t0_s) / self.dt_s), 0), len(self.from_sample_kg) - 1)
        return self.from_sample_kg[k]


def plan_checks(
    plan: MissionPlan, layer: CatenaryLayer, limits: Limits, model_mass_kg: float, dt_s: float = SAMPLE_S
) -> tuple[list[str], MassCapacity]:
    """The first problem of each kind along the plan (times relative to its start), and its mass capacity."""
    found: dict[str, str] = {}
    t0, rest_z = plan.t_start_s, plan.reference.at(plan.t_start_s).p_W_m[1]
    set_down, end = plan.starts[Phase.SET_DOWN], plan.starts[Phase.LAND]
    g, m0 = layer.g, max(model_mass_kg, 1e-9)
    capacity = []
    for k in range(int((end - t0) / dt_s) + 1):
        t = t0 + k * dt_s
        ref = plan.reference.at(t)
        refs = layer.references(plan.reference, t)
        step = plan.step(t, box_lifted=True)
        points = [("box", ref.p_W_m)] + [(f"vehicle {j + 1}", p) for j, p in enumerate(refs.p_W_m)]
        for who, p in points:
            if "fence" not in found and outside_fence(p, limits):
                found["fence"] = (
                    f"the planned {who} path leaves the geofence at ({p[0]:.2f}, {p[1]:.2f}) m, "
                    f"t = {t - t0:.1f} s ({step.phase.value})"
                )
        if "ground" not in found and t < set_down and ref.p_W_m[1] < rest_z - BELOW_REST_TOLERANCE_M:
            found["ground"] = (
                f"the planned box path dips to z = {ref.p_W_m[1]:.2f} m, below its rest height "
                f"{rest_z:.2f} m, at t = {t - t0:.1f} s ({step.phase.value})"
            )
        layer.nominal_allocator.reset()
        T = layer.nominal_allocator.tensions(layer.nominal_request(plan.reference.floats(t)))
        c, s = math.cos(ref.theta_rad), math.sin(ref.theta_rad)
        heaviest = math.inf
        for j, (a, thrust) in enumerate(zip(refs.a_W_mps2, layer.thrust)):
            i = ROBOT_OF_VEHICLE[j]
            ty, tz = step.tension_scale * T[2 * i], step.tension_scale * T[2 * i + 1]
            own = (thrust.mass_kg * a[0], thrust.mass_kg * (a[1] + g))  # the vehicle's own weight and acceleration
            per_kg = (0.5 * (c * ty - s * tz) / m0, 0.5 * (s * ty + c * tz) / m0)  # half its robot's pull, per box kg
            heaviest = min(heaviest, _largest_mass_kg(own, per_kg, limits.thrust_max_norm * thrust.max_force_N))
            need = math.hypot(own[0] + m0 * per_kg[0], own[1] + m0 * per_kg[1]) / thrust.max_force_N
            if "thrust" not in found and not need <= limits.thrust_max_norm:
                found["thrust"] = (
                    f"thrust margin: vehicle {j + 1} needs {need:.2f} of its thrust at t = "
                    f"{t - t0:.1f} s ({step.phase.value}), over the {limits.thrust_max_norm:g} limit "
                    f"(box model mass {model_mass_kg:.2f} kg)"
                )
        capacity.append(heaviest)
    for k in range(len(capacity) - 2, -1, -1):
        capacity[k] = min(capacity[k], capacity[k + 1])
    problems = [found[k] for k in ("fence", "ground", "thrust") if k in found]
    return problems, MassCapacity(t0, dt_s, tuple(capacity))
