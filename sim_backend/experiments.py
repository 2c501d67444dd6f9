"""Run an experiment config in-process: the box-level plant, the full plant, and the emulator's
starting states. The core objects come from gcs.build, as they do when flying."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from gcs.build import build_controller, build_layer, cones_of, mission_core, trajectory_of
from gcs.config import CablesConfig, ExperimentConfig, GcsConfig, PlantConfig, VehicleConfig, with_gust_ends
from gcs.core.control.vehicles import CatenaryLayer
from gcs.core.metrics import full_metrics, run_metrics
from gcs.core.mission_step import MissionCore
from gcs.core.px4_modes import Px4Mode
from sim_backend.box_plant import BoxTruth
from sim_backend.box_sim import RunLog, SimSettings, run_box
from sim_backend.events import Event, InertiaStep, MassStep, Wind
from sim_backend.flight_stacks import FlightStacks
from sim_backend.full_sim import FullSimSettings, PlantEvent, run_full
from sim_backend.mission_sim import MissionSimResult, MissionSimSettings, WorldEvent, run_mission
from sim_backend.plant import CableParams, ContactParams, Plant, PlantParams, PlantState, VehicleParams

r = math.radians


MISSION_GRACE_S = 120.0  # simulated time past the mission's own timeout before the simulation stops anyway
LANDING_S = 8.0  # about how long PX4 takes to land and disarm after the release (for the progress display)


def events_of(cfg: ExperimentConfig) -> tuple[Event, ...]:
    """[[events]] for the box-level plant, in time order, each gust's end an event of its own."""
    out: list[Event] = []
    for e in with_gust_ends(cfg.events):
        if e.kind == "mass_step":
            out.append(MassStep(t_s=e.t_s, mass_kg=e.mass_kg))
        elif e.kind == "inertia_step":
            out.append(InertiaStep(t_s=e.t_s, inertia_kgm2=e.inertia_kgm2))
        else:
            out.append(Wind(t_s=e.t_s, force_W_N=tuple(e.force_W_N)))
    return tuple(out)


def disturbance_s(cfg: ExperimentConfig) -> tuple[float, float] | None:
    """(start, end) of the first [[events]] disturbance (a step ends as it starts), for run_metrics."""
    if not cfg.events:
        return None
    e = min(cfg.events, key=lambda e: e.t_s)
    return e.t_s, e.t_s + (getattr(e, "duration_s", None) or 0.0)


def run_experiment(
    cfg: ExperimentConfig, on_progress: Callable[[str, float], None] | None = None
) -> list[tuple[RunLog, dict]]:
    """Run every configured run on the box plant; returns (log, metrics) per run."""
    b = cfg.box
    truth = BoxTruth(
        mass_kg=b.mass_kg,
        inertia_kgm2=b.inertia_kgm2,
        p1_B_m=tuple(b.p1_B_m),
        p2_B_m=tuple(b.p2_B_m),
        gravity_mps2=b.gravity_mps2,
    )
    y0, z0, th0 = cfg.sim.initial_pose
    initial = (y0, z0, r(th0), 0.0, 0.0, 0.0)
    settings = SimSettings(
        duration_s=cfg.sim.duration_s, physics_rate_hz=cfg.sim.physics_rate_hz, control_rate_hz=cfg.sim.control_rate_hz
    )
    events = events_of(cfg)
    results = []
    for run in cfg.runs:
        progress = (lambda f, n=run.name: on_progress(n, f)) if on_progress else None
        log = run_box(
            run.name,
            truth,
            cones_of(cfg),
            build_controller(cfg, run),
            trajectory_of(cfg),
            initial,
            settings,
            events,
            progress,
        )
        slips = sum(1 for _, text in log.events if "left its cone" in text)
        metrics = run_metrics(log.columns, tuple(cfg.sim.metrics_window_s), slips, disturbance_s(cfg))
        results.append((log, metrics))
    return results


# --- Full plant ----------------------------------------------------------------------------------


def plant_params_of(cfg: ExperimentConfig) -> PlantParams:
    """Every field a config key sets, by keyword (the plant keeps only gear height and ground contact)."""
    b, pl, vc, cb = cfg.box, cfg.plant or PlantConfig(), cfg.vehicle or VehicleConfig(), cfg.cables or CablesConfig()
    vehicle = VehicleParams(
        mass_kg=vc.mass_kg,
        inertia_kgm2=vc.inertia_kgm2,
        thr_hover=vc.thr_hover,
        motor_tau_s=vc.motor_tau_s,
        torque_max_Nm=vc.torque_max_Nm,
        mc_roll_p=vc.mc_roll_p,
        rate_max_radps=r(vc.rate_max_deg_s),
        rate_bandwidth_radps=vc.rate_bandwidth_radps,
        rate_integral_per_s2=vc.rate_integral_per_s2,
        onboard_rate_hz=vc.onboard_rate_hz,
    )
    return PlantParams(
        box_mass_kg=b.mass_kg,
        box_inertia_kgm2=b.inertia_kgm2,
        box_height_m=pl.box_height_m,
        box_depth_m=pl.box_depth_m,
        contacts=(
            ContactParams(p_B_m=tuple(b.p1_B_m), edge_cone_deg=tuple(pl.edge1_cone_deg)),
            ContactParams(p_B_m=tuple(b.p2_B_m), edge_cone_deg=tuple(pl.edge2_cone_deg)),
        ),
        cables=tuple(
            CableParams(
                length_m=cb.length_m, stiffness_Npm=cb.stiffness_Npm, damping_Nspm=cb.damping_Nspm, x_offset_m=dx
            )
            for dx in cb.x_offset_m
        ),
        vehicles=(vehicle,) * 4,
        friction_angle_deg=pl.friction_angle_deg,
        gravity_mps2=b.gravity_mps2,
        ground_z_m=pl.ground_z_m,
        ground_friction=pl.ground_friction,
    )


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


FULL_EVENTS = ("mass_step", "wind")  # the [[events]] the full plant applies


def full_events(cfg: ExperimentConfig) -> tuple[PlantEvent, ...]:
    """[[events]] for the full plant, in time order, each gust's end an event of its own."""
    out = []
    for e in with_gust_ends(cfg.events):
        if e.kind == "mass_step":
            out.append(PlantEvent(e.t_s, lambda p, m=e.mass_kg: p.set_mass(m)))
        elif e.kind == "wind":
            out.append(PlantEvent(e.t_s, lambda p, f=tuple(e.force_W_N): p.set_wind(f)))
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
    """Every configured run on the full plant (``params``/``gcs`` override the config's).

    ``params`` changes the plant only: the GCS's layer is still built from ``cfg``, what it believes.
    """
    params = params or plant_params_of(cfg)
    gc = gcs or cfg.gcs or GcsConfig()
    if gcs is not None:
        cfg = cfg.model_copy(update={"gcs": gcs})
    settings = FullSimSettings(
        duration_s=duration_s or cfg.sim.duration_s,
        physics_rate_hz=cfg.sim.physics_rate_hz,
        control_rate_hz=gc.control_rate_hz,
        delay_s=gc.delay_s,
    )
    results = []
    for run in cfg.runs:
        controller = build_controller(cfg, run)
        layer = build_layer(cfg, run, controller)
        traj = trajectory_of(cfg)
        plant = Plant(params, initial_plant_state(cfg, params, layer, traj), 1.0 / cfg.sim.physics_rate_hz)
        progress = (lambda f, n=run.name: on_progress(n, f)) if on_progress else None
        log = run_full(run.name, plant, controller, layer, traj, cones_of(cfg), settings, full_events(cfg), progress)
        slips = sum(1 for _, text in log.events if "slipped" in text)
        metrics = run_metrics(log.columns, tuple(cfg.sim.metrics_window_s), slips, disturbance_s(cfg))
        metrics.update(full_metrics(log.columns))
        results.append((log, metrics))
    return results


def ground_plant_state(params: PlantParams) -> PlantState:
    """The box resting on its two bottom edges (the contacts: tilted when they differ in height in {B}),
    each robot's two vehicles landed beside its edge, cables slack."""
    (p1y, p1z), (p2y, p2z) = params.contacts[0].p_B_m, params.contacts[1].p_B_m
    ground = params.ground_z_m
    theta = -math.atan2(p1z - p2z, p1y - p2y)  # both edges on the ground
    box_z = ground - (math.sin(theta) * p1y + math.cos(theta) * p1z)
    vehicles = []
    for j in range(4):
        contact_y = p1y if j % 2 == 0 else p2y
        y = contact_y - math.copysign(0.35, contact_y)  # inside the edge, slack: 0.35 m < free length
        vehicles.append([y, ground + params.vehicles[j].gear_height_m, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    return PlantState(0.0, [0.0, box_z, theta, 0.0, 0.0, 0.0], vehicles)


# --- The whole mission in-process --------------------------------------------------------------


def mission_world_events(cfg: ExperimentConfig) -> tuple[WorldEvent, ...]:
    """[[emulator.world_events]] as in-process events (the ones that need no MAVLink link)."""
    out = []
    for e in with_gust_ends(cfg.emulator.world_events) if cfg.emulator else []:
        if e.kind == "wind":
            apply = lambda s, f=tuple(e.force_W_N): s.plant.set_wind(f)  # noqa: E731
        elif e.kind == "mass_step":
            apply = lambda s, m=e.mass_kg: s.plant.set_mass(m)  # noqa: E731
        elif e.kind == "motor_loss":
            apply = lambda s, j=e.vehicle - 1: s.plant.lose_thrust(j)  # noqa: E731
        elif e.kind == "mode_switch":  # as a pilot's RC switch would: the vehicle leaves OFFBOARD
            apply = lambda s, j=e.vehicle - 1, m=e.mode: s.vehicles[j].set_mode(Px4Mode[m], s.t_s, s.vehicle_state(j))  # noqa: E731
        else:
            raise ValueError(f"world event {e.kind!r} needs the emulator's links: use catenary launch")
        out.append(WorldEvent(e.t_s, apply, f"{e.kind} at {e.t_s:g} s"))
    return tuple(out)


def run_full_mission(
    cfg: ExperimentConfig, on_progress: Callable[[float], None] | None = None, observers: Sequence = ()
) -> tuple[MissionSimResult | None, list[str], MissionCore]:
    """The mission of ``catenary launch``, in-process on the full plant from the ground start
    (``observers``: of every tick record and event, as run_mission).

    Returns (the run, or None when the plan checks refused it; the refusals; the mission step)."""
    params = plant_params_of(cfg)
    stacks = FlightStacks(Plant(params, ground_plant_state(params), 1.0 / cfg.sim.physics_rate_hz))
    box = stacks.plant.box_state()
    core = mission_core(cfg, (float(box.p_W_m[0]), float(box.p_W_m[1]), box.theta_rad))
    problems = core.preflight_problems()
    if problems:
        return None, problems, core
    gc = cfg.gcs or GcsConfig()
    settings = MissionSimSettings(
        control_rate_hz=gc.control_rate_hz, delay_s=gc.delay_s, max_duration_s=cfg.mission.timeout_s + MISSION_GRACE_S
    )
    k = core.settings.timing
    planned_s = (
        k.stream_s
        + k.slack_s
        + k.ramp_s
        + k.lift_s
        + k.transfer_s
        + k.track_s
        + k.return_s
        + k.set_down_s
        + k.release_s
        + LANDING_S
    )
    progress = (lambda t_s: on_progress(min(0.99, t_s / planned_s))) if on_progress else None
    sim = run_mission(core, stacks, settings, mission_world_events(cfg), progress, observers)
    if on_progress is not None:
        on_progress(1.0)
    return sim, [], core
