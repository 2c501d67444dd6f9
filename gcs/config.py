"""Experiment configuration: TOML validated by pydantic (unknown keys are errors).

The schema mirrors the files in configs/; ``load_config`` raises ``ConfigError`` with one line
naming the offending key.
"""

from __future__ import annotations

import difflib
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]
Vec2 = tuple[float, float]


class ConfigError(ValueError):
    """A config file that cannot be used; the message is one line naming the problem."""


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class BoxConfig(Strict):
    """The true box (and the physical constants the plant uses)."""

    mass_kg: Positive
    inertia_kgm2: Positive
    width_m: Positive
    height_m: Positive
    p1_B_m: Vec2 = Field(description="contact of cable 1 in {B} (origin at the centre of mass)")
    p2_B_m: Vec2
    gravity_mps2: Positive = 9.81


class ModelConfig(Strict):
    """What the controller believes about the box (guesses for the adaptive experiments)."""

    mass_kg: Positive
    inertia_kgm2: Positive
    p1_B_m: Vec2
    p2_B_m: Vec2


class ConesConfig(Strict):
    """Admissible pull directions of each cable in {B}, [min, max] in degrees."""

    cable1_deg: Vec2
    cable2_deg: Vec2

    @field_validator("cable1_deg", "cable2_deg")
    @classmethod
    def _narrower_than_half_turn(cls, v: Vec2) -> Vec2:
        lo, hi = v
        if not 0.0 < hi - lo < 180.0:
            raise ValueError(f"cone [{lo}, {hi}] deg must have 0 < max - min < 180 deg")
        return v


class SimConfig(Strict):
    duration_s: Positive
    physics_rate_hz: Positive = 1000.0
    control_rate_hz: Positive = 1000.0
    initial_pose: tuple[float, float, float] = Field(description="[y_m, z_m, theta_deg] of the box at t = 0")
    metrics_window_s: Vec2 = (10.0, 20.0)

    @model_validator(mode="after")
    def _rates(self):
        ratio = self.physics_rate_hz / self.control_rate_hz
        if ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
            raise ValueError("physics_rate_hz must be an integer multiple of control_rate_hz")
        return self


class CircleConfig(Strict):
    kind: Literal["circle"]
    center_m: Vec2 = (0.0, 0.0)
    radius_m: Positive = 1.0
    omega_radps: float = 1.0
    phase_deg: float = 0.0
    theta_deg: float = 0.0
    theta_amplitude_deg: NonNegative = 0.0
    theta_omega_radps: float = 0.0


class SetPointConfig(Strict):
    kind: Literal["setpoint"]
    pose: tuple[float, float, float] = Field(description="[y_m, z_m, theta_deg]")


class FigureEightConfig(Strict):
    kind: Literal["figure_eight"]
    center_m: Vec2 = (0.0, 0.0)
    half_width_m: Positive = 1.0
    half_height_m: Positive = 0.5
    omega_radps: Positive = 0.5
    theta_deg: float = 0.0


class MinimumJerkConfig(Strict):
    kind: Literal["minimum_jerk"]
    start: tuple[float, float, float] = Field(description="[y_m, z_m, theta_deg]")
    end: tuple[float, float, float]
    t0_s: NonNegative = 0.0
    duration_s: Positive


TrajectoryConfig = Annotated[
    Union[CircleConfig, SetPointConfig, FigureEightConfig, MinimumJerkConfig], Field(discriminator="kind")
]


class PDConfig(Strict):
    kp_Npm: Positive
    kv_Nspm: Positive
    k_theta_Nmprad: Positive
    k_omega_Nmsprad: Positive


class AdaptiveConfig(Strict):
    lam_radps: Positive = 2.0
    k_d_Nspm: Positive = 2.0
    lam_theta_radps: Positive = 10.0
    k3: Positive = 0.2
    gamma: tuple[Positive, Positive, Positive] = (0.2, 2.0, 200.0)
    mass_bounds_kg: Vec2 = (0.02, 2.0)
    beta1_bounds_kgm: Vec2 = (0.01, 5.0)
    beta2_bounds: Vec2 = (0.0, 5.0)


class AllocationConfig(Strict):
    # Weight of the soft wrench equality. The soft optimum misses A T = w by about |w| / rho, so
    # 1e5 keeps OSQP within 1e-4 N of the exact answer; 1e6 and above make OSQP's polish fail.
    rho: Positive = 1e5
    mu: NonNegative = 0.0  # smoothing weight on T - T_prev (useful with quadrotors in the loop)
    tension_max_N: Positive = 50.0  # bound on each cable's pull along its cone axis
    residual_tol: Positive = 1e-3  # ||A T - w|| above this is reported as RELAXED
    eps: Annotated[float, Field(gt=0, le=1e-6)] = 1e-7  # OSQP eps_abs = eps_rel (<= 1e-6 for mN accuracy)
    max_iter: Annotated[int, Field(gt=0)] = 4000


class PlantConfig(Strict):
    """The full plant's box geometry, edges and ground (``simulate --plant full`` only)."""

    box_height_m: Positive = 1.5
    box_depth_m: Positive = 1.0  # edge length along x, traversed by each cable
    edge1_cone_deg: Vec2 = (90.0, 180.0)  # normal cone of cable 1's edge (bottom-right)
    edge2_cone_deg: Vec2 = (0.0, 90.0)  # bottom-left
    friction_angle_deg: NonNegative = 0.0  # widens each edge's cone on both sides
    ground_z_m: float = -3.0
    ground_friction: NonNegative = 0.6


class VehicleConfig(Strict):
    """Every quadrotor (the GCS converts newtons to normalized thrust with the same numbers)."""

    mass_kg: Positive = 0.5
    inertia_kgm2: Positive = 0.005
    thr_hover: Annotated[float, Field(gt=0, lt=1)] = 0.5  # MPC_THR_HOVER
    motor_tau_s: Annotated[float, Field(ge=0.005, le=0.2)] = 0.025
    torque_max_Nm: Positive = 1.0
    mc_roll_p: Annotated[float, Field(gt=0, le=12)] = 12.0  # PX4's range tops out at 12
    rate_max_deg_s: Positive = 220.0  # MC_ROLLRATE_MAX
    rate_bandwidth_radps: Positive = 60.0
    rate_integral_per_s2: NonNegative = 100.0
    onboard_rate_hz: Annotated[float, Field(ge=250)] = 500.0


class CablesConfig(Strict):
    length_m: Positive = 2.5
    stiffness_Npm: Positive = 2000.0
    damping_Nspm: NonNegative = 10.0
    x_offset_m: Vec2 = (0.0, 0.25)  # each robot's vehicles beyond the edge ends along x


class GcsConfig(Strict):
    """The GCS loop around the full plant."""

    control_rate_hz: Positive = 100.0
    delay_s: NonNegative = 0.010  # transport delay, each way
    kp_per_s2: Positive = 36.0  # vehicle position gain as an acceleration per metre (NOTES' PX4-like retune)
    kv_per_s: Positive = 12.0
    # Out of the plane: each vehicle's pitch from a PD on its north error (acceleration per metre).
    north_kp_per_s2: Positive = 9.0
    north_kv_per_s: Positive = 6.0
    contact_gain_per_s: NonNegative = 0.0  # contact estimator (0: contacts known)


class LinkFaultConfig(Strict):
    """Faults on one vehicle's links (both the API and the ground-station link)."""

    vehicle: Annotated[int, Field(ge=1, le=4)]
    loss: Annotated[float, Field(ge=0, le=1)] = 0.0  # probability of dropping each datagram, each way
    latency_s: NonNegative = 0.0  # added to every outgoing datagram
    jitter_s: NonNegative = 0.0  # uniform extra latency in [0, jitter_s]
    cut_at_s: NonNegative | None = None  # simulated time after which the links carry nothing


class WorldEventConfig(Strict):
    """A change to the simulated world at simulated time t_s."""

    # mocap_cut: the box pose stops; mode_switch: a vehicle leaves OFFBOARD (as by a pilot's switch)
    kind: Literal["wind", "mass_step", "motor_loss", "mocap_cut", "mode_switch"]
    t_s: NonNegative
    force_W_N: Vec2 = (0.0, 0.0)  # wind on the box, (y, z)
    mass_kg: Positive = 0.1  # mass_step
    vehicle: Annotated[int, Field(ge=1, le=4)] = 1  # motor_loss, mode_switch
    mode: Literal["HOLD", "LAND"] = "HOLD"  # mode_switch


class EmulatorConfig(Strict):
    """`catenary emulate`: PX4 SITL's port conventions for instance i (sysid i + 1)."""

    host: str = "127.0.0.1"
    api_bind_base: Annotated[int, Field(gt=0, lt=65536)] = 14580  # binds 14580 + i
    api_send_base: Annotated[int, Field(gt=0, lt=65536)] = 14540  # sends to 14540 + i until someone writes
    gcs_bind_base: Annotated[int, Field(gt=0, lt=65536)] = 18570
    gcs_send_port: Annotated[int, Field(gt=0, lt=65536)] = 14550
    mocap_sysid: Annotated[int, Field(ge=1, le=255)] = 200
    mocap_bind_port: Annotated[int, Field(gt=0, lt=65536)] = 14590
    mocap_send_port: Annotated[int, Field(gt=0, lt=65536)] = 14570
    mocap_rate_hz: Annotated[float, Field(ge=100)] = 120.0
    home_lat_deg: float = 47.397742  # PX4 SITL's default home
    home_lon_deg: float = 8.545594
    home_alt_m: float = 488.0
    start: Literal["ground", "hover"] = "ground"
    lockstep_period_s: Positive = 0.01  # one control period of the GCS
    lockstep_timeout_s: Positive = 0.5  # wall time to wait for late setpoints before advancing anyway
    signing_key_hex: str | None = None  # 64 hex digits: every link then requires signed messages
    link_faults: list[LinkFaultConfig] = []
    world_events: list[WorldEventConfig] = []

    @field_validator("signing_key_hex")
    @classmethod
    def _key(cls, v):
        if v is not None and (len(v) != 64 or any(c not in "0123456789abcdefABCDEF" for c in v)):
            raise ValueError("signing_key_hex must be 64 hex digits (a 32-byte key)")
        return v


class LinksConfig(Strict):
    """How the GCS reaches the vehicles and the box pose (defaults: the emulator's ports)."""

    backend: Literal["pymavlink", "mavsdk"] = "pymavlink"
    vehicle_urls: list[str] | None = None  # one per vehicle, mavutil style; default udpin:<host>:14540 + i
    sysids: list[Annotated[int, Field(ge=1, le=254)]] = [1, 2, 3, 4]
    mocap_url: str | None = None  # where ATT_POS_MOCAP arrives; default udpin:<host>:<mocap_send_port>
    mocap_sysid: Annotated[int, Field(ge=1, le=255)] = 200
    gcs_sysid: Annotated[int, Field(ge=1, le=255)] = 255
    signing_key_hex: str | None = None  # default: the emulator's key
    # Each vehicle's height at preflight is taken as this (m, the box's frame) and its EKF's ground
    # offset removed from every later height: for EKFs whose ground is not the box's (PX4 SITL: up to
    # 0.7 m off). None: heights as reported (EKFs fusing the box's motion capture).
    vehicle_ground_z_m: float | None = None

    @model_validator(mode="after")
    def _four(self):
        if self.vehicle_urls is not None and len(self.vehicle_urls) != 4:
            raise ValueError(f"vehicle_urls needs 4 URLs (one per vehicle), got {len(self.vehicle_urls)}")
        if len(self.sysids) != 4 or len(set(self.sysids)) != 4:
            raise ValueError(f"sysids needs 4 distinct ids, got {self.sysids}")
        return self


class MissionConfig(Strict):
    """Phase durations of the mission and the failsafe thresholds."""

    stream_s: Positive = 1.5  # idle setpoints before OFFBOARD is requested
    slack_s: Positive = 3.0
    ramp_s: Positive = 2.0
    lift_height_m: Positive = 0.4
    lift_s: Positive = 3.0
    transfer_s: Positive = 5.0
    track_s: Positive | None = None  # default: sim.duration_s
    return_s: Positive = 5.0
    set_down_s: Positive = 3.0
    release_s: Positive = 2.0
    slack_tension_fraction: Annotated[float, Field(ge=0, le=1)] = 0.15
    stale_s: Positive = 0.25  # box pose or vehicle state older than this: stop streaming
    heartbeat_timeout_s: Positive = 1.5  # a vehicle silent this long has lost its link
    infeasible_ticks: Annotated[int, Field(ge=1)] = 50  # consecutive best-effort allocations
    cone_margin_deg: NonNegative = 5.0  # an allocated or measured cable angle this far outside its cone ...
    cone_ticks: Annotated[int, Field(ge=1)] = 25  # ... for this many ticks
    deviation_m: Positive = 0.3  # a vehicle this far from its reference (not following its setpoints) ...
    deviation_ticks: Annotated[int, Field(ge=1)] = 20  # ... for this many ticks
    descent_speed_mps: Positive = 0.7  # team descent of the box: PX4's MPC_LAND_SPEED (a lost vehicle lands at it)
    offboard_loss_action: Literal["land", "hold"] = "land"  # set as COM_OBL_RC_ACT in preflight
    offboard_loss_timeout_s: Positive = 0.5  # set as COM_OF_LOSS_T: how long PX4 flies our last setpoint
    min_battery_pct: Annotated[float, Field(ge=0, le=100)] = 30.0
    connect_timeout_s: Positive = 10.0
    timeout_s: Positive = 300.0  # the whole mission (box clock, or wall clock if it stops): then a team descent
    saturation_s: Positive = 0.5  # a vehicle's thrust at [limits] thrust_max_norm this long: team descent
    out_of_plane_m: Positive = 1.0  # a vehicle or the box this far north or south of its start: team descent
    lift_clearance_m: Positive = 0.2  # the box this far above its rest height by the end of the lift, or set down
    failsafe_wait_s: Positive = 5.0  # after the stream stopped: how long to watch PX4's own failsafe take over
    # The verdict: ``completed`` only if the box was carried (gcs/core/verdict.py).
    track_tolerance_m: Positive = 0.05  # RMS position error over the track phase
    set_down_tolerance_m: Positive = 0.05  # final box height from its rest height
    level_tolerance_deg: Positive = 5.0  # final box angle

    @model_validator(mode="after")
    def _clearance_below_lift(self):
        if self.lift_clearance_m >= self.lift_height_m:
            raise ValueError(
                f"lift_clearance_m ({self.lift_clearance_m:g}) must be below lift_height_m ({self.lift_height_m:g})"
            )
        return self


class LimitsConfig(Strict):
    """Hard limits enforced on every setpoint and state (world plane: y east, z up, metres)."""

    geofence_y_m: Vec2 = (-20.0, 20.0)
    geofence_z_m: Vec2 = (-5.0, 15.0)
    thrust_max_norm: Annotated[float, Field(gt=0, le=1)] = 0.95
    tilt_max_deg: Annotated[float, Field(gt=0, lt=90)] = 60.0  # also where the vehicle layer clips its attitude


class TelemetryRatesConfig(Strict):
    """Publication rates in Hz of wall time (0: off); events and phase changes go out as they happen."""

    box_state: NonNegative = 50.0
    box_reference: NonNegative = 50.0
    wrench: NonNegative = 20.0
    tensions: NonNegative = 20.0
    estimates: NonNegative = 10.0
    vehicle_state: NonNegative = 20.0
    vehicle_setpoint: NonNegative = 20.0
    link_health: NonNegative = 2.0
    mission_phase: NonNegative = 2.0
    truth: NonNegative = 20.0  # the emulator's ground truth


class TelemetryConfig(Strict):
    """Telemetry over Zenoh under catenary/<mission_id>/ (keys and payloads: docs/telemetry.md)."""

    enabled: bool = True
    mission_id: Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]+$")] | None = (
        None  # default: <config stem>-<MMDD-HHMMSS>
    )
    truth: bool = True  # the emulator publishes its ground truth under truth/
    mode: Literal["peer", "client"] = "peer"  # client: through a zenohd router (several machines)
    listen: list[str] = ["tcp/127.0.0.1:7447"]  # peer mode: where monitors connect
    connect: list[str] = []  # client mode: the router(s), e.g. "tls/router.lan:7447"
    multicast_scouting: bool = False
    zenoh_config_file: str | None = None  # a Zenoh JSON5 config read first (TLS, access control, ...)
    zenoh: dict[str, Any] = {}  # Zenoh config keys set after it, e.g. "transport/link/tls/root_ca_certificate"
    queue_size: Annotated[int, Field(ge=1)] = 256  # ticks waiting for the publisher thread; more are dropped
    rates_hz: TelemetryRatesConfig = TelemetryRatesConfig()

    @model_validator(mode="after")
    def _endpoints(self):
        if self.mode == "client" and not self.connect:
            raise ValueError("client mode needs connect endpoints (the zenohd router)")
        if self.mode == "peer" and not self.listen:
            raise ValueError("peer mode needs listen endpoints (where monitors connect)")
        return self


class RunConfig(Strict):
    name: str
    law: Literal["pd", "adaptive"]
    allocator: Literal["pinv", "qp", "exact"]
    feedforward: bool = True
    adapt: bool = True


class MassStepConfig(Strict):
    kind: Literal["mass_step"]
    t_s: NonNegative
    mass_kg: Positive


class InertiaStepConfig(Strict):
    kind: Literal["inertia_step"]
    t_s: NonNegative
    inertia_kgm2: Positive


EventConfig = Annotated[Union[MassStepConfig, InertiaStepConfig], Field(discriminator="kind")]


class ExperimentConfig(Strict):
    experiment: Annotated[int, Field(ge=1)]
    title: str = ""
    box: BoxConfig
    model: ModelConfig
    cones: ConesConfig
    sim: SimConfig
    trajectory: TrajectoryConfig
    pd: PDConfig
    adaptive: AdaptiveConfig = AdaptiveConfig()
    allocation: AllocationConfig = AllocationConfig()
    plant: PlantConfig | None = None
    vehicle: VehicleConfig | None = None
    cables: CablesConfig | None = None
    gcs: GcsConfig | None = None
    emulator: EmulatorConfig | None = None
    links: LinksConfig = LinksConfig()
    mission: MissionConfig = MissionConfig()
    limits: LimitsConfig = LimitsConfig()
    telemetry: TelemetryConfig = TelemetryConfig()
    runs: list[RunConfig] = Field(min_length=1)
    events: list[EventConfig] = []

    @model_validator(mode="after")
    def _unique_run_names(self):
        names = [r.name for r in self.runs]
        if len(set(names)) != len(names):
            raise ValueError(f"run names must be unique, got {names}")
        return self


def _location(err: dict) -> str:
    parts = [str(p) for p in err.get("loc", ()) if not (isinstance(p, str) and p.endswith("Config"))]
    # Drop the discriminator tags pydantic inserts for tagged unions.
    parts = [
        p for p in parts if p not in ("circle", "setpoint", "figure_eight", "minimum_jerk", "mass_step", "inertia_step")
    ]
    return ".".join(parts) or "(top level)"


def load_config(path: str | Path) -> ExperimentConfig:
    """Read and validate one experiment file; raises ConfigError with a one-line message."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from None
    try:
        return ExperimentConfig.model_validate(raw)
    except ValidationError as e:
        raise ConfigError(f"{path}: {_describe(e)}") from None


def _describe(e: ValidationError) -> str:
    """One line for the most telling error: an unknown key first (usually a typo), with a hint."""
    errors = sorted(e.errors(), key=lambda err: err["type"] != "extra_forbidden")
    first = errors[0]
    where = _location(first)
    if first["type"] == "extra_forbidden":
        section = where.rsplit(".", 1)[0] if "." in where else ""
        missing = [
            _location(err).rsplit(".", 1)[-1]
            for err in errors
            if err["type"] == "missing" and _location(err).rsplit(".", 1)[0] == section
        ]
        close = difflib.get_close_matches(where.rsplit(".", 1)[-1], missing, n=1, cutoff=0.5)
        msg = "unknown key" + (f" (did you mean {close[0]}?)" if close else " (check its spelling)")
    elif first["type"] == "missing":
        msg = "missing required key"
    else:
        msg = first["msg"]
    others = len(errors) - 1
    return f"{where}: {msg}" + (f" (and {others} more)" if others else "")
