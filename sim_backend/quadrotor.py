"""One multirotor's rigid-body attitude and rotors, driven by normalized rotor commands as PX4 sends
them (HIL_ACTUATOR_CONTROLS), modelled the way PX4's control allocator assumes. Pure: math only.

Rotors. Command u_i in [0, 1] (clipped; NaN is 0) asks for thrust u_i * thrust_max_N (linear, as PX4
with THR_MDL_FAC 0), which the rotor reaches through a first-order lag (motor_tau_s, integrated
exactly). thrust_max_N puts hover at u = thr_hover on every rotor: m g = n thr_hover thrust_max.
Each rotor pushes along PX4's fixed upwards axis a = (0, 0, -1) in FRD, and its moment is that of
ActuatorEffectivenessRotors: p_i x (a T_i) - KM_i T_i a (the allocator inverts exactly this, so a sign
off here flips the vehicle at once). Rotor gyroscopic effects and blade flapping are left out.

Body. Inertia diag(J, J, 2 J) in FRD with J the configured ``inertia_kgm2`` (roll and pitch alike, yaw
twice that, as for a flat cross); Euler's equations with the gyroscopic term w x (I w) and a small
linear rotational drag. The rate is integrated semi-implicitly, then the attitude q_NB (w, x, y, z;
FRD body -> NED) by the exact rotation of the new rate over the step, renormalized each step so it
does not drift off unit length.

Ground. While the gear touches the ground and the thrust is below the weight, the gear holds the
body: its attitude is set level at its present heading and its rates to zero (the gear's friction
also holds the heading: a few per cent of the weight at the feet outweighs the rotors' drag torque).

Translation is the plant's (sim_backend/plant.py, flown externally): this module gives it the thrust
magnitude and axis b3 in W (north, y east, z up). The cable is attached at the centre of mass, so it
pulls the body but puts no moment on it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from gcs.core.frames import frd_to_ned, ned_to_w
from sim_backend.airframe import RotorGeometry

THRUST_AXIS_FRD = (0.0, 0.0, -1.0)


@dataclass(frozen=True)
class QuadrotorParams:
    mass_kg: float
    inertia_kgm2: float  # J: roll and pitch; yaw is 2 J
    thr_hover: float  # MPC_THR_HOVER: the command that hovers on every rotor
    motor_tau_s: float
    gravity_mps2: float
    geometry: RotorGeometry
    rot_drag_Nms: float = 1e-3  # linear rotational drag, N m per rad/s (J / this: 5 s at J = 0.005)

    def __post_init__(self):
        if not (self.mass_kg > 0 and self.inertia_kgm2 > 0 and 0 < self.thr_hover < 1 and self.motor_tau_s > 0):
            raise ValueError("quadrotor needs mass > 0, inertia > 0, 0 < thr_hover < 1, motor_tau_s > 0")
        if not self.geometry.rotors:
            raise ValueError("quadrotor needs rotors")

    @property
    def thrust_max_N(self) -> float:
        """One rotor's thrust at u = 1."""
        return self.mass_kg * self.gravity_mps2 / (len(self.geometry.rotors) * self.thr_hover)

    def moment_per_thrust_FRD(self, rotor: int) -> tuple[float, float, float]:
        """Rotor ``rotor``'s moment (N m, FRD) per newton of its thrust: p x a - KM a."""
        r = self.geometry.rotors[rotor]
        (px, py, pz), (ax, ay, az), km = r.p_FRD_m, THRUST_AXIS_FRD, r.km_m
        return py * az - pz * ay - km * ax, pz * ax - px * az - km * ay, px * ay - py * ax - km * az


def clip_command(u: float) -> float:
    """A normalized rotor command clipped to [0, 1]; NaN (and anything not a number above 0) is 0."""
    return (1.0 if u > 1.0 else u) if u > 0.0 else 0.0


class QuadrotorBody:
    """One multirotor's attitude and rotors. ``set_commands`` holds commands; ``step(dt, on_ground)``
    advances; ``thrust_N``, ``b3_W``, ``q_NB``, ``omega_B_radps`` read the result."""

    def __init__(
        self,
        params: QuadrotorParams,
        q_NB: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0),
        omega_B_radps: tuple[float, float, float] = (0.0, 0.0, 0.0),
        rotor_thrust_N: Sequence[float] | None = None,
    ):
        self.params = params
        n = len(params.geometry.rotors)
        self._moments = [params.moment_per_thrust_FRD(i) for i in range(n)]
        self._thrust_max = params.thrust_max_N
        J = params.inertia_kgm2
        self._inertia = (J, J, 2.0 * J)
        self._lag_dt, self._lag = -1.0, 0.0
        norm = math.sqrt(sum(c * c for c in q_NB))
        self.q_NB = tuple(c / norm for c in q_NB)
        self.omega_B_radps = tuple(float(w) for w in omega_B_radps)
        self.rotor_thrust_N = [0.0] * n if rotor_thrust_N is None else [float(t) for t in rotor_thrust_N]
        if len(self.rotor_thrust_N) != n:
            raise ValueError(f"{len(self.rotor_thrust_N)} rotor thrusts for {n} rotors")
        self.commands = [0.0] * n
        self.held_by_ground = False

    def set_commands(self, u: Sequence[float]) -> None:
        """Normalized rotor commands (PX4's order, CA_ROTOR{i}), clipped to [0, 1], NaN -> 0."""
        if len(u) != len(self.commands):
            raise ValueError(f"{len(u)} rotor commands for {len(self.commands)} rotors")
        self.commands = [clip_command(float(x)) for x in u]

    @property
    def thrust_N(self) -> float:
        return sum(self.rotor_thrust_N)

    @property
    def b3_W(self) -> tuple[float, float, float]:
        """The thrust axis (unit) in W: north, y east, z up."""
        return ned_to_w(*frd_to_ned(self.q_NB, THRUST_AXIS_FRD))

    def roll_rate_radps(self) -> float:
        """Rate of the planar tilt phi = atan2(-b3_y, b3_z) the plant reports (0 with b3 along north)."""
        p, q, _ = self.omega_B_radps
        _, by, bz = self.b3_W
        # d b3 / dt = R (w x a) with a = (0, 0, -1): w x a = (-q, p, 0) in FRD.
        _, dy, dz = ned_to_w(*frd_to_ned(self.q_NB, (-q, p, 0.0)))
        planar = by * by + bz * bz
        return (by * dz - bz * dy) / planar if planar > 1e-12 else 0.0

    def moment_B_Nm(self) -> tuple[float, float, float]:
        """The rotors' moment on the body now (N m, FRD)."""
        mx = my = mz = 0.0
        for (kx, ky, kz), t in zip(self._moments, self.rotor_thrust_N):
            mx += kx * t
            my += ky * t
            mz += kz * t
        return mx, my, mz

    def step(self, dt_s: float, on_ground: bool = False) -> None:
        """Advance rotors and attitude by ``dt_s`` (s); ``on_ground``: the gear touches the ground."""
        if dt_s != self._lag_dt:
            self._lag_dt, self._lag = dt_s, 1.0 - math.exp(-dt_s / self.params.motor_tau_s)
        lag, t_max = self._lag, self._thrust_max
        thrusts = self.rotor_thrust_N
        for i, u in enumerate(self.commands):
            thrusts[i] += lag * (u * t_max - thrusts[i])
        p = self.params
        if on_ground and sum(thrusts) < p.mass_kg * p.gravity_mps2:
            w, x, y, z = self.q_NB
            half_yaw = 0.5 * math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
            self.q_NB = (math.cos(half_yaw), 0.0, 0.0, math.sin(half_yaw))
            self.omega_B_radps = (0.0, 0.0, 0.0)
            self.held_by_ground = True
            return
        self.held_by_ground = False
        mx, my, mz = self.moment_B_Nm()
        jx, jy, jz = self._inertia
        c = p.rot_drag_Nms
        wx, wy, wz = self.omega_B_radps
        # J dw/dt = M - w x (J w) - c w
        ax = (mx - (jz - jy) * wy * wz - c * wx) / jx
        ay = (my - (jx - jz) * wz * wx - c * wy) / jy
        az = (mz - (jy - jx) * wx * wy - c * wz) / jz
        wx, wy, wz = wx + dt_s * ax, wy + dt_s * ay, wz + dt_s * az
        self.omega_B_radps = (wx, wy, wz)
        # q <- q (x) exp(w dt / 2): body rates rotate on the right of q_NB.
        rate = math.sqrt(wx * wx + wy * wy + wz * wz)
        half = 0.5 * rate * dt_s
        if half > 0.0:
            s = math.sin(half) / rate
            dw, dx, dy, dz = math.cos(half), wx * s, wy * s, wz * s
            w, x, y, z = self.q_NB
            w, x, y, z = (
                w * dw - x * dx - y * dy - z * dz,
                w * dx + x * dw + y * dz - z * dy,
                w * dy - x * dz + y * dw + z * dx,
                w * dz + x * dy - y * dx + z * dw,
            )
            norm = math.sqrt(w * w + x * x + y * y + z * z)
            self.q_NB = (w / norm, x / norm, y / norm, z / norm)
