"""Experiment configuration: TOML validated by pydantic (unknown keys are errors).

The schema mirrors the files in configs/; ``load_config`` raises ``ConfigError`` with one line
naming the offending key. Numbers must be finite everywhere (an infinite timeout would silently
switch its failsafe off), rates, delays and timeouts are bounded, ports may not overlap, and the
cross-field rules (rates that divide the physics step, the lockstep period, geofences) are model
validators.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from gcs.core.geodesy import lla_problem
from vehicle_bridge.urls import parse_url

Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]
Vec2 = tuple[float, float]
Port = Annotated[int, Field(ge=1, le=65535)]
HEX64 = re.compile(r"[0-9a-fA-F]{64}")


def _hex_key(v: str | None) -> str | None:
    if v is not None and not HEX64.fullmatch(v):
        raise ValueError(f"must be 64 hex digits (a 32-byte key), got {len(v)} characters")
    return v


def _ordered(name: str, v: Vec2) -> Vec2:
    if not v[0] < v[1]:
        raise ValueError(f"{name} [{v[0]:g}, {v[1]:g}] must have min < max")
    return v


def _steps(value_s: float, dt_s: float) -> bool:
    """True if ``value_s`` is a whole number of steps of ``dt_s`` (to 1e-6 of a step)."""
    n = value_s / dt_s
    return abs(n - round(n)) <= 1e-6


class ConfigError(ValueError):
    """A config file that cannot be used; the message is one line naming the problem."""


class Strict(BaseModel):
    # allow_inf_nan=False: inf and nan (valid TOML) are refused in every float, nested ones too.
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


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
    duration_s: Annotated[float, Field(gt=0, le=86400)]
    physics_rate_hz: Annotated[float, Field(ge=100, le=20000)] = 1000.0
    control_rate_hz: Annotated[float, Field(gt=0, le=20000)] = 1000.0
    initial_pose: tuple[float, float, float] = Field(description="[y_m, z_m, theta_deg] of the box at t = 0")
    metrics_window_s: Vec2 = (10.0, 20.0)

    @model_validator(mode="after")
    def _rates(self):
        ratio = self.physics_rate_hz / self.control_rate_hz
        if ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
            raise ValueError("physics_rate_hz must be an integer multiple of control_rate_hz")
        _ordered("metrics_window_s", self.metrics_window_s)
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


MAX_WAYPOINTS = 200  # gcs.core.trajectory.MAX_WAYPOINTS (the spline's dense solve)


class WaypointsConfig(Strict):
    """A minimum-snap (or minimum-jerk) path through ``points`` (gcs.core.trajectory.Waypoints): at
    rest at the first and last points, or ``loop``ed back to the first. Timed by ``times_s`` (one per
    point; looped, one more: back at the first) or, without it, by the limits: the times that bring
    the peak speed to ``speed_mps`` (or the peak angular rate to ``angular_speed_degps``, whichever
    binds)."""

    kind: Literal["waypoints"]
    points: list[tuple[float, float, float]] = Field(
        min_length=2, max_length=MAX_WAYPOINTS, description="[[y_m, z_m, theta_deg], ...]"
    )
    loop: bool = False
    minimize: Literal["snap", "jerk"] = "snap"  # the spline's cost (snap: also zero jerk at rest, see Waypoints)
    times_s: list[NonNegative] | None = None
    speed_mps: Positive | None = None
    angular_speed_degps: Positive = 30.0

    @field_validator("times_s")
    @classmethod
    def _times(cls, v: list[float] | None, info) -> list[float] | None:
        if v is None or "points" not in info.data:
            return v
        n, loop = len(info.data["points"]), info.data.get("loop", False)
        if len(v) != n + loop:
            raise ValueError(
                f"{len(v)} times for {n} points: want {n + loop}"
                + (" (looped: the last is back at the first point)" if loop else "")
            )
        for k, (a, b) in enumerate(zip(v, v[1:])):
            if not a < b:
                raise ValueError(f"must be strictly increasing ({a:g} s at point {k}, then {b:g} s)")
        return v

    @model_validator(mode="after")
    def _timing(self):
        if (self.times_s is None) == (self.speed_mps is None):
            raise ValueError("give times_s (one per point) or speed_mps (the peak speed), one of the two")
        if self.times_s is None:
            pts = self.points + ([self.points[0]] if self.loop else [])
            for k, (a, b) in enumerate(zip(pts, pts[1:])):
                if a == b:
                    raise ValueError(
                        f"points {k} and {(k + 1) % len(self.points)} are the same: timed by speed_mps, "
                        "consecutive points must differ"
                    )
        return self


TrajectoryConfig = Annotated[
    Union[CircleConfig, SetPointConfig, FigureEightConfig, MinimumJerkConfig, WaypointsConfig],
    Field(discriminator="kind"),
]


class PDConfig(Strict):
    kp_Npm: Positive
    kv_Nspm: Positive
    k_theta_Nmprad: Positive
    k_omega_Nmsprad: Positive


class AdaptiveConfig(Strict):
    # "symmetric": the paper's law with p2 the mirror of p1, adapting m, beta1 = J / p_y and
    # beta2 = p_z / p_y; "independent": m, J and both contacts adapted (docs/control.md), which holds on
    # the box plant but not yet through the full plant's vehicle layer (measured there), hence not the default.
    contacts: Literal["independent", "symmetric"] = "symmetric"
    lam_radps: Positive = 2.0
    k_d_Nspm: Positive = 2.0
    lam_theta_radps: Positive = 10.0
    k3: Positive = 0.2
    gamma: tuple[Positive, Positive, Positive] = (0.2, 2.0, 200.0)  # [mass, beta1, beta2]; independent: mass only
    mass_bounds_kg: Vec2 = (0.02, 2.0)
    beta1_bounds_kgm: Vec2 = (0.01, 5.0)  # symmetric only
    beta2_bounds: Vec2 = (0.0, 5.0)  # symmetric only
    gamma_inertia: Positive = 0.1  # independent: Jhat_dot = -gamma_inertia s_th alpha_r
    # independent: contact rate, m/s per unit s_th (rad/s) times tension (N); 0 leaves the contacts to the
    # layer's geometric estimators ([gcs] contact_gain_per_s, contact_concurrency_gain_per_s)
    gamma_contacts: NonNegative = 0.1
    inertia_bounds_kgm2: Vec2 = (0.005, 5.0)  # independent
    contact_bounds_m: Annotated[float, Field(gt=0, le=0.5)] = 0.1  # independent: +- per coordinate around [model]

    @field_validator("mass_bounds_kg", "beta1_bounds_kgm", "beta2_bounds", "inertia_bounds_kgm2")
    @classmethod
    def _bounds(cls, v: Vec2, info) -> Vec2:
        return _ordered(info.field_name, v)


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
    onboard_rate_hz: Annotated[float, Field(ge=250, le=20000)] = 500.0  # at most [sim] physics_rate_hz


class CablesConfig(Strict):
    length_m: Positive = 2.5
    stiffness_Npm: Positive = 2000.0
    damping_Nspm: NonNegative = 10.0
    x_offset_m: Vec2 = (0.0, 0.25)  # each robot's vehicles beyond the edge ends along x


class GcsConfig(Strict):
    """The GCS loop around the full plant."""

    # The plant steps at [sim] physics_rate_hz: the control period and the delay must each be a whole
    # number of physics steps (1000 Hz: 100 Hz or 250 Hz, not 300 Hz; 0.010 s, not 0.0125 s).
    control_rate_hz: Annotated[float, Field(ge=1, le=1000)] = 100.0
    delay_s: Annotated[float, Field(ge=0, le=1)] = 0.010  # transport delay, each way
    # Vehicle position gains as an acceleration per metre; unset: designed from the delay, the control
    # period and [vehicle] mc_roll_p (kp = w^2, kv = 2 w, w at most 6 rad/s: gcs.core.control.lead).
    kp_per_s2: Positive | None = None
    kv_per_s: Positive | None = None
    # Feedforward lead, s; unset: 2 delay_s + period / 2 + 1 / mc_roll_p; 0 aims at the measurement's time.
    lead_s: Annotated[float, Field(ge=0, le=1)] | None = None
    # Out of the plane: each vehicle's pitch from a PD on its north error (acceleration per metre).
    north_kp_per_s2: Positive = 9.0
    north_kv_per_s: Positive = 6.0
    contact_gain_per_s: NonNegative = 0.0  # contact estimator (0: contacts known)
    # Where the layer places the vehicles' cables with [adaptive] contacts = "independent": at the
    # law's contact estimates ("adaptive"; contact_gain_per_s > 0 hands the geometric step along each
    # cable back to the law), or at its own geometric estimate alone (docs/control.md).
    layer_contacts: Literal["adaptive", "geometric"] = "adaptive"
    # With the independent law: the contacts also moved across the cables, from the cables' measured
    # directions (the torque residual of gcs.core.control.vehicles; 0: off), at most this fast.
    contact_concurrency_gain_per_s: NonNegative = 0.0
    contact_rate_max_mps: Positive = 0.01


class LinkFaultConfig(Strict):
    """Faults on one vehicle's links (both the API and the ground-station link)."""

    vehicle: Annotated[int, Field(ge=1, le=4)]
    loss: Annotated[float, Field(ge=0, le=1)] = 0.0  # probability of dropping each datagram, each way
    latency_s: Annotated[float, Field(ge=0, le=10)] = 0.0  # added to every outgoing datagram
    jitter_s: Annotated[float, Field(ge=0, le=10)] = 0.0  # uniform extra latency in [0, jitter_s]
    cut_at_s: NonNegative | None = None  # simulated time after which the links carry nothing


class WorldEventConfig(Strict):
    """A change to the simulated world at simulated time t_s."""

    # mocap_cut: the box pose stops; mode_switch: a vehicle leaves OFFBOARD (as by a pilot's switch)
    # gps_loss: a vehicle's GPS stops (PX4 in the loop; the emulator reports its estimator's loss as PX4 does)
    kind: Literal["wind", "mass_step", "motor_loss", "mocap_cut", "mode_switch", "gps_loss"]
    t_s: NonNegative
    force_W_N: Vec2 = (0.0, 0.0)  # wind on the box, (y, z)
    duration_s: Positive | None = None  # wind: a gust, after which the wind in force before it returns
    mass_kg: Positive = 0.1  # mass_step
    vehicle: Annotated[int, Field(ge=1, le=4)] = 1  # motor_loss, mode_switch, gps_loss
    mode: Literal["HOLD", "LAND"] = "HOLD"  # mode_switch

    @model_validator(mode="after")
    def _duration_of_wind_only(self):
        if self.duration_s is not None and self.kind != "wind":
            raise ValueError(f"duration_s: only a wind has a duration, not {self.kind}")
        return self


class EmulatorConfig(Strict):
    """`catenary emulate`: PX4 SITL's port conventions for instance i (sysid i + 1)."""

    host: str = "127.0.0.1"
    api_bind_base: Annotated[int, Field(ge=1, le=65532)] = 14580  # binds 14580 + i
    api_send_base: Annotated[int, Field(ge=1, le=65532)] = 14540  # sends to 14540 + i until someone writes
    gcs_bind_base: Annotated[int, Field(ge=1, le=65532)] = 18570
    gcs_send_port: Port = 14550
    mocap_sysid: Annotated[int, Field(ge=1, le=255)] = 200
    mocap_bind_port: Port = 14590
    mocap_send_port: Port = 14570
    mocap_rate_hz: Annotated[float, Field(ge=100, le=1000)] = 120.0
    home_lat_deg: Annotated[float, Field(ge=-90, le=90)] = 47.397742  # PX4 SITL's default home
    home_lon_deg: Annotated[float, Field(ge=-180, le=180)] = 8.545594
    home_alt_m: float = 488.0
    start: Literal["ground", "hover"] = "ground"
    lockstep_period_s: Annotated[float, Field(gt=0, le=1)] = 0.01  # one control period of the GCS
    lockstep_timeout_s: Annotated[float, Field(gt=0, le=10)] = 0.5  # wall time to wait for late setpoints
    signing_key_hex: str | None = None  # 64 hex digits: every link then requires signed messages
    link_faults: list[LinkFaultConfig] = []
    world_events: list[WorldEventConfig] = []

    @field_validator("world_events")
    @classmethod
    def _gusts(cls, v: list[WorldEventConfig]) -> list[WorldEventConfig]:
        if problem := _gust_problem(v, "emulator.world_events"):
            raise ValueError(problem)
        return v

    @field_validator("signing_key_hex")
    @classmethod
    def _key(cls, v: str | None) -> str | None:
        return _hex_key(v)

    @property
    def home_lla(self) -> tuple[float, float, float]:
        """(lat deg, lon deg, alt m): where the vehicles' ground is, and their EKF origin (GPS_GLOBAL_ORIGIN)."""
        return self.home_lat_deg, self.home_lon_deg, self.home_alt_m

    def bind_ports(self) -> dict[str, int]:
        """The UDP ports the emulator binds on ``host``, each named by its key."""
        ports = {f"emulator.api_bind_base + {i}": self.api_bind_base + i for i in range(4)}
        ports.update({f"emulator.gcs_bind_base + {i}": self.gcs_bind_base + i for i in range(4)})
        ports["emulator.mocap_bind_port"] = self.mocap_bind_port
        return ports


class Px4HilConfig(Strict):
    """Real PX4 SITL flying the plant over MAVLink's HIL interface (`--vehicles px4`, `catenary px4
    --physics catenary`): the sensors our plant gives PX4, and how PX4 is set up to match it. Home and
    the mocap ports are the [emulator] section's."""

    airframe: str = "10016_none_iris"  # PX4's airframe with an external simulator; rotor geometry from its file
    # What EKF2 places each vehicle by: "mocap", a motion-capture pose (ODOMETRY, as a lab's mocap bridge
    # sends it; EKF2 fuses it as external vision, no GPS) or "gps" (an RTK fix; GPS_GLOBAL_ORIGIN places
    # each vehicle in the world). The IMU, magnetometer, barometer and GPS are sent either way.
    position_source: Literal["mocap", "gps"] = "mocap"
    mocap_rate_hz: Annotated[float, Field(ge=10, le=250)] = 125.0  # each vehicle's pose to its PX4
    tcp_port_base: Annotated[int, Field(ge=1, le=65000)] = 4560  # PX4 instance i connects to 4560 + i
    imu_rate_hz: Annotated[float, Field(ge=100, le=1000)] = 250.0  # PX4's IMU_INTEG_RATE in SITL
    mag_rate_hz: Annotated[float, Field(ge=10, le=250)] = 50.0
    baro_rate_hz: Annotated[float, Field(ge=10, le=250)] = 50.0
    gps_rate_hz: Annotated[float, Field(ge=1, le=50)] = 25.0  # an RTK receiver's top rate
    gps_eph_m: Annotated[float, Field(gt=0, le=10)] = 0.02  # the fix's stated accuracy (RTK fixed: about 2 cm)
    truth_rate_hz: Annotated[float, Field(ge=1, le=250)] = 50.0  # HIL_STATE_QUATERNION, logged by PX4
    # The field at the default home (PX4's world magnetic model near 47.4 N, 8.5 E); PX4 checks the reading
    # against its own model at the GPS position: change these with the home.
    mag_strength_gauss: Annotated[float, Field(gt=0, le=1)] = 0.48
    mag_inclination_deg: Annotated[float, Field(ge=-90, le=90)] = 63.5
    mag_declination_deg: Annotated[float, Field(ge=-180, le=180)] = 3.0
    # One standard deviation of white noise per reading; PX4 rejects a reading that repeats exactly.
    noise_scale: Annotated[float, Field(gt=0, le=100)] = 1.0  # times the defaults of sim_backend.hil_sensors
    seed: Annotated[int, Field(ge=0)] = 0
    connect_timeout_s: Annotated[float, Field(gt=0, le=300)] = 60.0  # for every PX4 to connect
    ready_timeout_s: Annotated[float, Field(gt=0, le=600)] = 30.0  # for every EKF2 to converge ("Ready for takeoff!")
    actuator_timeout_s: Annotated[float, Field(gt=0, le=10)] = 1.0  # wall time to wait for a PX4's rotor commands
    speed: Annotated[float, Field(gt=0, le=10)] = 1.0  # simulated seconds per wall second, at most
    params: dict[str, float] = {}  # more PX4 parameters, set after boot (after those derived from [vehicle])

    @field_validator("params")
    @classmethod
    def _param_names(cls, v: dict[str, float]) -> dict[str, float]:
        for name in v:
            if not re.fullmatch(r"[A-Z][A-Z0-9_]{0,15}", name):
                raise ValueError(f"{name!r} is not a PX4 parameter name (A-Z, 0-9, _; at most 16)")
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
    # [lat deg, lon deg, alt m AMSL] of the world frame's origin (y east, z up, north out of the plane):
    # each vehicle's EKF origin (GPS_GLOBAL_ORIGIN) is asked for at preflight and its offset from this
    # added to every later position. For EKFs with GPS, whose local origin is their first fix.
    world_origin_lla: tuple[float, float, float] | None = None

    @field_validator("signing_key_hex")
    @classmethod
    def _key(cls, v: str | None) -> str | None:
        return _hex_key(v)

    @field_validator("world_origin_lla")
    @classmethod
    def _origin(cls, v: tuple[float, float, float] | None) -> tuple[float, float, float] | None:
        if v is not None and (why := lla_problem(*v)):
            raise ValueError(why)
        return v

    @field_validator("vehicle_urls")
    @classmethod
    def _urls(cls, v: list[str] | None) -> list[str] | None:
        for n, url in enumerate(v or [], start=1):
            try:
                _check_host(parse_url(url))
            except ValueError as exc:
                raise ValueError(f"vehicle {n}: {exc}") from None
        return v

    @field_validator("mocap_url")
    @classmethod
    def _mocap_url(cls, v: str | None) -> str | None:
        if v is not None:
            u = parse_url(v)
            if u.kind != "udpin":
                raise ValueError(f"{v!r}: only udpin:HOST:PORT is supported for the box pose")
            _check_host(u)
        return v

    def gcs_bind_ports(self, emulator: EmulatorConfig | None) -> dict[str, int]:
        """The UDP ports the GCS binds (its udpin vehicle links and the box pose), each named by its key."""
        e = emulator or EmulatorConfig()
        ports = {}
        if self.vehicle_urls is None:
            ports.update({f"emulator.api_send_base + {i} (vehicle {i + 1})": e.api_send_base + i for i in range(4)})
        else:
            for n, url in enumerate(self.vehicle_urls, start=1):
                u = parse_url(url)
                if u.kind == "udpin":
                    ports[f"links.vehicle_urls vehicle {n}"] = u.port
        if self.mocap_url is None:
            ports["emulator.mocap_send_port (box pose)"] = e.mocap_send_port
        else:
            ports["links.mocap_url"] = parse_url(self.mocap_url).port
        return ports

    @model_validator(mode="after")
    def _four(self):
        if self.vehicle_urls is not None and len(self.vehicle_urls) != 4:
            raise ValueError(f"vehicle_urls needs 4 URLs (one per vehicle), got {len(self.vehicle_urls)}")
        if len(self.sysids) != 4 or len(set(self.sysids)) != 4:
            raise ValueError(f"sysids needs 4 distinct ids, got {self.sysids}")
        if self.world_origin_lla is not None and self.vehicle_ground_z_m is not None:
            raise ValueError(
                "world_origin_lla and vehicle_ground_z_m exclude each other: with GPS the EKF origins place "
                "the vehicles (remove vehicle_ground_z_m)"
            )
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
    # Timeouts are bounded: a very long one would silently switch its failsafe off.
    stale_s: Annotated[float, Field(gt=0, le=5)] = 0.25  # box pose or vehicle state older than this: stop streaming
    heartbeat_timeout_s: Annotated[float, Field(gt=0, le=30)] = 1.5  # a vehicle silent this long has lost its link
    infeasible_ticks: Annotated[int, Field(ge=1)] = 50  # consecutive best-effort allocations
    cone_margin_deg: NonNegative = 5.0  # an allocated or measured cable angle this far outside its cone ...
    cone_ticks: Annotated[int, Field(ge=1)] = 25  # ... for this many ticks
    deviation_m: Positive = 0.3  # a vehicle this far from its reference (not following its setpoints) ...
    deviation_ticks: Annotated[int, Field(ge=1)] = 20  # ... for this many ticks
    descent_speed_mps: Positive = 0.7  # team descent of the box: PX4's MPC_LAND_SPEED (a lost vehicle lands at it)
    offboard_loss_action: Literal["land", "hold"] = "land"  # set as COM_OBL_RC_ACT in preflight
    # set as COM_OF_LOSS_T (PX4's range: 0-60 s): how long PX4 flies our last setpoint
    offboard_loss_timeout_s: Annotated[float, Field(gt=0, le=60)] = 0.5
    min_battery_pct: Annotated[float, Field(ge=0, le=100)] = 30.0
    connect_timeout_s: Annotated[float, Field(gt=0, le=600)] = 10.0
    # the whole mission (box clock, or wall clock if it stops): then a team descent; at most a day
    timeout_s: Annotated[float, Field(gt=0, le=86400)] = 300.0
    # a vehicle's thrust at [limits] thrust_max_norm this long: team descent
    saturation_s: Annotated[float, Field(gt=0, le=60)] = 0.5
    out_of_plane_m: Positive = 1.0  # a vehicle or the box this far north or south of its start: team descent
    # a flying vehicle's estimator without a horizontal or vertical position this long (SYS_STATUS,
    # ESTIMATOR_STATUS): it is lost, team descent without it
    estimator_loss_s: Annotated[float, Field(gt=0, le=10)] = 0.5
    lift_clearance_m: Positive = 0.2  # the box this far above its rest height by the end of the lift, or set down
    # after the stream stopped: how long to watch PX4's own failsafe take over
    failsafe_wait_s: Annotated[float, Field(gt=0, le=600)] = 5.0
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

    @field_validator("geofence_y_m", "geofence_z_m")
    @classmethod
    def _fence(cls, v: Vec2, info) -> Vec2:
        return _ordered(info.field_name, v)


TelemetryRate = Annotated[float, Field(ge=0, le=1000)]  # Hz, at most 1000 (the fastest control rate)


class TelemetryRatesConfig(Strict):
    """Publication rates in Hz of wall time (0: off); events and phase changes go out as they happen."""

    box_state: TelemetryRate = 50.0
    box_reference: TelemetryRate = 50.0
    wrench: TelemetryRate = 20.0
    tensions: TelemetryRate = 20.0
    estimates: TelemetryRate = 10.0
    vehicle_state: TelemetryRate = 20.0
    vehicle_setpoint: TelemetryRate = 20.0
    link_health: TelemetryRate = 2.0
    mission_phase: TelemetryRate = 2.0
    truth: TelemetryRate = 20.0  # the emulator's ground truth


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

    @field_validator("listen", "connect")
    @classmethod
    def _endpoint_syntax(cls, v: list[str]) -> list[str]:
        for endpoint in v:
            endpoint_port(endpoint)
        return v

    @field_validator("zenoh")
    @classmethod
    def _finite_values(cls, v: dict[str, Any]) -> dict[str, Any]:
        for key, value in v.items():
            if not _all_finite(value):
                raise ValueError(f"{key}: numbers must be finite")
        return v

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


class WindConfig(Strict):
    """A force on the box from t_s on; with duration_s a gust: the wind in force before it returns then."""

    kind: Literal["wind"]
    t_s: NonNegative
    force_W_N: Vec2 = Field(description="(y, z) in {W}, N")
    duration_s: Positive | None = None


EventConfig = Annotated[Union[MassStepConfig, InertiaStepConfig, WindConfig], Field(discriminator="kind")]


def _gust_problem(events: list, key: str) -> str | None:
    """A wind event that starts while a gust is blowing (what would blow after it is ambiguous)."""
    winds = sorted((e for e in events if e.kind == "wind"), key=lambda e: e.t_s)
    for a, b in zip(winds, winds[1:]):
        if a.duration_s is not None and b.t_s < a.t_s + a.duration_s:
            return f"{key}: a wind at {b.t_s:g} s starts during the gust of {a.t_s:g}-{a.t_s + a.duration_s:g} s"
    return None


def with_gust_ends(events: list) -> list:
    """``events`` in time order with each gust's end as a wind event of its own (no duration), back to
    the wind in force before the gust (zero if none): what a simulation applies."""
    out, steady = [], (0.0, 0.0)
    for e in sorted(events, key=lambda e: e.t_s):
        out.append(e)
        if e.kind != "wind":
            continue
        if e.duration_s is None:
            steady = tuple(e.force_W_N)
        else:
            out.append(e.model_copy(update={"t_s": e.t_s + e.duration_s, "force_W_N": steady, "duration_s": None}))
    return sorted(out, key=lambda e: e.t_s)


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
    px4_hil: Px4HilConfig = Px4HilConfig()
    links: LinksConfig = LinksConfig()
    mission: MissionConfig = MissionConfig()
    limits: LimitsConfig = LimitsConfig()
    telemetry: TelemetryConfig = TelemetryConfig()
    runs: list[RunConfig] = Field(min_length=1)
    events: list[EventConfig] = []

    @field_validator("events")
    @classmethod
    def _gusts(cls, v: list) -> list:
        if problem := _gust_problem(v, "events"):
            raise ValueError(problem)
        return v

    @model_validator(mode="after")
    def _contact_boxes(self):
        """The independent law's contact boxes must keep p1_y > p2_y (D stays full rank)."""
        a = self.adaptive
        if a is not None and a.contacts == "independent" and any(r.law == "adaptive" for r in self.runs):
            gap = self.model.p1_B_m[0] - self.model.p2_B_m[0]
            if not gap > 2 * a.contact_bounds_m:
                raise ValueError(
                    f"adaptive.contact_bounds_m {a.contact_bounds_m:g} m must be under half the model's "
                    f"contact spacing p1_y - p2_y = {gap:g} m (the boxes must keep p1_y > p2_y)"
                )
        return self

    @model_validator(mode="after")
    def _unique_run_names(self):
        names = [r.name for r in self.runs]
        if len(set(names)) != len(names):
            raise ValueError(f"runs: run names must be unique, got {names}")
        return self

    @model_validator(mode="after")
    def _realisable_rates(self):
        """The plant steps at 1 / physics_rate_hz: every period and delay must be whole steps of it."""
        dt = 1.0 / self.sim.physics_rate_hz
        gc = self.gcs or GcsConfig()
        if not _steps(1.0 / gc.control_rate_hz, dt):
            raise ValueError(
                f"gcs.control_rate_hz: {gc.control_rate_hz:g} Hz does not divide sim.physics_rate_hz "
                f"({self.sim.physics_rate_hz:g} Hz): its period must be a whole number of physics steps"
            )
        if not _steps(gc.delay_s, dt):
            raise ValueError(
                f"gcs.delay_s: {gc.delay_s:g} s is not a whole number of physics steps ({dt:g} s at "
                f"sim.physics_rate_hz {self.sim.physics_rate_hz:g})"
            )
        if self.vehicle is not None and not (
            self.vehicle.onboard_rate_hz <= self.sim.physics_rate_hz and _steps(1.0 / self.vehicle.onboard_rate_hz, dt)
        ):  # the plant would round it to whole steps without a word
            raise ValueError(
                f"vehicle.onboard_rate_hz: {self.vehicle.onboard_rate_hz:g} Hz does not divide "
                f"sim.physics_rate_hz ({self.sim.physics_rate_hz:g} Hz)"
            )
        e = self.emulator
        if e is not None and not _steps(e.lockstep_period_s, dt):
            raise ValueError(
                f"emulator.lockstep_period_s: {e.lockstep_period_s:g} s is not a whole number of physics steps"
            )
        return self

    def lockstep_problem(self) -> str | None:
        """Why this config cannot run in lockstep (``--lockstep``), or None: the emulator advances one
        lockstep period per setpoint from each vehicle, so it must be the GCS's control period."""
        e, gc = self.emulator or EmulatorConfig(), self.gcs or GcsConfig()
        if abs(e.lockstep_period_s * gc.control_rate_hz - 1.0) > 1e-6:
            return (
                f"emulator.lockstep_period_s: {e.lockstep_period_s:g} s must be the GCS's control period with "
                f"--lockstep (1 / gcs.control_rate_hz = {1.0 / gc.control_rate_hz:g} s): lockstep advances one "
                "period per setpoint"
            )
        return None

    @model_validator(mode="after")
    def _distinct_ports(self):
        """No two bound ports alike (the emulator's and the GCS's on this machine), nor the QGC port among them."""
        named = dict(self.emulator.bind_ports()) if self.emulator is not None else {}
        named.update(self.links.gcs_bind_ports(self.emulator))
        seen: dict[int, str] = {}
        for name, port in named.items():
            if port in seen:
                raise ValueError(f"{name}: port {port} is also {seen[port]} (bound ports must all differ)")
            seen[port] = name
        if self.emulator is not None and self.emulator.gcs_send_port in seen:
            port = self.emulator.gcs_send_port
            raise ValueError(f"emulator.gcs_send_port: port {port} is also {seen[port]} (a bound port)")
        return self


def _check_host(u) -> None:
    """A network URL's host must look like a host name or an IP address (resolved only when opened)."""
    if u.kind != "serial" and not HOST.fullmatch(u.host):
        raise ValueError(f"{u.host!r} is not a host name or IP address")


LABEL = r"[A-Za-z0-9](?:[A-Za-z0-9-]{0,61}[A-Za-z0-9])?"
HOST = re.compile(rf"(?=[^\[].{{0,252}}$){LABEL}(?:\.{LABEL})*|\[[0-9A-Fa-f:.]+\]")  # a name, IPv4 or [IPv6]
ENDPOINT = re.compile(r"(?P<proto>[a-z0-9]+)/(?P<host>[^\s/]+):(?P<port>[0-9]{1,5})(?P<rest>[#?].*)?")


def endpoint_port(endpoint: str) -> int:
    """The port of a Zenoh endpoint ``PROTO/HOST:PORT``; ValueError naming what is accepted."""
    m = ENDPOINT.fullmatch(endpoint)
    if m is None or not 1 <= int(m["port"]) <= 65535:
        raise ValueError(f"{endpoint!r}: expected PROTO/HOST:PORT with a port 1-65535, e.g. tcp/127.0.0.1:7447")
    return int(m["port"])


def _all_finite(v: Any) -> bool:
    if isinstance(v, float):
        return math.isfinite(v)
    if isinstance(v, dict):
        return all(_all_finite(x) for x in v.values())
    if isinstance(v, (list, tuple)):
        return all(_all_finite(x) for x in v)
    return True


EVENT_KINDS = ("mass_step", "inertia_step", "wind")


def _location(err: dict) -> str:
    parts = [str(p) for p in err.get("loc", ()) if not (isinstance(p, str) and p.endswith("Config"))]
    # Drop the discriminator tags pydantic inserts for tagged unions.
    parts = [
        p for p in parts if p not in ("circle", "setpoint", "figure_eight", "minimum_jerk", "waypoints") + EVENT_KINDS
    ]
    return ".".join(parts) or "(top level)"


def load_config(path: str | Path) -> ExperimentConfig:
    """Read and validate one experiment file; raises ConfigError with a one-line message."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a directory, not a config file") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a text file (not UTF-8)") from None
    except OSError as e:
        raise ConfigError(f"{path}: cannot read: {e.strerror or e}") from None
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
        msg = first["msg"].removeprefix("Value error, ")
        if where == "(top level)" and ": " in msg:
            where, msg = msg.split(": ", 1)  # a cross-field rule names its key first
    others = len(errors) - 1
    return f"{where}: {msg}" + (f" (and {others} more)" if others else "")
