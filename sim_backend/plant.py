"""Full planar plant: the box, four quadrotors with onboard PX4-style attitude control, two wrapped
cables with friction-cone contacts, and the ground. Pure: no I/O, time is simulated.

Layout. Vehicles 1 and 3 (index 0, 2) are robot 1's front and back quadrotors, 2 and 4 (index 1, 3)
robot 2's. Robot i's cable runs from its front vehicle down to the front end of its contact edge,
along the edge (the box depth, along x), and up to its back vehicle; the vehicles fly beyond the edge
ends by ``x_offset_m`` so that the two robots' cables do not meet in 3D. One tension acts along the
whole cable: a tension-only spring-damper on the total stretch.

Contacts. Each cable presses into one box edge (a corner of the y-z cross-section). It holds while
its pull on the box, in {B}, lies inside the edge's cone (the normal cone of the corner, widened by
the friction angle). Outside, the cable slips: at a corner the face it is pulled along ends at once,
so it runs off the edge and comes free (an event); from then on it exerts no force and the box falls.

Integration. Velocity Verlet at a fixed step (half kick, drift, forces, half kick), one force
evaluation per step: symplectic and second order, so for the stiff cable (about 400 rad/s on the box)
it is stable at 1 kHz and the energy of an undamped oscillation stays within a few per cent without
drift. Damping forces use the half-step velocities. Ground friction is applied as a velocity impulse
capped by mu N dt, which gives exact stiction instead of the creep of a smoothed friction law. The onboard
attitude controller runs at its own rate with zero-order hold; motors follow a first-order lag.

Who flies. Each vehicle is flown onboard (the planar attitude loop above, its north fixed beyond its
edge's end) or, after ``fly_externally(j)``, by the caller: ``set_thrust`` gives its thrust and axis
in 3-D before each step (sim_backend/quadrotor_team.py does so from four rigid bodies flown by rotor
commands, e.g. PX4's over HIL), and the plant moves it in 3-D on its 3-D cable segments.
``vehicle_3d`` reads its position, velocity, acceleration (W: north, y, z) and gear contact. The box
stays planar; ``box_constraint`` reports what holds it there (plant_kernel's docstring).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from gcs.core.control.vehicles import planar_free_length_m
from gcs.core.frames import q_ned_frd_to_planar_angle
from gcs.core.thrust import ThrustModel
from gcs.core.types import BoxState, VehicleSetpoint, VehicleState
from sim_backend import plant_kernel as K
from sim_backend.plant_jit import run as run_kernel

ROBOT_OF_VEHICLE = (0, 1, 0, 1)  # vehicle index -> robot index
VEHICLES_OF_ROBOT = ((0, 2), (1, 3))  # robot index -> (front, back) vehicle indices


# The defaults live in gcs.config (VehicleConfig, CablesConfig, PlantConfig, BoxConfig) alone:
# sim_backend.experiments.plant_params_of fills every field below that a config key sets. The only
# defaults kept here are physical constants that no config key sets.


@dataclass(frozen=True)
class VehicleParams:
    """One quadrotor and its onboard attitude controller (PX4's structure, physical units)."""

    mass_kg: float
    inertia_kgm2: float  # about the roll axis
    thr_hover: float  # MPC_THR_HOVER
    motor_tau_s: float  # first-order lag of collective thrust and torque
    torque_max_Nm: float
    mc_roll_p: float  # MC_ROLL_P: attitude error (rad) -> rate setpoint (rad/s)
    rate_max_radps: float  # MC_ROLLRATE_MAX
    rate_bandwidth_radps: float  # rate P as torque = J * this * rate error
    rate_integral_per_s2: float  # rate I as torque = J * this * integral of rate error
    onboard_rate_hz: float
    gear_height_m: float = 0.1  # landing gear below the centre of mass (kept: no config key sets it)


@dataclass(frozen=True)
class CableParams:
    length_m: float
    stiffness_Npm: float
    damping_Nspm: float
    x_offset_m: float  # vehicles' |x| beyond the edge ends


@dataclass(frozen=True)
class ContactParams:
    """Where a cable presses into the box, in {B} (origin at the centre of mass), and its cone."""

    p_B_m: tuple[float, float]
    edge_cone_deg: tuple[float, float]  # normal cone of the corner, e.g. (90, 180) bottom-right


@dataclass(frozen=True)
class PlantParams:
    box_mass_kg: float
    box_inertia_kgm2: float
    box_height_m: float
    box_depth_m: float  # edge length along x, traversed by each cable
    contacts: tuple[ContactParams, ContactParams]
    cables: tuple[CableParams, CableParams]
    vehicles: tuple[VehicleParams, VehicleParams, VehicleParams, VehicleParams]
    friction_angle_deg: float
    gravity_mps2: float
    ground_z_m: float
    ground_friction: float
    # Kept: the ground's penalty contact, which no config key sets.
    ground_stiffness_Npm: float = 2e4
    ground_damping_Nspm: float = 40.0

    def free_length_m(self, robot: int) -> float:
        """Planar distance from contact to each vehicle of a taut, unstretched cable."""
        c = self.cables[robot]
        return planar_free_length_m(c.length_m, self.box_depth_m, c.x_offset_m)


@dataclass
class PlantState:
    """The plant's state as given to ``Plant``, which copies it; ``Plant.state`` reads the same fields."""

    t_s: float
    box: list[float]  # y, z, theta, vy, vz, omega
    vehicles: list[list[float]]  # per vehicle: y, z, phi, vy, vz, omega, force_N, torque_Nm
    attached: list[bool] = field(default_factory=lambda: [True, True])
    contact_p_B_m: list[tuple[float, float]] = field(default_factory=list)
    tension_N: list[float] = field(default_factory=lambda: [0.0, 0.0])
    pull_angle_B_deg: list[float] = field(default_factory=lambda: [math.nan, math.nan])


@dataclass(frozen=True)
class Vehicle3D:
    """One vehicle in 3-D, in W (north, y east, z up), at the plant's latest step. The acceleration is
    that of the step's final force evaluation (thrust, cable, gravity, gear normal force; ground
    friction, an impulse, is not in it): an accelerometer measures it minus gravity."""

    t_s: float
    p_W_m: tuple[float, float, float]
    v_W_mps: tuple[float, float, float]
    a_W_mps2: tuple[float, float, float]
    gear_normal_N: float  # the ground's push on the landing gear, 0 in the air

    @property
    def on_ground(self) -> bool:
        return self.gear_normal_N > 0.0


@dataclass(frozen=True)
class BoxConstraint:
    """What holds the planar box in its plane: the cables' net north force on it (N) and their moments
    about the axes through its centre of mass along W y (east) and W z (up), right-handed about each
    (N m), at the latest step; and the largest magnitude of each so far."""

    north_force_N: float
    moment_y_Nm: float
    moment_z_Nm: float
    max_north_force_N: float
    max_moment_y_Nm: float
    max_moment_z_Nm: float


class LiveState:
    """``Plant.state``: PlantState's fields, read from the plant's state array whenever asked (so it
    follows the plant as it steps). Read-only: each read gives new lists of Python floats."""

    __slots__ = ("_contacts", "_m", "_vehicles")

    def __init__(self, s: np.ndarray, contacts: list[tuple[float, float]]):
        self._m, self._contacts = memoryview(s), contacts
        self._vehicles = s[K.VEHICLES : K.VEHICLES + 4 * K.VEHICLE_SIZE].reshape(4, K.VEHICLE_SIZE)

    @property
    def t_s(self) -> float:
        return self._m[K.T_S]

    @property
    def box(self) -> list[float]:
        return self._m[K.BOX : K.BOX + 6].tolist()

    @property
    def vehicles(self) -> list[list[float]]:
        return self._vehicles.tolist()

    @property
    def attached(self) -> list[bool]:
        return [a != 0.0 for a in self._m[K.ATTACHED : K.ATTACHED + 2].tolist()]

    @property
    def contact_p_B_m(self) -> list[tuple[float, float]]:
        return list(self._contacts)

    @property
    def tension_N(self) -> list[float]:
        return self._m[K.TENSION_N : K.TENSION_N + 2].tolist()

    @property
    def pull_angle_B_deg(self) -> list[float]:
        return self._m[K.PULL_ANGLE_B_DEG : K.PULL_ANGLE_B_DEG + 2].tolist()


# Where the arrays of the measured values sit in the state: box position and velocity, then each vehicle's.
_MEASURED_ROWS = np.array(
    [[K.BOX, K.BOX + 1], [K.BOX + 3, K.BOX + 4]]
    + [[b + o, b + o + 1] for b in range(K.VEHICLES, K.VEHICLES + 4 * K.VEHICLE_SIZE, K.VEHICLE_SIZE) for o in (0, 3)]
)


def _onboard_field(offset: int, doc: str) -> property:
    return property(lambda ob: ob._m[ob._at + offset], lambda ob, v: ob._m.__setitem__(ob._at + offset, v), doc=doc)


class Onboard:
    """Per-vehicle onboard controller state and its held outputs (in the plant's state array)."""

    __slots__ = ("_at", "_m", "_setpoint")

    def __init__(self, s: np.ndarray, vehicle: int):
        self._m, self._at, self._setpoint = memoryview(s), K.ONBOARD + K.ONBOARD_SIZE * vehicle, None

    @property
    def setpoint(self) -> VehicleSetpoint | None:
        return self._setpoint

    @setpoint.setter
    def setpoint(self, sp: VehicleSetpoint | None) -> None:
        self._setpoint = sp
        self._m[self._at + K.HAS_SETPOINT] = 0.0 if sp is None else 1.0

    tilt_sp_rad = _onboard_field(K.TILT_SP_RAD, "decoded from the setpoint once, when it arrives")
    force_sp_N = _onboard_field(K.FORCE_SP_N, "the setpoint's thrust in newtons")
    rate_integral = _onboard_field(K.RATE_INTEGRAL, "rate PI's integral, rad")
    force_cmd_N = _onboard_field(K.FORCE_CMD_N, "held collective thrust command, N")
    torque_cmd_Nm = _onboard_field(K.TORQUE_CMD_NM, "held roll torque command, N m")
    thrust_scale = _onboard_field(K.THRUST_SCALE, "1, or 0 after a motor loss event")


class Plant:
    """The whole plant: ``step()`` advances one fixed step; setpoints come in as MAVLink carries them.

    Its state lives in one float64 array that the inner loop (sim_backend/plant_kernel.py, compiled
    by sim_backend/plant_jit.py when numba is there) advances in place; ``state`` and ``onboard``
    read and write it.
    """

    def __init__(self, params: PlantParams, state: PlantState, dt_s: float = 1e-3):
        self.params, self.dt_s = params, dt_s
        self._kernel = run_kernel  # run(steps, initial, state, constants) -> slips
        self._s = s = np.zeros(K.STATE_SIZE)
        # The same floats through a memoryview, for Python: its items are Python floats, and reading
        # or writing one costs a fraction of what an ndarray's does.
        self._m = memoryview(s)
        self._c = np.zeros(K.CONSTS_SIZE)
        s[K.T_S] = state.t_s
        s[K.BOX : K.BOX + 6] = state.box
        s[K.VEHICLES : K.VEHICLES + 4 * K.VEHICLE_SIZE] = [x for v in state.vehicles for x in v]
        s[K.ATTACHED : K.ATTACHED + 2] = state.attached
        s[K.TENSION_N : K.TENSION_N + 2] = state.tension_N
        s[K.PULL_ANGLE_B_DEG : K.PULL_ANGLE_B_DEG + 2] = state.pull_angle_B_deg
        s[K.SLIP_T_S : K.SLIP_T_S + 2] = math.nan
        contacts = list(state.contact_p_B_m) or [c.p_B_m for c in params.contacts]
        self.state = LiveState(s, contacts)
        self.thrust = [ThrustModel(v.mass_kg, v.thr_hover, params.gravity_mps2) for v in params.vehicles]
        self.onboard = [Onboard(s, j) for j in range(4)]
        self._measured_at = -1.0  # the step of _measured
        self.events: list[tuple[float, str]] = []
        self.external_force_W_N = (0.0, 0.0)  # wind on the box
        self.mass_kg = params.box_mass_kg
        c = self._c
        c[K.DT_S], c[K.GRAVITY], c[K.BOX_INERTIA] = dt_s, params.gravity_mps2, params.box_inertia_kgm2
        c[K.GROUND_Z], c[K.GROUND_K], c[K.GROUND_C] = (
            params.ground_z_m,
            params.ground_stiffness_Npm,
            params.ground_damping_Nspm,
        )
        c[K.GROUND_MU] = params.ground_friction
        (p1y, p1z), (p2y, p2z) = (cp.p_B_m for cp in params.contacts)
        h = params.box_height_m
        corners_B = ((p1y, p1z), (p2y, p2z), (p1y, p1z + h), (p2y, p2z + h))
        c[K.CORNERS_B : K.CORNERS_B + 8] = [x for corner in corners_B for x in corner]
        # No corner is lower than this below the centre of mass, whatever the angle (1 um spare
        # for rounding): above it the ground cannot touch the box.
        c[K.CORNER_REACH] = max(math.hypot(by, bz) for by, bz in corners_B) + 1e-6
        phi = math.radians(params.friction_angle_deg)
        for i, (cb, cp, p_B) in enumerate(zip(params.cables, params.contacts, contacts)):
            lo, hi = math.radians(cp.edge_cone_deg[0]) - phi, math.radians(cp.edge_cone_deg[1]) + phi
            b = K.CABLES + K.CABLE_SIZE * i
            c[b : b + K.CABLE_SIZE] = (
                cb.stiffness_Npm,
                cb.damping_Nspm,
                cb.length_m - params.box_depth_m,
                0.5 * (lo + hi),
                0.5 * (hi - lo),
                *p_B,
            )
        c[K.HALF_DEPTH] = 0.5 * params.box_depth_m
        for j in range(4):  # onboard-flown vehicles stay at this north, beyond their edge's end
            x = 0.5 * params.box_depth_m + params.cables[ROBOT_OF_VEHICLE[j]].x_offset_m
            s[K.EXTERNAL + K.EXTERNAL_SIZE * j + K.X_M] = x if j < 2 else -x
        self._refresh_constants()
        for j, vs in enumerate(state.vehicles):  # motors start at whatever force the state holds
            ob = self.onboard[j]
            ob.force_cmd_N, ob.torque_cmd_Nm, ob.thrust_scale = vs[6], vs[7], 1.0
        self._run(0, initial=True)  # the accelerations the first half kick needs

    @property
    def mass_kg(self) -> float:
        return self._m[K.BOX_MASS_KG]

    @mass_kg.setter
    def mass_kg(self, mass_kg: float) -> None:
        self._m[K.BOX_MASS_KG] = mass_kg

    @property
    def external_force_W_N(self) -> tuple[float, float]:
        return tuple(self._m[K.WIND_W_N : K.WIND_W_N + 2].tolist())

    @external_force_W_N.setter
    def external_force_W_N(self, force_W_N: tuple[float, float]) -> None:
        self._s[K.WIND_W_N : K.WIND_W_N + 2] = force_W_N

    # -- inputs ------------------------------------------------------------------------------
    def set_setpoint(self, vehicle: int, setpoint: VehicleSetpoint) -> None:
        # What Onboard's setters do, written directly: four calls per control tick.
        self.onboard[vehicle]._setpoint = setpoint
        m, b = self._m, K.ONBOARD + K.ONBOARD_SIZE * vehicle
        m[b + K.HAS_SETPOINT] = 1.0
        m[b + K.TILT_SP_RAD] = q_ned_frd_to_planar_angle(setpoint.q_NED_FRD)
        m[b + K.FORCE_SP_N] = self.thrust[vehicle].to_newtons(setpoint.thrust_norm)

    def clear_setpoint(self, vehicle: int) -> None:
        """Motors off (disarmed)."""
        ob = self.onboard[vehicle]
        ob.setpoint, ob.force_sp_N, ob.rate_integral = None, 0.0, 0.0

    def set_vehicle_param(self, vehicle: int, **changes) -> None:
        """Change one vehicle's parameters at run time (e.g. MC_ROLL_P set over MAVLink)."""
        vehicles = list(self.params.vehicles)
        vehicles[vehicle] = dataclasses.replace(vehicles[vehicle], **changes)
        self.params = dataclasses.replace(self.params, vehicles=tuple(vehicles))
        self._refresh_constants()

    def set_mass(self, mass_kg: float) -> None:
        self.mass_kg = mass_kg
        self.events.append((self.state.t_s, f"box mass -> {mass_kg:g} kg"))

    def lose_thrust(self, vehicle: int) -> None:
        self.onboard[vehicle].thrust_scale = 0.0
        self.events.append((self.state.t_s, f"vehicle {vehicle + 1} lost thrust"))

    def set_wind(self, force_W_N: tuple[float, float]) -> None:
        self.external_force_W_N = force_W_N
        self.events.append((self.state.t_s, f"wind on box {force_W_N[0]:+.2f}, {force_W_N[1]:+.2f} N"))

    # -- vehicles flown externally (e.g. by PX4 over HIL, through sim_backend/quadrotor.py) ---------
    def fly_externally(self, vehicle: int) -> None:
        """From now on ``vehicle`` is flown by the caller: ``set_thrust`` before each step gives its
        thrust; its onboard loop, motor lag and attitude integration stop. It starts with its present
        thrust along its planar thrust axis, no north velocity."""
        m, e = self._m, K.EXTERNAL + K.EXTERNAL_SIZE * vehicle
        if m[e + K.FLOWN_EXTERNALLY] != 0.0:
            return
        v = K.VEHICLES + K.VEHICLE_SIZE * vehicle
        phi, force_N = m[v + 2], m[v + 6]
        m[e + K.FLOWN_EXTERNALLY] = 1.0
        m[e + K.THRUST_N], m[e + K.B3_X], m[e + K.B3_Y], m[e + K.B3_Z] = force_N, 0.0, -math.sin(phi), math.cos(phi)
        m[v + 7] = 0.0  # no onboard torque
        self._run(0, initial=True)  # this step's accelerations with the vehicle's own forces

    def flown_externally(self, vehicle: int) -> bool:
        return self._m[K.EXTERNAL + K.EXTERNAL_SIZE * vehicle + K.FLOWN_EXTERNALLY] != 0.0

    def set_thrust(
        self, vehicle: int, force_N: float, b3_W: tuple[float, float, float], roll_rate_radps: float = 0.0
    ) -> None:
        """Thrust of an externally flown vehicle for the next steps: magnitude (N, >= 0) along ``b3_W``
        (W: north, y, z; normalized here). Also writes its reported planar tilt phi (the roll of b3 in
        the y-z plane) and ``roll_rate_radps`` as its rate. The held acceleration of the current step
        takes the new thrust, so that the next step's first half kick uses it."""
        m, e = self._m, K.EXTERNAL + K.EXTERNAL_SIZE * vehicle
        if m[e + K.FLOWN_EXTERNALLY] == 0.0:
            raise ValueError(f"vehicle {vehicle + 1} is flown onboard: call fly_externally first")
        bx, by, bz = (float(b) for b in b3_W)
        norm = math.sqrt(bx * bx + by * by + bz * bz)
        if not (math.isfinite(force_N) and force_N >= 0.0 and math.isfinite(norm) and norm > 1e-9):
            raise ValueError(f"vehicle {vehicle + 1}: thrust {force_N!r} N along {b3_W!r} is not a thrust")
        bx, by, bz = bx / norm, by / norm, bz / norm
        old = m[e + K.THRUST_N]
        mass = self.params.vehicles[vehicle].mass_kg
        a = K.ACC + 3 + 3 * vehicle
        m[e + K.AX_MPS2] += (force_N * bx - old * m[e + K.B3_X]) / mass
        m[a] += (force_N * by - old * m[e + K.B3_Y]) / mass
        m[a + 1] += (force_N * bz - old * m[e + K.B3_Z]) / mass
        m[e + K.THRUST_N], m[e + K.B3_X], m[e + K.B3_Y], m[e + K.B3_Z] = force_N, bx, by, bz
        v = K.VEHICLES + K.VEHICLE_SIZE * vehicle
        m[v + 2], m[v + 5], m[v + 6] = math.atan2(-by, bz), roll_rate_radps, force_N

    def vehicle_3d(self, vehicle: int) -> Vehicle3D:
        """Vehicle ``vehicle``'s position, velocity and acceleration in W (north, y, z) and gear contact."""
        m, e = self._m, K.EXTERNAL + K.EXTERNAL_SIZE * vehicle
        v, a = K.VEHICLES + K.VEHICLE_SIZE * vehicle, K.ACC + 3 + 3 * vehicle
        return Vehicle3D(
            m[K.T_S],
            (m[e + K.X_M], m[v], m[v + 1]),
            (m[e + K.VX_MPS], m[v + 3], m[v + 4]),
            (m[e + K.AX_MPS2], m[a], m[a + 1]),
            m[e + K.GEAR_NORMAL_N],
        )

    def gear_normal_N(self, vehicle: int) -> float:
        """The ground's push on the vehicle's gear at the latest step (N; 0 in the air)."""
        return self._m[K.EXTERNAL + K.EXTERNAL_SIZE * vehicle + K.GEAR_NORMAL_N]

    def box_constraint(self) -> BoxConstraint:
        """The forces and moments that keep the box planar (see plant_kernel's docstring)."""
        return BoxConstraint(*self._m[K.CONSTRAINT : K.CONSTRAINT + 6].tolist())

    # -- outputs -----------------------------------------------------------------------------
    def box_state(self) -> BoxState:
        return self.measured()[0]

    def vehicle_state(self, j: int) -> VehicleState:
        return self.measured()[1 + j]

    def measured(self) -> tuple[BoxState, VehicleState, VehicleState, VehicleState, VehicleState]:
        """The box's and the four vehicles' states at this step, in one call."""
        return self._measured if self._m[K.STEPS] == self._measured_at else self._measure()

    def _measure(self) -> tuple:
        """The box's and vehicles' states at this step, built at its first measurement (immutable: shared
        by every later one): their arrays are rows of one read-only copy of the state."""
        frozen = self._s[_MEASURED_ROWS]
        frozen.setflags(write=False)
        rows, f = list(frozen), self._m[: K.T_S + 1].tolist()
        t, phi = f[K.T_S], K.VEHICLES + 2  # where vehicle 0's phi is; its omega is 3 floats on
        self._measured = (
            BoxState.from_rows(t, rows[0], f[K.BOX + 2], rows[1], f[K.BOX + 5]),
            *(
                VehicleState.from_rows(
                    t, rows[2 + 2 * j], rows[3 + 2 * j], f[phi + K.VEHICLE_SIZE * j], f[phi + 3 + K.VEHICLE_SIZE * j]
                )
                for j in range(4)
            ),
        )
        self._measured_at = self._m[K.STEPS]
        return self._measured

    def snapshot(self) -> np.ndarray:
        """A copy of the whole state as one array; ``snapshot_fields`` names the parts of stacked copies."""
        return self._s.copy()

    # -- dynamics ----------------------------------------------------------------------------
    def _refresh_constants(self) -> None:
        """The per-vehicle constants the loop reads (rebuilt when a parameter changes); see plant_kernel."""
        dt = self.dt_s
        self.onboard_every = [max(1, round(1.0 / (v.onboard_rate_hz * dt))) for v in self.params.vehicles]
        for j, (n, v) in enumerate(zip(self.onboard_every, self.params.vehicles)):
            b = K.VEHICLE_CONSTS + K.VEHICLE_CONSTS_SIZE * j
            self._c[b : b + K.VEHICLE_CONSTS_SIZE] = (
                n,
                n * dt,
                v.mc_roll_p,
                v.rate_max_radps,
                v.rate_bandwidth_radps,
                v.rate_integral_per_s2,
                v.torque_max_Nm,
                v.mass_kg,
                v.inertia_kgm2,
                v.gear_height_m,
                dt / v.motor_tau_s,
            )

    def step(self) -> None:
        """Advance by one step of ``dt_s`` (velocity Verlet: kick, drift, forces, kick)."""
        self._run(1)

    def advance(self, steps: int) -> None:
        """Advance by ``steps`` steps of ``dt_s``: ``step()`` repeated, in one loop."""
        self._run(steps)

    def _run(self, steps: int, initial: bool = False) -> None:
        if self._kernel(steps, initial, self._s, self._c):
            self._log_slips()

    def _log_slips(self) -> None:
        """An event for each cable the last call let slip, in the order they slipped."""
        m = self._m
        for t, i in sorted((m[K.SLIP_T_S + i], i) for i in range(2) if not math.isnan(m[K.SLIP_T_S + i])):
            m[K.SLIP_T_S + i] = math.nan
            pull_deg = m[K.PULL_ANGLE_B_DEG + i]
            self.events.append((t, f"cable {i + 1} slipped off its edge (pull {pull_deg:.1f} deg in B) and came free"))


def snapshot_fields(snapshots: np.ndarray) -> dict[str, np.ndarray]:
    """Views of ``Plant.snapshot()`` copies stacked as rows (n, size): ``t_s`` (n,), ``box`` (n, 6: y, z,
    theta, vy, vz, omega), ``vehicles`` (n, 4, 8: as ``PlantState.vehicles``), ``north_m`` (n, 4: each
    vehicle's north, m), ``tension_N``,
    ``pull_angle_B_deg`` and ``attached`` (n, 2: 1.0 or 0.0), ``box_mass_kg`` (n,), ``tilt_sp_rad`` (n, 4)."""
    n = len(snapshots)
    onboard = snapshots[:, K.ONBOARD : K.ONBOARD + 4 * K.ONBOARD_SIZE].reshape(n, 4, K.ONBOARD_SIZE)
    return {
        "t_s": snapshots[:, K.T_S],
        "box": snapshots[:, K.BOX : K.BOX + 6],
        "vehicles": snapshots[:, K.VEHICLES : K.VEHICLES + 4 * K.VEHICLE_SIZE].reshape(n, 4, K.VEHICLE_SIZE),
        "north_m": snapshots[:, K.EXTERNAL + K.X_M : K.EXTERNAL + 4 * K.EXTERNAL_SIZE : K.EXTERNAL_SIZE],
        "tension_N": snapshots[:, K.TENSION_N : K.TENSION_N + 2],
        "pull_angle_B_deg": snapshots[:, K.PULL_ANGLE_B_DEG : K.PULL_ANGLE_B_DEG + 2],
        "attached": snapshots[:, K.ATTACHED : K.ATTACHED + 2],
        "box_mass_kg": snapshots[:, K.BOX_MASS_KG],
        "tilt_sp_rad": onboard[:, :, K.TILT_SP_RAD],
    }


def with_vehicle_params(params: PlantParams, **changes) -> PlantParams:
    """The same plant with every vehicle's parameters changed (e.g. ``mc_roll_p=6.5``)."""
    return dataclasses.replace(params, vehicles=tuple(dataclasses.replace(v, **changes) for v in params.vehicles))
