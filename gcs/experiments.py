"""Turn an experiment config into core objects and run it: the box-level plant, the full plant, and the
emulator's starting states."""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np

from gcs.config import CablesConfig, ExperimentConfig, GcsConfig, PlantConfig, RunConfig, VehicleConfig
from gcs.core.control.adaptive import AdaptiveGains, EstimateBounds, SlotineLiAdaptive, estimates_from_model
from gcs.core.control.allocation import AllocationSettings, PseudoInverseAllocator
from gcs.core.control.allocation_exact import ExactAllocator
from gcs.core.control.allocation_osqp import OsqpAllocator
from gcs.core.control.box_controller import BoxController
from gcs.core.control.geometry import ADAPTIVE_MAP, wrench_matrix
from gcs.core.control.vehicles import CatenaryLayer, LayerGains, LayerGeometry
from gcs.core.control.wrench import PDGains, WrenchPD
from gcs.core.frames import world_to_body_yz
from gcs.core import trajectory as traj
from gcs.core.metrics import full_metrics, run_metrics
from gcs.core.thrust import ThrustModel
from gcs.core.types import Cone
from sim_backend.box_plant import BoxTruth
from sim_backend.box_sim import RunLog, SimSettings, run_box
from sim_backend.events import Event, InertiaStep, MassStep
from sim_backend.full_sim import FullSimSettings, PlantEvent, run_full
from sim_backend.plant import CableParams, ContactParams, Plant, PlantParams, PlantState, VehicleParams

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


# --- Full plant ----------------------------------------------------------------------------------


def plant_params_of(cfg: ExperimentConfig) -> PlantParams:
    b, pl, vc, cb = cfg.box, cfg.plant or PlantConfig(), cfg.vehicle or VehicleConfig(), cfg.cables or CablesConfig()
    vehicle = VehicleParams(
        vc.mass_kg, vc.inertia_kgm2, vc.thr_hover, vc.motor_tau_s, vc.torque_max_Nm, vc.mc_roll_p,
        r(vc.rate_max_deg_s), vc.rate_bandwidth_radps, vc.rate_integral_per_s2, vc.onboard_rate_hz,
    )
    return PlantParams(
        b.mass_kg, b.inertia_kgm2, pl.box_height_m, pl.box_depth_m,
        (ContactParams(tuple(b.p1_B_m), tuple(pl.edge1_cone_deg)), ContactParams(tuple(b.p2_B_m), tuple(pl.edge2_cone_deg))),
        tuple(CableParams(cb.length_m, cb.stiffness_Npm, cb.damping_Nspm, dx) for dx in cb.x_offset_m),
        (vehicle,) * 4,
        pl.friction_angle_deg, b.gravity_mps2, pl.ground_z_m, ground_friction=pl.ground_friction,
    )


def build_layer(cfg: ExperimentConfig, run: RunConfig, controller: BoxController, params: PlantParams) -> CatenaryLayer:
    """The quadrotor layer, with the controller's model (or its live estimates) for the nominal path.

    The nominal path uses the run's own kind of allocation (memoryless), so a pseudo-inverse run
    also places its vehicles where the pseudo-inverse points the cables.
    """
    model, g = cfg.model, cfg.box.gravity_mps2
    gc = cfg.gcs or GcsConfig()
    law = controller.law
    if isinstance(law, SlotineLiAdaptive):
        A = ADAPTIVE_MAP

        def nominal(ref):  # ref: the reference's floats (gcs.core.trajectory.REFERENCE_FLOATS)
            est = law.estimates
            _, _, _, _, ay, az, theta, _, alpha = ref
            v1, v2 = world_to_body_yz(theta, est.mass_kg * ay, est.mass_kg * (az + g))
            return v1, v2, est.beta1_kgm * alpha + est.beta2 * v1
    else:
        A = wrench_matrix(np.array(model.p1_B_m), np.array(model.p2_B_m))

        def nominal(ref):
            _, _, _, _, ay, az, theta, _, alpha = ref
            f_B = world_to_body_yz(theta, model.mass_kg * ay, model.mass_kg * (az + g))
            return (*f_B, model.inertia_kgm2 * alpha)

    nominal_settings = dataclasses.replace(allocation_settings(cfg), mu=0.0)
    nominal_allocator = (
        PseudoInverseAllocator(A) if run.allocator == "pinv" else ExactAllocator(A, cones_of(cfg), nominal_settings)
    )
    geometry = LayerGeometry(
        (params.free_length_m(0), params.free_length_m(1)),
        (params.cables[0].x_offset_m, params.cables[1].x_offset_m),
        (params.cables[0].stiffness_Npm, params.cables[1].stiffness_Npm),
        (tuple(model.p1_B_m), tuple(model.p2_B_m)),
    )
    thrust = [ThrustModel(v.mass_kg, v.thr_hover, g) for v in params.vehicles]
    gains = LayerGains(gc.kp_per_s2, gc.kv_per_s, r(gc.tilt_max_deg), gc.contact_gain_per_s)
    return CatenaryLayer(thrust, geometry, nominal, nominal_allocator, gains, g)


def initial_plant_state(cfg: ExperimentConfig, params: PlantParams, layer: CatenaryLayer, traj) -> PlantState:
    """The box at the reference's start, moving with it, hanging on taut cables at nominal tension."""
    ref = traj.at(0.0)
    refs = layer.references(traj, 0.0)
    layer.nominal_allocator.reset()
    T = layer.nominal_allocator.allocate(layer.nominal_request(traj.floats(0.0))).tensions.T_B_N
    c, s = math.cos(ref.theta_rad), math.sin(ref.theta_rad)
    g = cfg.box.gravity_mps2
    vehicles = []
    for j in range(4):
        i = j % 2
        pull_W = np.array([c * T[i, 0] - s * T[i, 1], s * T[i, 0] + c * T[i, 1]])
        eta = pull_W / np.linalg.norm(pull_W)
        py, pz = params.contacts[i].p_B_m  # the true contact
        cable = params.cables[i]
        seg = 0.5 * (cable.length_m - params.box_depth_m) + 0.25 * np.linalg.norm(pull_W) / cable.stiffness_Npm
        planar = math.sqrt(seg * seg - cable.x_offset_m**2)
        pos = ref.p_W_m + np.array([c * py - s * pz, s * py + c * pz]) + planar * eta
        vp = params.vehicles[j]
        F = vp.mass_kg * (refs.a_W_mps2[j] + np.array([0.0, g])) + 0.5 * pull_W
        phi = math.atan2(-F[0], F[1])
        vel = refs.v_W_mps[j]
        vehicles.append([pos[0], pos[1], phi, vel[0], vel[1], 0.0, float(np.linalg.norm(F)), 0.0])
    box = [ref.p_W_m[0], ref.p_W_m[1], ref.theta_rad, ref.v_W_mps[0], ref.v_W_mps[1], ref.omega_radps]
    return PlantState(0.0, box, vehicles)


def full_events(cfg: ExperimentConfig) -> tuple[PlantEvent, ...]:
    out = []
    for e in cfg.events:
        if e.kind == "mass_step":
            out.append(PlantEvent(e.t_s, lambda p, m=e.mass_kg: p.set_mass(m)))
        else:
            raise ValueError(f"event {e.kind} is not supported by the full plant")
    return tuple(out)


def run_full_experiment(
    cfg: ExperimentConfig,
    on_progress: Callable[[str, float], None] | None = None,
    params: PlantParams | None = None,
    gcs: GcsConfig | None = None,
    duration_s: float | None = None,
) -> list[tuple[RunLog, dict]]:
    """Every configured run on the full plant (``params``/``gcs`` override the config's)."""
    params = params or plant_params_of(cfg)
    gc = gcs or cfg.gcs or GcsConfig()
    if gcs is not None:
        cfg = cfg.model_copy(update={"gcs": gcs})
    settings = FullSimSettings(duration_s or cfg.sim.duration_s, cfg.sim.physics_rate_hz, gc.control_rate_hz, gc.delay_s)
    mass_steps = [e.t_s for e in cfg.events if e.kind == "mass_step"]
    results = []
    for run in cfg.runs:
        controller = build_controller(cfg, run)
        layer = build_layer(cfg, run, controller, params)
        traj = trajectory_of(cfg)
        plant = Plant(params, initial_plant_state(cfg, params, layer, traj), 1.0 / cfg.sim.physics_rate_hz)
        progress = (lambda f, n=run.name: on_progress(n, f)) if on_progress else None
        log = run_full(run.name, plant, controller, layer, traj, cones_of(cfg), settings, full_events(cfg), progress)
        slips = sum(1 for _, text in log.events if "slipped" in text)
        metrics = run_metrics(log.columns, tuple(cfg.sim.metrics_window_s), slips, mass_steps[0] if mass_steps else None)
        metrics.update(full_metrics(log.columns))
        results.append((log, metrics))
    return results


def ground_plant_state(params: PlantParams) -> PlantState:
    """The box resting on the ground, each robot's two vehicles landed beside its edge, cables slack."""
    (p1y, p1z), (p2y, _) = params.contacts[0].p_B_m, params.contacts[1].p_B_m
    ground = params.ground_z_m
    vehicles = []
    for j in range(4):
        contact_y = p1y if j % 2 == 0 else p2y
        y = contact_y - math.copysign(0.35, contact_y)  # inside the edge, slack: 0.35 m < free length
        vehicles.append([y, ground + params.vehicles[j].gear_height_m, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    return PlantState(0.0, [0.0, ground - p1z, 0.0, 0.0, 0.0, 0.0], vehicles)
