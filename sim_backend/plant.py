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
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from gcs.frames import q_ned_frd_to_planar_angle
from gcs.thrust import ThrustModel
from gcs.types import BoxState, VehicleSetpoint, VehicleState

ROBOT_OF_VEHICLE = (0, 1, 0, 1)  # vehicle index -> robot index
VEHICLES_OF_ROBOT = ((0, 2), (1, 3))  # robot index -> (front, back) vehicle indices


@dataclass(frozen=True)
class VehicleParams:
    """One quadrotor and its onboard attitude controller (PX4's structure, physical units)."""

    mass_kg: float = 0.5
    inertia_kgm2: float = 0.005  # about the roll axis
    thr_hover: float = 0.5  # MPC_THR_HOVER
    motor_tau_s: float = 0.025  # first-order lag of collective thrust and torque
    torque_max_Nm: float = 1.0
    mc_roll_p: float = 12.0  # MC_ROLL_P: attitude error (rad) -> rate setpoint (rad/s)
    rate_max_radps: float = math.radians(220.0)  # MC_ROLLRATE_MAX
    rate_bandwidth_radps: float = 60.0  # rate P as torque = J * this * rate error
    rate_integral_per_s2: float = 100.0  # rate I as torque = J * this * integral of rate error
    onboard_rate_hz: float = 500.0
    gear_height_m: float = 0.1  # landing gear below the centre of mass


@dataclass(frozen=True)
class CableParams:
    length_m: float = 2.5
    stiffness_Npm: float = 2000.0
    damping_Nspm: float = 10.0
    x_offset_m: float = 0.0  # vehicles' |x| beyond the edge ends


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
    friction_angle_deg: float = 0.0
    gravity_mps2: float = 9.81
    ground_z_m: float = 0.0
    ground_stiffness_Npm: float = 2e4
    ground_damping_Nspm: float = 40.0
    ground_friction: float = 0.6

    def free_length_m(self, robot: int) -> float:
        """Planar distance from contact to each vehicle of a taut, unstretched cable."""
        c = self.cables[robot]
        seg = 0.5 * (c.length_m - self.box_depth_m)
        return math.sqrt(max(seg * seg - c.x_offset_m * c.x_offset_m, 0.0))


@dataclass
class PlantState:
    """Mutable state of the plant. Lists of floats, so the step stays fast."""

    t_s: float
    box: list[float]  # y, z, theta, vy, vz, omega
    vehicles: list[list[float]]  # per vehicle: y, z, phi, vy, vz, omega, force_N, torque_Nm
    attached: list[bool] = field(default_factory=lambda: [True, True])
    contact_p_B_m: list[tuple[float, float]] = field(default_factory=list)
    tension_N: list[float] = field(default_factory=lambda: [0.0, 0.0])
    pull_angle_B_deg: list[float] = field(default_factory=lambda: [math.nan, math.nan])


@dataclass
class Onboard:
    """Per-vehicle onboard controller state and its held outputs."""

    setpoint: VehicleSetpoint | None = None
    tilt_sp_rad: float = 0.0  # decoded from the setpoint once, when it arrives
    force_sp_N: float = 0.0
    rate_integral: float = 0.0
    force_cmd_N: float = 0.0
    torque_cmd_Nm: float = 0.0
    thrust_scale: float = 1.0  # 0 after a motor loss event


class Plant:
    """The whole plant: ``step()`` advances one fixed step; setpoints come in as MAVLink carries them."""

    def __init__(self, params: PlantParams, state: PlantState, dt_s: float = 1e-3):
        self.params, self.state, self.dt_s = params, state, dt_s
        if not state.contact_p_B_m:
            state.contact_p_B_m = [c.p_B_m for c in params.contacts]
        self.thrust = [ThrustModel(v.mass_kg, v.thr_hover, params.gravity_mps2) for v in params.vehicles]
        self.onboard = [Onboard() for _ in range(4)]
        self.onboard_every = [max(1, round(1.0 / (v.onboard_rate_hz * dt_s))) for v in params.vehicles]
        self.events: list[tuple[float, str]] = []
        self.external_force_W_N = (0.0, 0.0)  # wind on the box
        self.mass_kg = params.box_mass_kg
        self._k = 0
        self._box_normal_N = 0.0
        (p1y, p1z), (p2y, p2z) = (cp.p_B_m for cp in params.contacts)
        h = params.box_height_m
        self._corners_B = ((p1y, p1z), (p2y, p2z), (p1y, p1z + h), (p2y, p2z + h))
        phi = math.radians(params.friction_angle_deg)
        cones = [(math.radians(c.edge_cone_deg[0]) - phi, math.radians(c.edge_cone_deg[1]) + phi) for c in params.contacts]
        self._cone_mid_half = [(0.5 * (lo + hi), 0.5 * (hi - lo)) for lo, hi in cones]
        # Per cable: stiffness, damping, x offset squared, rest length of its two free segments, vehicles.
        self._cable_consts = [
            (cb.stiffness_Npm, cb.damping_Nspm, cb.x_offset_m**2, cb.length_m - params.box_depth_m, *VEHICLES_OF_ROBOT[i])
            for i, cb in enumerate(params.cables)
        ]
        self._vehicle_consts = [(v.mass_kg, v.inertia_kgm2, v.gear_height_m, 0.0, v.motor_tau_s) for v in params.vehicles]
        for j, vs in enumerate(state.vehicles):  # motors start at whatever force the state holds
            self.onboard[j].force_cmd_N, self.onboard[j].torque_cmd_Nm = vs[6], vs[7]
        self._acc = self._accelerations()  # also sets the initial tensions

    # -- inputs ------------------------------------------------------------------------------
    def set_setpoint(self, vehicle: int, setpoint: VehicleSetpoint) -> None:
        ob = self.onboard[vehicle]
        ob.setpoint = setpoint
        ob.tilt_sp_rad = q_ned_frd_to_planar_angle(setpoint.q_NED_FRD)
        ob.force_sp_N = self.thrust[vehicle].to_newtons(setpoint.thrust_norm)

    def clear_setpoint(self, vehicle: int) -> None:
        """Motors off (disarmed)."""
        ob = self.onboard[vehicle]
        ob.setpoint, ob.force_sp_N, ob.rate_integral = None, 0.0, 0.0

    def set_vehicle_param(self, vehicle: int, **changes) -> None:
        """Change one vehicle's parameters at run time (e.g. MC_ROLL_P set over MAVLink)."""
        vehicles = list(self.params.vehicles)
        vehicles[vehicle] = dataclasses.replace(vehicles[vehicle], **changes)
        self.params = dataclasses.replace(self.params, vehicles=tuple(vehicles))

    def set_mass(self, mass_kg: float) -> None:
        self.mass_kg = mass_kg
        self.events.append((self.state.t_s, f"box mass -> {mass_kg:g} kg"))

    def lose_thrust(self, vehicle: int) -> None:
        self.onboard[vehicle].thrust_scale = 0.0
        self.events.append((self.state.t_s, f"vehicle {vehicle + 1} lost thrust"))

    def set_wind(self, force_W_N: tuple[float, float]) -> None:
        self.external_force_W_N = force_W_N
        self.events.append((self.state.t_s, f"wind on box {force_W_N[0]:+.2f}, {force_W_N[1]:+.2f} N"))

    # -- outputs -----------------------------------------------------------------------------
    def box_state(self) -> BoxState:
        b = self.state.box
        return BoxState(self.state.t_s, (b[0], b[1]), b[2], (b[3], b[4]), b[5])

    def vehicle_state(self, j: int) -> VehicleState:
        v = self.state.vehicles[j]
        return VehicleState(self.state.t_s, (v[0], v[1]), (v[3], v[4]), v[2], v[5])

    # -- dynamics ----------------------------------------------------------------------------
    def _onboard_update(self, j: int) -> None:
        """PX4-style: attitude P -> rate setpoint (clamped) -> rate PI -> torque; thrust -> newtons."""
        ob, vp, v = self.onboard[j], self.params.vehicles[j], self.state.vehicles[j]
        if ob.setpoint is None:
            ob.force_cmd_N, ob.torque_cmd_Nm = 0.0, 0.0
            return
        dt = self.onboard_every[j] * self.dt_s
        err = math.remainder(ob.tilt_sp_rad - v[2], math.tau)
        rate_sp = max(-vp.rate_max_radps, min(vp.rate_max_radps, vp.mc_roll_p * err))
        rate_err = rate_sp - v[5]
        ob.rate_integral = max(-0.3, min(0.3, ob.rate_integral + rate_err * dt))
        torque = vp.inertia_kgm2 * (vp.rate_bandwidth_radps * rate_err + vp.rate_integral_per_s2 * ob.rate_integral)
        ob.torque_cmd_Nm = max(-vp.torque_max_Nm, min(vp.torque_max_Nm, torque))
        ob.force_cmd_N = ob.force_sp_N * ob.thrust_scale

    def step(self) -> None:
        """Advance by one step of ``dt_s`` (velocity Verlet: kick, drift, forces, kick)."""
        st, dt = self.state, self.dt_s
        k = self._k
        for j in range(4):
            if k % self.onboard_every[j] == 0:
                self._onboard_update(j)
        self._k = k + 1
        self._kick(self._acc)
        b = st.box
        b[0] += dt * b[3]
        b[1] += dt * b[4]
        b[2] += dt * b[5]
        for j, v in enumerate(st.vehicles):
            v[0] += dt * v[3]
            v[1] += dt * v[4]
            v[2] += dt * v[5]
            ob = self.onboard[j]
            lag = dt / self._vehicle_consts[j][4]
            v[6] += lag * (ob.force_cmd_N - v[6])
            v[7] += lag * (ob.torque_cmd_Nm - v[7])
        st.t_s += dt
        self._acc = self._accelerations()
        self._kick(self._acc)
        self._ground_friction(dt)

    def _kick(self, acc: list[float]) -> None:
        """Half a step of velocity change from the accelerations ``acc``."""
        h = 0.5 * self.dt_s
        b = self.state.box
        b[3] += h * acc[0]
        b[4] += h * acc[1]
        b[5] += h * acc[2]
        for j, v in enumerate(self.state.vehicles):
            a = 3 + 3 * j
            v[3] += h * acc[a]
            v[4] += h * acc[a + 1]
            v[5] += h * acc[a + 2]

    def _accelerations(self) -> list[float]:
        """Accelerations [box y, z, theta, then y, z, phi of each vehicle]; updates tensions and slips.

        Written with plain floats and precomputed constants: it runs once per physics step.
        """
        st = self.state
        g = self.params.gravity_mps2
        y, z, th, vy, vz, om = st.box
        c, s = math.cos(th), math.sin(th)
        Fy, Fz = self.external_force_W_N
        Fz -= self.mass_kg * g
        tau = 0.0
        vf = [0.0] * 8  # cable force on each vehicle, (y, z) pairs
        vehicles = st.vehicles
        for i in range(2):
            if not st.attached[i]:
                st.tension_N[i] = 0.0
                continue
            py, pz = st.contact_p_B_m[i]
            ry, rz = c * py - s * pz, s * py + c * pz  # lever arm in {W}
            cy, cz = y + ry, z + rz
            cvy, cvz = vy - om * rz, vz + om * ry
            k_c, c_c, dx2, rest, front, back = self._cable_consts[i]
            vF, vB = vehicles[front], vehicles[back]
            dyF, dzF = vF[0] - cy, vF[1] - cz
            dyB, dzB = vB[0] - cy, vB[1] - cz
            segF = math.sqrt(dyF * dyF + dzF * dzF + dx2)
            segB = math.sqrt(dyB * dyB + dzB * dzB + dx2)
            stretch = segF + segB - rest
            if stretch <= 0.0:
                st.tension_N[i] = 0.0
                continue
            rate = (dyF * (vF[3] - cvy) + dzF * (vF[4] - cvz)) / segF + (dyB * (vB[3] - cvy) + dzB * (vB[4] - cvz)) / segB
            T = k_c * stretch + c_c * rate
            if T <= 0.0:
                st.tension_N[i] = 0.0
                continue
            st.tension_N[i] = T
            tF, tB = T / segF, T / segB
            vf[2 * front] -= tF * dyF
            vf[2 * front + 1] -= tF * dzF
            vf[2 * back] -= tB * dyB
            vf[2 * back + 1] -= tB * dzB
            by, bz = tF * dyF + tB * dyB, tF * dzF + tB * dzB
            # Pull direction in {B}; slip when it leaves the edge's cone.
            ang = math.atan2(-s * by + c * bz, c * by + s * bz)
            st.pull_angle_B_deg[i] = math.degrees(ang)
            mid, half = self._cone_mid_half[i]
            if abs(math.remainder(ang - mid, math.tau)) > half:
                st.attached[i] = False
                st.tension_N[i] = 0.0
                vf[2 * front] = vf[2 * front + 1] = vf[2 * back] = vf[2 * back + 1] = 0.0
                self.events.append(
                    (st.t_s, f"cable {i + 1} slipped off its edge (pull {math.degrees(ang):.1f} deg in B) and came free")
                )
                continue
            Fy += by
            Fz += bz
            tau += ry * bz - rz * by
        gz, gt = self._ground_on_box(y, z, c, s, vz, om)
        m = self.mass_kg
        out = [Fy / m, (Fz + gz) / m, (tau + gt) / self.params.box_inertia_kgm2]
        ground, kg, cg = self.params.ground_z_m, self.params.ground_stiffness_Npm, self.params.ground_damping_Nspm
        for j in range(4):
            mv, Jv, gear_h, _, _ = self._vehicle_consts[j]
            v = vehicles[j]
            phi, F = v[2], v[6]
            ay = (vf[2 * j] - math.sin(phi) * F) / mv
            az = (vf[2 * j + 1] + math.cos(phi) * F) / mv - g
            alpha = v[7] / Jv
            gear = v[1] - gear_h - ground
            if gear < 0.0:  # landing gear on the ground: penalty normal force, roll damped
                az += max(0.0, -kg * gear - cg * v[4]) / mv
                alpha -= 50.0 * v[5]
            out += (ay, az, alpha)
        return out

    def _ground_on_box(self, y, z, c, s, vz, om) -> tuple[float, float]:
        """Penalty contact of the box's four cross-section corners with the ground: (force, torque)."""
        p = self.params
        self._box_normal_N = 0.0
        if z > p.ground_z_m + p.box_height_m + 2.0:
            return 0.0, 0.0  # far above: skip the corner loop
        Fz = tau = 0.0
        for by, bz in self._corners_B:
            ry, rz = c * by - s * bz, s * by + c * bz
            pen = z + rz - p.ground_z_m
            if pen >= 0.0:
                continue
            n = max(0.0, -p.ground_stiffness_Npm * pen - p.ground_damping_Nspm * (vz + om * ry))
            Fz += n
            tau += ry * n
        self._box_normal_N = Fz
        return Fz, tau

    def _ground_friction(self, dt: float) -> None:
        """Coulomb friction as a velocity impulse capped by mu N dt: exact stiction, no creep."""
        p, st = self.params, self.state
        if self._box_normal_N > 0.0:
            st.box[3] = _toward_zero(st.box[3], p.ground_friction * self._box_normal_N * dt / self.mass_kg)
        for vp, v in zip(p.vehicles, st.vehicles):
            gear = v[1] - vp.gear_height_m - p.ground_z_m
            if gear < 0.0:
                n = max(0.0, -p.ground_stiffness_Npm * gear - p.ground_damping_Nspm * v[4])
                v[3] = _toward_zero(v[3], p.ground_friction * n * dt / vp.mass_kg)


def _toward_zero(v: float, dv: float) -> float:
    return 0.0 if abs(v) <= dv else v - math.copysign(dv, v)


def with_vehicle_params(params: PlantParams, **changes) -> PlantParams:
    """The same plant with every vehicle's parameters changed (e.g. ``mc_roll_p=6.5``)."""
    return dataclasses.replace(params, vehicles=tuple(dataclasses.replace(v, **changes) for v in params.vehicles))
