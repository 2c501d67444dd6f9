"""From a validated config to the core's objects: the one place that maps TOML sections onto them.

Everything is passed by keyword, and the defaults live in gcs.config alone. Imports only gcs.core and
gcs.config, so that flying real vehicles never loads the simulator (sim_backend, numba).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from gcs.config import (
    AdaptiveConfig,
    AllocationConfig,
    CablesConfig,
    ExperimentConfig,
    GcsConfig,
    PDConfig,
    PlantConfig,
    RunConfig,
    VehicleConfig,
)
from gcs.core import trajectory as traj
from gcs.core.control.adaptive import AdaptiveGains, EstimateBounds, SlotineLiAdaptive, estimates_from_model
from gcs.core.control.adaptive_contacts import ContactBounds, ContactGains, IndependentContactsAdaptive
from gcs.core.control.allocation import AllocationSettings, PseudoInverseAllocator
from gcs.core.control.allocation_exact import ExactAllocator
from gcs.core.control.allocation_osqp import OsqpAllocator
from gcs.core.control.box_controller import BoxController
from gcs.core.control.geometry import wrench_matrix
from gcs.core.control.lead import LoopTiming
from gcs.core.control.vehicles import CatenaryLayer, LayerGains, LayerGeometry, planar_free_length_m
from gcs.core.control.wrench import PDGains, WrenchPD
from gcs.core.failsafes import Limits, Thresholds
from gcs.core.frames import world_to_body_yz
from gcs.core.mission import MissionTiming
from gcs.core.mission_io import MissionSettings
from gcs.core.mission_step import MissionCore
from gcs.core.thrust import ThrustModel
from gcs.core.types import Cone, Estimates
from gcs.core.verdict import VerdictSettings

r = math.radians


def cones_of(cfg: ExperimentConfig) -> tuple[Cone, Cone]:
    c1, c2 = cfg.cones.cable1_deg, cfg.cones.cable2_deg
    return Cone(min_rad=r(c1[0]), max_rad=r(c1[1])), Cone(min_rad=r(c2[0]), max_rad=r(c2[1]))


def trajectory_of(cfg: ExperimentConfig) -> traj.Trajectory:
    t = cfg.trajectory
    if t.kind == "circle":
        return traj.Circle(
            center_y_m=t.center_m[0],
            center_z_m=t.center_m[1],
            radius_m=t.radius_m,
            omega_radps=t.omega_radps,
            phase_rad=r(t.phase_deg),
            theta0_rad=r(t.theta_deg),
            theta_amplitude_rad=r(t.theta_amplitude_deg),
            theta_omega_radps=t.theta_omega_radps,
        )
    if t.kind == "setpoint":
        return traj.SetPoint(y_m=t.pose[0], z_m=t.pose[1], theta_rad=r(t.pose[2]))
    if t.kind == "figure_eight":
        return traj.FigureEight(
            center_y_m=t.center_m[0],
            center_z_m=t.center_m[1],
            half_width_m=t.half_width_m,
            half_height_m=t.half_height_m,
            omega_radps=t.omega_radps,
            theta_rad=r(t.theta_deg),
        )
    if t.kind == "waypoints":
        points = tuple((y, z, r(th)) for y, z, th in t.points)
        times = (
            tuple(t.times_s)
            if t.times_s is not None
            else traj.waypoint_times(points, t.speed_mps, r(t.angular_speed_degps), t.loop, t.minimize)
        )
        return traj.Waypoints(points=points, times_s=times, loop=t.loop, minimize=t.minimize)
    return traj.MinimumJerk(
        start=(t.start[0], t.start[1], r(t.start[2])),
        end=(t.end[0], t.end[1], r(t.end[2])),
        t0_s=t.t0_s,
        duration_s=t.duration_s,
    )


def allocation_settings_of(a: AllocationConfig) -> AllocationSettings:
    return AllocationSettings(
        rho=a.rho, mu=a.mu, tension_max_N=a.tension_max_N, residual_tol=a.residual_tol, eps=a.eps, max_iter=a.max_iter
    )


def allocation_settings(cfg: ExperimentConfig) -> AllocationSettings:
    return allocation_settings_of(cfg.allocation)


def pd_gains_of(p: PDConfig) -> PDGains:
    return PDGains(
        kp_Npm=p.kp_Npm, kv_Nspm=p.kv_Nspm, k_theta_Nmprad=p.k_theta_Nmprad, k_omega_Nmsprad=p.k_omega_Nmsprad
    )


def adaptive_gains_of(a: AdaptiveConfig) -> AdaptiveGains:
    gamma_mass, gamma_beta1, gamma_beta2 = a.gamma
    return AdaptiveGains(
        lam_radps=a.lam_radps,
        k_d_Nspm=a.k_d_Nspm,
        lam_theta_radps=a.lam_theta_radps,
        k3=a.k3,
        gamma_mass=gamma_mass,
        gamma_beta1=gamma_beta1,
        gamma_beta2=gamma_beta2,
    )


def estimate_bounds_of(a: AdaptiveConfig) -> EstimateBounds:
    return EstimateBounds(mass_kg=a.mass_bounds_kg, beta1_kgm=a.beta1_bounds_kgm, beta2=a.beta2_bounds)


def contact_gains_of(a: AdaptiveConfig) -> ContactGains:
    return ContactGains(
        lam_radps=a.lam_radps,
        k_d_Nspm=a.k_d_Nspm,
        lam_theta_radps=a.lam_theta_radps,
        k3=a.k3,
        gamma_mass=a.gamma[0],
        gamma_inertia=a.gamma_inertia,
        gamma_contacts=a.gamma_contacts,
    )


def contact_bounds_of(a: AdaptiveConfig, model: Estimates) -> ContactBounds:
    return ContactBounds.around(
        model, mass_kg=a.mass_bounds_kg, inertia_kgm2=a.inertia_bounds_kgm2, half_width_m=a.contact_bounds_m
    )


def estimate_bounds_columns(cfg: ExperimentConfig) -> dict[str, tuple[float, float]]:
    """The projection bounds of the configured adaptive law by run-log column (for the plots); the
    symmetric law's in physical terms (J = beta1 p_y, p_z = beta2 p_y with the model's p_y) and as
    its own beta1, beta2."""
    a, model = cfg.adaptive, cfg.model
    out = {"mass_hat_kg": tuple(a.mass_bounds_kg)}
    if a.contacts == "symmetric":
        p_y = model.p1_B_m[0]
        out["inertia_hat_kgm2"] = (a.beta1_bounds_kgm[0] * p_y, a.beta1_bounds_kgm[1] * p_y)
        out["p1z_hat_m"] = out["p2z_hat_m"] = (a.beta2_bounds[0] * p_y, a.beta2_bounds[1] * p_y)
        out["beta1_hat_kgm"], out["beta2_hat"] = tuple(a.beta1_bounds_kgm), tuple(a.beta2_bounds)
        return out
    h = a.contact_bounds_m
    out["inertia_hat_kgm2"] = tuple(a.inertia_bounds_kgm2)
    for n, p in (("1", model.p1_B_m), ("2", model.p2_B_m)):
        out[f"p{n}y_hat_m"], out[f"p{n}z_hat_m"] = (p[0] - h, p[0] + h), (p[1] - h, p[1] + h)
    return out


def build_controller(cfg: ExperimentConfig, run: RunConfig) -> BoxController:
    """The controller for one run, built only from what the controller may know (cfg.model)."""
    model, g, a = cfg.model, cfg.box.gravity_mps2, cfg.adaptive
    law: WrenchPD | SlotineLiAdaptive | IndependentContactsAdaptive
    if run.law == "pd":
        law = WrenchPD(
            mass_kg=model.mass_kg,
            inertia_kgm2=model.inertia_kgm2,
            gains=pd_gains_of(cfg.pd),
            feedforward=run.feedforward,
            gravity_mps2=g,
        )
        A = wrench_matrix(np.array(model.p1_B_m), np.array(model.p2_B_m))
    elif a.contacts == "symmetric":
        law = SlotineLiAdaptive(
            initial=estimates_from_model(model.mass_kg, model.inertia_kgm2, model.p1_B_m, model.p2_B_m),
            gains=adaptive_gains_of(a),
            bounds=estimate_bounds_of(a),
            gravity_mps2=g,
            adapt=run.adapt,
        )
        A = law.matrix
    else:
        initial = estimates_from_model(model.mass_kg, model.inertia_kgm2, model.p1_B_m, model.p2_B_m)
        law = IndependentContactsAdaptive(
            initial=initial,
            gains=contact_gains_of(a),
            bounds=contact_bounds_of(a, initial),
            gravity_mps2=g,
            adapt=run.adapt,
        )
        A = law.matrix
    varying = getattr(law, "varying_matrix", False)
    cones, settings = cones_of(cfg), allocation_settings(cfg)
    allocator = {
        "pinv": lambda: PseudoInverseAllocator(A),
        "qp": lambda: OsqpAllocator(A, cones, settings, varying=varying),
        "exact": lambda: ExactAllocator(A, cones, settings),
    }[run.allocator]()
    return BoxController(law, allocator)


def layer_geometry_of(cfg: ExperimentConfig) -> LayerGeometry:
    """What the GCS knows of the cables: [cables], the edge length from [plant], contacts from [model]."""
    cb, pl = cfg.cables or CablesConfig(), cfg.plant or PlantConfig()
    return LayerGeometry(
        free_length_m=tuple(planar_free_length_m(cb.length_m, pl.box_depth_m, dx) for dx in cb.x_offset_m),
        x_offset_m=tuple(cb.x_offset_m),
        stiffness_Npm=(cb.stiffness_Npm, cb.stiffness_Npm),
        contacts_B_m=(tuple(cfg.model.p1_B_m), tuple(cfg.model.p2_B_m)),
    )


def loop_timing_of(cfg: ExperimentConfig) -> LoopTiming:
    """The GCS loop as the vehicles see it: [gcs] delay and rate, [vehicle] mc_roll_p."""
    gc, vc = cfg.gcs or GcsConfig(), cfg.vehicle or VehicleConfig()
    return LoopTiming(delay_s=gc.delay_s, period_s=1.0 / gc.control_rate_hz, attitude_p_per_s=vc.mc_roll_p)


def _nominal_allocator(A, run: RunConfig, cfg: ExperimentConfig, settings: AllocationSettings):
    return PseudoInverseAllocator(A) if run.allocator == "pinv" else ExactAllocator(A, cones_of(cfg), settings)


def build_layer(cfg: ExperimentConfig, run: RunConfig, controller: BoxController) -> CatenaryLayer:
    """The quadrotor layer, with the controller's model (or its live estimates) for the nominal path.

    The nominal path uses the run's own kind of allocation (memoryless), so a pseudo-inverse run
    also places its vehicles where the pseudo-inverse points the cables.
    """
    model, g = cfg.model, cfg.box.gravity_mps2
    gc, vc = cfg.gcs or GcsConfig(), cfg.vehicle or VehicleConfig()
    law = controller.law
    nominal_settings = dataclasses.replace(allocation_settings(cfg), mu=0.0)
    if isinstance(law, (SlotineLiAdaptive, IndependentContactsAdaptive)):
        nominal_allocator = _nominal_allocator(law.matrix, run, cfg, nominal_settings)
        law_nominal, varying = law.nominal_request, law.varying_matrix
        set_matrix = nominal_allocator.set_matrix

        def nominal(ref):  # ref: the reference's floats (gcs.core.trajectory.REFERENCE_FLOATS)
            if varying:
                set_matrix(law.matrix)  # D of the law's current contact estimates (no-op if unchanged)
            return law_nominal(ref[4], ref[5], ref[6], ref[8])
    else:
        nominal_allocator = _nominal_allocator(
            wrench_matrix(np.array(model.p1_B_m), np.array(model.p2_B_m)), run, cfg, nominal_settings
        )

        def nominal(ref):
            _, _, _, _, ay, az, theta, _, alpha = ref
            f_B = world_to_body_yz(theta, model.mass_kg * ay, model.mass_kg * (az + g))
            return (*f_B, model.inertia_kgm2 * alpha)

    # The GCS converts newtons with the vehicles' own mass and MPC_THR_HOVER (all four alike).
    thrust = [ThrustModel(mass_kg=vc.mass_kg, thr_hover=vc.thr_hover, gravity_mps2=g)] * 4
    timing = loop_timing_of(cfg)
    omega = timing.vehicle_loop_omega_radps()
    gains = LayerGains(
        kp_per_s2=gc.kp_per_s2 if gc.kp_per_s2 is not None else omega * omega,
        kv_per_s=gc.kv_per_s if gc.kv_per_s is not None else 2.0 * omega,
        lead_s=gc.lead_s if gc.lead_s is not None else timing.lead_s(),
        tilt_max_rad=r(cfg.limits.tilt_max_deg),
        contact_gain_per_s=gc.contact_gain_per_s,
        # The torque residual needs the wrench request [F_B, tau] of the independent law's nominal path.
        concurrency_gain_per_s=gc.contact_concurrency_gain_per_s
        if isinstance(law, IndependentContactsAdaptive)
        else 0.0,
        contact_rate_max_mps=gc.contact_rate_max_mps,
        north_kp_per_s2=gc.north_kp_per_s2,
        north_kv_per_s=gc.north_kv_per_s,
    )
    contacts_from = None
    geometry = layer_geometry_of(cfg)
    if isinstance(law, IndependentContactsAdaptive) and gc.layer_contacts == "adaptive":
        law.placement_lengths_m = geometry.free_length_m  # the layer moves each cable with its estimate

        def contacts_from():  # the law's estimates place the cables where its D says they pull
            est = law.estimates
            return est.p1_B_m, est.p2_B_m

    return CatenaryLayer(
        thrust=thrust,
        geometry=geometry,
        nominal_request=nominal,
        nominal_allocator=nominal_allocator,
        gains=gains,
        gravity_mps2=g,
        contacts_from=contacts_from,
        contacts_to=law.set_contacts if contacts_from is not None else None,  # type: ignore[union-attr]
    )


# --- The mission ---------------------------------------------------------------------------------


def mission_timing_of(cfg: ExperimentConfig) -> MissionTiming:
    m = cfg.mission
    return MissionTiming(
        stream_s=m.stream_s,
        slack_s=m.slack_s,
        ramp_s=m.ramp_s,
        lift_height_m=m.lift_height_m,
        lift_s=m.lift_s,
        transfer_s=m.transfer_s,
        track_s=m.track_s or cfg.sim.duration_s,
        return_s=m.return_s,
        set_down_s=m.set_down_s,
        release_s=m.release_s,
        slack_tension_fraction=m.slack_tension_fraction,
    )


def limits_of(cfg: ExperimentConfig) -> Limits:
    lim = cfg.limits
    return Limits(
        geofence_y_m=tuple(lim.geofence_y_m),
        geofence_z_m=tuple(lim.geofence_z_m),
        thrust_max_norm=lim.thrust_max_norm,
        tilt_max_rad=r(lim.tilt_max_deg),
    )


def thresholds_of(cfg: ExperimentConfig) -> Thresholds:
    m = cfg.mission
    return Thresholds(
        infeasible_ticks=m.infeasible_ticks,
        cone_margin_rad=r(m.cone_margin_deg),
        cone_ticks=m.cone_ticks,
        deviation_m=m.deviation_m,
        deviation_ticks=m.deviation_ticks,
        saturation_s=m.saturation_s,
        lift_clearance_m=m.lift_clearance_m,
        out_of_plane_m=m.out_of_plane_m,
        estimator_loss_s=m.estimator_loss_s,
    )


def control_rate_hz(cfg: ExperimentConfig) -> float:
    return (cfg.gcs or GcsConfig()).control_rate_hz


def mission_settings(cfg: ExperimentConfig, *, send_setpoints: bool = True, arm: bool = True) -> MissionSettings:
    m = cfg.mission
    return MissionSettings(
        rate_hz=control_rate_hz(cfg),
        timing=mission_timing_of(cfg),
        limits=limits_of(cfg),
        thresholds=thresholds_of(cfg),
        stale_s=m.stale_s,
        heartbeat_timeout_s=m.heartbeat_timeout_s,
        descent_speed_mps=m.descent_speed_mps,
        offboard_loss_timeout_s=m.offboard_loss_timeout_s,
        timeout_s=m.timeout_s,
        failsafe_wait_s=m.failsafe_wait_s,
        send_setpoints=send_setpoints,
        arm=arm,
    )


def verdict_settings(cfg: ExperimentConfig) -> VerdictSettings:
    m = cfg.mission
    return VerdictSettings(
        lift_clearance_m=m.lift_clearance_m,
        track_tolerance_m=m.track_tolerance_m,
        set_down_tolerance_m=m.set_down_tolerance_m,
        level_tolerance_rad=r(m.level_tolerance_deg),
    )


def mission_core(
    cfg: ExperimentConfig,
    ground_pose: tuple[float, float, float],
    *,
    send_setpoints: bool = True,
    arm: bool = True,
    sysids: tuple[int, ...] | None = None,
) -> MissionCore:
    """The mission step of the config's first run, from the box's resting pose (y_m, z_m, theta_rad)."""
    run = cfg.runs[0]
    controller = build_controller(cfg, run)
    return MissionCore(
        mission_settings(cfg, send_setpoints=send_setpoints, arm=arm),
        controller,
        build_layer(cfg, run, controller),
        trajectory_of(cfg),
        cones_of(cfg),
        ground_pose,
        tuple(sysids or cfg.links.sysids),
    )
