"""Quadrotor layer: from allocated cable tensions to per-vehicle attitude + normalized thrust.

Corrected eqs. (15)-(18) with the recipe of NOTES ("Quadrotor layer", "Under PX4-like conditions"):

- Vehicle position references come from the reference trajectory and the *nominal* allocation only:
  r_j^d(t) = r_d + R(theta_d) p_i + L_i eta_i, with eta_i the direction of robot i's nominal pull in
  {W}. Their derivatives are central differences of that reference-only function: no measured signal
  is ever differentiated.
- Tension is realised by force feedforward: each vehicle carries half its robot's allocated pull,
  F_j = m (g e_z + rdd_j^d + Kp e_j + Kv edot_j) + 1/2 R(theta) T_i; the attitude setpoint is the
  direction of F_j, the thrust its projection on the current thrust axis b3.
- The caller evaluates everything at the measured state's timestamp, not its own clock (delay); the
  planned accelerations may be taken ``lead_s`` later, where the setpoint will act (gcs.core.control.lead).
- Out of the plane (north, NED x): the caller may pass each vehicle's north error and velocity,
  measured pitch and the heading to hold (``OutOfPlane``); the setpoint then also tilts the thrust
  axis by a pitch from a PD on the north error (an acceleration per metre, like kp/kv) and holds the
  heading. With no north error the setpoint is the planar one.
- Unknown contacts: an optional slow estimator moves each nominal contact p_i along the measured
  cable direction until the measured vehicle-to-contact distance equals the free cable length (a
  gradient step on (|d| - L)^2, positions only). It replaces the tension-error radial correction that
  NOTES found unstable under delay.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from gcs.core.control.allocation import Allocator
from gcs.core.frames import attitude_q_ned_frd, planar_angle_to_q_ned_frd
from gcs.core.thrust import ThrustModel
from gcs.core.trajectory import Trajectory
from gcs.core.types import BoxState, Reference, Tensions, VehicleSetpoint, VehicleState

ROBOT_OF_VEHICLE = (0, 1, 0, 1)


@dataclass(frozen=True)
class LayerGains:
    """Filled from [gcs] and [limits] (gcs.build), which hold the defaults."""

    kp_per_s2: float  # position gain as an acceleration per metre
    kv_per_s: float
    tilt_max_rad: float
    contact_gain_per_s: float  # contact estimator; 0 = contacts known
    concurrency_gain_per_s: float = 0.0  # contact estimator across the cables (independent law only); 0 = off
    contact_rate_max_mps: float = 0.01  # ... at most this fast
    # Central-difference step on the reference-only path: wide enough that a kink of the nominal
    # allocation (its active set changing) gives a bounded acceleration step over 2h, not a spike of
    # (velocity jump) / h; on a smooth reference its error is about (omega h)^2 / 12, 0.05 % at 1.5 rad/s.
    fd_step_s: float = 0.05
    north_kp_per_s2: float = 9.0  # out of the plane: north position gain as an acceleration per metre
    north_kv_per_s: float = 6.0
    # Feedforward lead (gcs.core.control.lead): the planned accelerations are taken this far past the
    # measurement's time, the position and velocity errors at it.
    lead_s: float = 0.0


@dataclass(frozen=True)
class OutOfPlane:
    """One vehicle out of the plane (NED north = out of the plane, positive north)."""

    error_m: float  # north position minus its north reference (the plan's start)
    rate_mps: float  # north velocity
    pitch_rad: float  # measured pitch of the thrust axis (q_ned_frd_to_attitude), for the thrust
    yaw_rad: float  # the heading to hold (the vehicle's at the plan's start)


def planar_free_length_m(cable_length_m: float, box_depth_m: float, x_offset_m: float) -> float:
    """Planar distance from contact to each vehicle of a taut, unstretched cable: half of what is left
    beyond the edge it runs along, less the vehicles' x offset (the GCS's layer and the plant share it)."""
    seg_m = 0.5 * (cable_length_m - box_depth_m)
    return math.sqrt(max(seg_m * seg_m - x_offset_m * x_offset_m, 0.0))


@dataclass(frozen=True)
class LayerGeometry:
    """What the GCS knows of the cables: free lengths in the plane, stiffness, nominal contacts."""

    free_length_m: tuple[float, float]  # planar contact-to-vehicle length of each unstretched cable
    x_offset_m: tuple[float, float]
    stiffness_Npm: tuple[float, float]
    contacts_B_m: tuple[tuple[float, float], tuple[float, float]]


@dataclass(frozen=True, eq=False)
class VehicleRefs:
    """Reference positions, velocities and accelerations of the four vehicles, kept as the flat
    lists [y1, z1, ..., y4, z4] the layer computes (m, m/s, m/s^2; nobody may change them); the
    (4, 2) array properties are built when asked (the simulation's log reads the lists)."""

    p_flat_W_m: list[float]
    v_flat_W_mps: list[float]
    a_flat_W_mps2: list[float]

    @property
    def p_W_m(self) -> np.ndarray:
        return np.array(self.p_flat_W_m).reshape(4, 2)

    @property
    def v_W_mps(self) -> np.ndarray:
        return np.array(self.v_flat_W_mps).reshape(4, 2)

    @property
    def a_W_mps2(self) -> np.ndarray:
        return np.array(self.a_flat_W_mps2).reshape(4, 2)


class CatenaryLayer:
    """Computes the four setpoints each tick (stateful only through the contact estimates)."""

    def __init__(
        self,
        thrust: Sequence[ThrustModel],
        geometry: LayerGeometry,
        nominal_request: Callable[[tuple[float, ...]], Sequence[float]],
        nominal_allocator: Allocator,
        gains: LayerGains,
        gravity_mps2: float,
        contacts_from: Callable[[], Sequence[tuple[float, float]]] | None = None,
        contacts_to: Callable[[Sequence[tuple[float, float]]], None] | None = None,
    ):
        """``contacts_from`` gives the adaptive law's contact estimates (in {B}, m), which the layer
        then places the cables at; ``contacts_to`` hands its geometric correction back to the law."""
        self.thrust, self.geometry, self.gains, self.g = list(thrust), geometry, gains, gravity_mps2
        self.nominal_request, self.nominal_allocator = nominal_request, nominal_allocator
        self.contacts_from, self.contacts_to = contacts_from, contacts_to
        # Contact estimates in {B}, m: (y, z) float pairs, the nominal ones until the estimator moves them.
        self.contacts_B_m = [(float(y), float(z)) for y, z in geometry.contacts_B_m]
        # Per robot: unstretched segment length (m), stiffness (N/m), x offset squared (m^2).
        self._segments = [
            (math.hypot(L, dx), k, dx * dx)
            for L, dx, k in zip(geometry.free_length_m, geometry.x_offset_m, geometry.stiffness_Npm)
        ]

    def planar_length_m(self, robot: int, cable_tension_N: float) -> float:
        """Planar contact-to-vehicle distance with the cable stretched by its tension."""
        unstretched, stiffness, dx2 = self._segments[robot]
        seg = unstretched + 0.5 * cable_tension_N / stiffness
        return math.sqrt(max(seg * seg - dx2, 0.0))

    def nominal_positions(self, traj: Trajectory, t_s: float) -> list[float]:
        """Reference positions [y1, z1, y2, z2] of robot 1's and robot 2's vehicles at t (both
        vehicles of a robot share one planar position), from the reference alone."""
        ref = traj.floats(t_s)
        self.nominal_allocator.reset()  # memoryless: no smoothing state along the reference path
        T = self.nominal_allocator.tensions(self.nominal_request(ref))
        ry, rz, theta = ref[0], ref[1], ref[6]
        c, s = math.cos(theta), math.sin(theta)
        out: list[float] = []
        for i in range(2):
            ty, tz = T[2 * i], T[2 * i + 1]
            py_, pz_ = c * ty - s * tz, s * ty + c * tz
            mag = math.hypot(py_, pz_)
            ey, ez = (py_ / mag, pz_ / mag) if mag > 1e-9 else (0.0, 1.0)
            cy, cz = self.contacts_B_m[i]
            # Each cable's tension is half the robot's pull on the box (two segments pull on it).
            L = self.planar_length_m(i, 0.5 * mag)
            out += (ry + c * cy - s * cz + L * ey, rz + s * cy + c * cz + L * ez)
        return out

    def references(self, traj: Trajectory, t_s: float) -> VehicleRefs:
        return VehicleRefs(*self._reference_lists(traj, t_s))

    def _reference_lists(self, traj: Trajectory, t_s: float) -> tuple[list[float], list[float], list[float]]:
        """Reference positions, velocities, accelerations as flat lists [y1, z1, ..., y4, z4]."""
        h = self.gains.fd_step_s
        before, now, after = (self.nominal_positions(traj, t_s + d) for d in (-h, 0.0, h))
        v = [(x1 - x0) / (2 * h) for x0, x1 in zip(before, after)]
        a = [(x1 - 2 * x + x0) / (h * h) for x0, x, x1 in zip(before, now, after)]
        return now + now, v + v, a + a  # vehicles 3 and 4 share robot 1's and robot 2's references

    def update_contacts(
        self,
        box: BoxState,
        vehicles: Sequence[VehicleState],
        dt_s: float,
        ref: Reference | None = None,
    ) -> None:
        """One step of the contact estimators from measured positions (no-op when their gains are 0).

        Along each cable: the distance to its vehicles (``contact_gain_per_s``); across them: the
        cables' concurrency (``_concurrency_step``, given ``ref``, the reference at the measurement's
        time). With ``contacts_from`` the layer starts from the adaptive law's estimates and hands the
        step back through ``contacts_to``."""
        if self.contacts_from is not None:
            self.contacts_B_m = [(float(y), float(z)) for y, z in self.contacts_from()]
        gain, across = self.gains.contact_gain_per_s, self.gains.concurrency_gain_per_s
        if not vehicles or (gain <= 0.0 and across <= 0.0):
            return
        if across > 0.0 and ref is not None:
            self._concurrency_step(box, vehicles, ref.as_floats(), dt_s)
        if gain > 0.0:
            self._length_step(box, vehicles, gain * dt_s)
        if self.contacts_to is not None and self.contacts_from is not None:
            self.contacts_to(self.contacts_B_m)
            self.contacts_B_m = [(float(y), float(z)) for y, z in self.contacts_from()]

    def _length_step(self, box: BoxState, vehicles: Sequence[VehicleState], gain_dt: float) -> None:
        """Move each contact along its measured cable until the distance to the robot's vehicles is the
        free length (a gradient step of ``gain_dt`` on (|d| - L)^2, averaged over the two vehicles)."""
        c, s = math.cos(box.theta_rad), math.sin(box.theta_rad)
        by, bz = box.p_W_m.tolist()
        rate = 0.5 * gain_dt
        for i in range(2):
            py, pz = self.contacts_B_m[i]
            step_y = step_z = 0.0
            for j in (i, i + 2):
                vy, vz = vehicles[j].p_W_m.tolist()
                dy, dz = vy - by - (c * py - s * pz), vz - bz - (s * py + c * pz)
                dist = math.hypot(dy, dz)
                residual = dist - self.planar_length_m(i, 0.0)
                if dist > 1e-6 and abs(residual) < 0.3:
                    uy, uz = dy / dist, dz / dist
                    step_y += residual * (c * uy + s * uz)
                    step_z += residual * (-s * uy + c * uz)
            self.contacts_B_m[i] = (py + rate * step_y, pz + rate * step_z)

    def _torque_residual_Nm(
        self, p: list[float], box: BoxState, V, request: tuple[float, float, float]
    ) -> float | None:
        """Torque about the box's centre of mass that cables from contacts ``p`` ([p1y, p1z, p2y, p2z]
        in {B}) to the robots' measured planar positions ``V`` would need to exert beyond ``request``'s
        (f_y^W N, f_z^W N, tau N m: the box model on the reference, tau = J thdd_d), their pulls t_i u_i
        solved from t_1 u_1 + t_2 u_2 = f^W. Zero for the true contacts whatever the mass (the torque
        scales with it): the two cable forces and the weight of a rigid box are concurrent. None when
        the cables are near parallel."""
        c, s = math.cos(box.theta_rad), math.sin(box.theta_rad)
        by, bz = box.p_W_m.tolist()
        arms, dirs = [], []
        for i in range(2):
            ay, az = c * p[2 * i] - s * p[2 * i + 1], s * p[2 * i] + c * p[2 * i + 1]
            dy, dz = V[i][0] - by - ay, V[i][1] - bz - az
            n = math.hypot(dy, dz)
            if n < 1e-6:
                return None
            arms.append((ay, az))
            dirs.append((dy / n, dz / n))
        (u1y, u1z), (u2y, u2z) = dirs
        det = u1y * u2z - u1z * u2y
        if abs(det) < 0.05:
            return None
        fy, fz, tau = request
        t1, t2 = (fy * u2z - fz * u2y) / det, (u1y * fz - u1z * fy) / det
        return arms[0][0] * t1 * u1z - arms[0][1] * t1 * u1y + arms[1][0] * t2 * u2z - arms[1][1] * t2 * u2y - tau

    def _concurrency_step(self, box: BoxState, vehicles: Sequence[VehicleState], ref: tuple[float, ...], dt_s: float):
        """Move the contacts, at most ``contact_rate_max_mps``, by a normalized gradient step on the torque
        residual: each cable's direction is measured (contact estimate to its vehicles), so the residual
        sees the contacts across the cables, where the distance does not (``update_contacts``)."""
        V = [
            (
                0.5 * (vehicles[i].p_W_m[0] + vehicles[i + 2].p_W_m[0]),
                0.5 * (vehicles[i].p_W_m[1] + vehicles[i + 2].p_W_m[1]),
            )
            for i in range(2)
        ]
        p = [x for yz in self.contacts_B_m for x in yz]
        f_B = self.nominal_request(ref)  # [F_B, tau] of the box model on the reference, F_B at its angle
        cr, sr = math.cos(ref[6]), math.sin(ref[6])
        request = (cr * f_B[0] - sr * f_B[1], sr * f_B[0] + cr * f_B[1], f_B[2])
        r0 = self._torque_residual_Nm(p, box, V, request)
        if r0 is None:
            return
        h, grad = 1e-5, []
        for k in range(4):
            q = list(p)
            q[k] += h
            rk = self._torque_residual_Nm(q, box, V, request)
            if rk is None:
                return
            grad.append((rk - r0) / h)
        step = self.gains.concurrency_gain_per_s * r0 / (sum(gk * gk for gk in grad) + 1e-9) * dt_s
        move = [step * gk for gk in grad]
        cap = self.gains.contact_rate_max_mps * dt_s
        largest = max(abs(x) for x in move)
        scale = cap / largest if largest > cap else 1.0
        p = [x - scale * d for x, d in zip(p, move)]
        if all(map(math.isfinite, p)):  # a non-finite measurement moves nothing
            self.contacts_B_m = [(p[0], p[1]), (p[2], p[3])]

    def setpoints(
        self,
        traj: Trajectory,
        t_s: float,
        tensions: Tensions,
        box: BoxState,
        vehicles: Sequence[VehicleState],
        out_of_plane: Sequence[OutOfPlane] | None = None,
    ) -> tuple[list[VehicleSetpoint], VehicleRefs]:
        """Setpoints for the four vehicles; every input is the measurement taken at ``t_s``.

        With ``out_of_plane`` each setpoint also pitches against the vehicle's north error and holds its
        heading: F_north = m (-kn e_n - kvn v_n), pitch = atan2(-F_north, F_z) (a positive pitch tilts
        the thrust axis south), phi the planar tilt of the thrust axis along (F_north, F_y, F_z)."""
        P, V, A = self._reference_lists(traj, t_s)
        k = self.gains
        if k.lead_s > 0.0:
            A = self._reference_lists(traj, t_s + k.lead_s)[2]
        kp, kv, tilt_max, g = k.kp_per_s2, k.kv_per_s, k.tilt_max_rad, self.g
        c, s = math.cos(box.theta_rad), math.sin(box.theta_rad)
        T = tensions.T_B_N.ravel().tolist()
        pulls = [(c * T[0] - s * T[1], s * T[0] + c * T[1]), (c * T[2] - s * T[3], s * T[2] + c * T[3])]
        out = []
        for j, veh in enumerate(vehicles):
            m = self.thrust[j].mass_kg
            (y, z), (vy, vz) = veh.p_W_m.tolist(), veh.v_W_mps.tolist()
            ay = A[2 * j] + kp * (P[2 * j] - y) + kv * (V[2 * j] - vy)
            az = A[2 * j + 1] + kp * (P[2 * j + 1] - z) + kv * (V[2 * j + 1] - vz)
            pull = pulls[ROBOT_OF_VEHICLE[j]]
            Fy = m * ay + 0.5 * pull[0]
            Fz = m * (az + g) + 0.5 * pull[1]
            if out_of_plane is None:
                phi_d = max(-tilt_max, min(tilt_max, math.atan2(-Fy, Fz)))
                force = -math.sin(veh.phi_rad) * Fy + math.cos(veh.phi_rad) * Fz  # F . b3
                out.append(VehicleSetpoint(planar_angle_to_q_ned_frd(phi_d), self.thrust[j].to_norm(force)))
                continue
            oop = out_of_plane[j]
            Fn = m * (-k.north_kp_per_s2 * oop.error_m - k.north_kv_per_s * oop.rate_mps)
            pitch_d = max(-tilt_max, min(tilt_max, math.atan2(-Fn, Fz)))
            # The vertical of the pitched plane: exactly Fz when there is no north force.
            Fv = math.copysign(math.hypot(Fn, Fz), Fz)
            phi_d = max(-tilt_max, min(tilt_max, math.atan2(-Fy, Fv)))
            cphi, sphi = math.cos(veh.phi_rad), math.sin(veh.phi_rad)
            cp, sp = math.cos(oop.pitch_rad), math.sin(oop.pitch_rad)
            force = -sphi * Fy + cphi * cp * Fz - sp * cphi * Fn  # F . b3 (north, y, z)
            q = attitude_q_ned_frd(phi_d, pitch_d, oop.yaw_rad)
            out.append(VehicleSetpoint(q, self.thrust[j].to_norm(force)))
        return out, VehicleRefs(P, V, A)
