"""Turn an experiment config into core objects and run it on the box-level plant."""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from gcs.config import ExperimentConfig, RunConfig
from gcs.control.adaptive import AdaptiveGains, EstimateBounds, SlotineLiAdaptive, estimates_from_model
from gcs.control.allocation import AllocationSettings, PseudoInverseAllocator
from gcs.control.allocation_exact import ExactAllocator
from gcs.control.allocation_osqp import OsqpAllocator
from gcs.control.box_controller import BoxController
from gcs.control.geometry import ADAPTIVE_MAP, wrench_matrix
from gcs.control.wrench import PDGains, WrenchPD
from gcs import trajectory as traj
from gcs.metrics import run_metrics
from gcs.types import Cone
from sim_backend.box_plant import BoxTruth
from sim_backend.box_sim import RunLog, SimSettings, run_box
from sim_backend.events import Event, InertiaStep, MassStep

r = math.radians


def cones_of(cfg: ExperimentConfig) -> tuple[Cone, Cone]:
    c1, c2 = cfg.cones.cable1_deg, cfg.cones.cable2_deg
    return Cone(r(c1[0]), r(c1[1])), Cone(r(c2[0]), r(c2[1]))


def trajectory_of(cfg: ExperimentConfig) -> traj.Trajectory:
    t = cfg.trajectory
    if t.kind == "circle":
        return traj.Circle(
            t.center_m[0], t.center_m[1], t.radius_m, t.omega_radps, r(t.phase_deg),
            r(t.theta_deg), r(t.theta_amplitude_deg), t.theta_omega_radps,
        )
    if t.kind == "setpoint":
        return traj.SetPoint(t.pose[0], t.pose[1], r(t.pose[2]))
    if t.kind == "figure_eight":
        return traj.FigureEight(t.center_m[0], t.center_m[1], t.half_width_m, t.half_height_m, t.omega_radps, r(t.theta_deg))
    return traj.MinimumJerk(
        (t.start[0], t.start[1], r(t.start[2])), (t.end[0], t.end[1], r(t.end[2])), t.t0_s, t.duration_s
    )


def events_of(cfg: ExperimentConfig) -> tuple[Event, ...]:
    out = []
    for e in cfg.events:
        out.append(MassStep(e.t_s, e.mass_kg) if e.kind == "mass_step" else InertiaStep(e.t_s, e.inertia_kgm2))
    return tuple(out)


def allocation_settings(cfg: ExperimentConfig) -> AllocationSettings:
    a = cfg.allocation
    return AllocationSettings(a.rho, a.mu, a.tension_max_N, a.residual_tol, a.eps, a.max_iter)


def build_controller(cfg: ExperimentConfig, run: RunConfig) -> BoxController:
    """The controller for one run, built only from what the controller may know (cfg.model)."""
    model, g = cfg.model, cfg.box.gravity_mps2
    if run.law == "pd":
        p = cfg.pd
        law = WrenchPD(
            model.mass_kg, model.inertia_kgm2,
            PDGains(p.kp_Npm, p.kv_Nspm, p.k_theta_Nmprad, p.k_omega_Nmsprad), run.feedforward, g,
        )
        A = wrench_matrix(np.array(model.p1_B_m), np.array(model.p2_B_m))
    else:
        a = cfg.adaptive
        law = SlotineLiAdaptive(
            estimates_from_model(model.mass_kg, model.inertia_kgm2, model.p1_B_m),
            AdaptiveGains(a.lam_radps, a.k_d_Nspm, a.lam_theta_radps, a.k3, *a.gamma),
            EstimateBounds(a.mass_bounds_kg, a.beta1_bounds_kgm, a.beta2_bounds),
            g,
            adapt=run.adapt,
        )
        A = ADAPTIVE_MAP
    cones, settings = cones_of(cfg), allocation_settings(cfg)
    allocator = {
        "pinv": lambda: PseudoInverseAllocator(A),
        "qp": lambda: OsqpAllocator(A, cones, settings),
        "exact": lambda: ExactAllocator(A, cones, settings),
    }[run.allocator]()
    return BoxController(law, allocator)


def run_experiment(
    cfg: ExperimentConfig, on_progress: Callable[[str, float], None] | None = None
) -> list[tuple[RunLog, dict]]:
    """Run every configured run on the box plant; returns (log, metrics) per run."""
    b = cfg.box
    truth = BoxTruth(b.mass_kg, b.inertia_kgm2, tuple(b.p1_B_m), tuple(b.p2_B_m), b.gravity_mps2)
    y0, z0, th0 = cfg.sim.initial_pose
    initial = (y0, z0, r(th0), 0.0, 0.0, 0.0)
    settings = SimSettings(cfg.sim.duration_s, cfg.sim.physics_rate_hz, cfg.sim.control_rate_hz)
    events = events_of(cfg)
    mass_steps = [e.t_s for e in events if isinstance(e, MassStep)]
    results = []
    for run in cfg.runs:
        progress = (lambda f, n=run.name: on_progress(n, f)) if on_progress else None
        log = run_box(
            run.name, truth, cones_of(cfg), build_controller(cfg, run), trajectory_of(cfg),
            initial, settings, events, progress,
        )
        slips = sum(1 for _, text in log.events if "left its cone" in text)
        metrics = run_metrics(
            log.columns, tuple(cfg.sim.metrics_window_s), slips, mass_steps[0] if mass_steps else None
        )
        results.append((log, metrics))
    return results
