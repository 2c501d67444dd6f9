"""Frozen value types that flow through the control core.

Conventions (see docs/frames.md): the paper's planar frame, y right, z up, theta about +x.
Suffixes carry frames and units: ``_W`` world, ``_B`` box body frame, ``_m``, ``_mps``,
``_mps2``, ``_rad``, ``_radps``, ``_radps2``, ``_N``, ``_Nm``, ``_kg``, ``_kgm2``, ``_s``.
Numpy fields are copied and made read-only, so a value cannot change after it is built.
"""

from __future__ import annotations

import enum
import struct
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np


def frozen_array(value, shape: tuple[int, ...]) -> np.ndarray:
    """A read-only float64 copy of ``value`` with the given shape (raises ValueError otherwise).

    An array that is already read-only float64 is shared, not copied: nobody can change it.
    """
    if isinstance(value, np.ndarray) and not value.flags.writeable and value.dtype == np.float64:
        if value.shape != shape:
            raise ValueError(f"expected shape {shape}, got {value.shape}")
        return value
    arr = np.array(value, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"expected shape {shape}, got {arr.shape}")
    arr.setflags(write=False)
    return arr


def _freeze(obj, name: str, shape: tuple[int, ...]) -> None:
    object.__setattr__(obj, name, frozen_array(getattr(obj, name), shape))


def _packed(*values: float) -> np.ndarray:
    """One read-only float64 array holding several fields' values (for the ``from_floats`` builders).

    Views of it are read-only too; one array instead of one per field halves the cost. Built over the
    packed bytes (immutable, so the array is read-only as made): faster than np.array + setflags.
    """
    pack = _PACKERS.get(len(values))
    if pack is None:
        pack = _PACKERS[len(values)] = struct.Struct(f"={len(values)}d").pack
    return np.frombuffer(pack(*values), dtype=np.float64)


_PACKERS: dict = {}


# The ``from_floats`` builders set the fields of a value whose inputs are known valid (floats),
# without ``__post_init__``: several are built per control tick in the simulation's hot path.
_new, _set = object.__new__, object.__setattr__


@dataclass(frozen=True, eq=False, slots=True)
class BoxState:
    """Measured (or simulated) planar box state at time ``t_s``."""

    t_s: float
    p_W_m: np.ndarray  # (2,) [y, z] of the box origin
    theta_rad: float
    v_W_mps: np.ndarray  # (2,)
    omega_radps: float

    def __post_init__(self):
        _freeze(self, "p_W_m", (2,))
        _freeze(self, "v_W_mps", (2,))

    @classmethod
    def from_floats(cls, t_s, y_m, z_m, theta_rad, vy_mps, vz_mps, omega_radps) -> "BoxState":
        """The same value as ``BoxState(t_s, (y, z), theta, (vy, vz), omega)``, built faster."""
        arr = _packed(y_m, z_m, vy_mps, vz_mps)
        return cls.from_rows(t_s, arr[0:2], theta_rad, arr[2:4], omega_radps)

    @classmethod
    def from_rows(cls, t_s, p_W_m, theta_rad, v_W_mps, omega_radps) -> "BoxState":
        """The value holding these arrays as they are: read-only float64 (2,), e.g. rows of one frozen
        array shared by several values (the plant builds all its measurements of a step so)."""
        obj = _new(cls)
        set_t, set_p, set_theta, set_v, set_omega = _BOX_STATE_SETTERS
        set_t(obj, t_s)
        set_p(obj, p_W_m)
        set_theta(obj, theta_rad)
        set_v(obj, v_W_mps)
        set_omega(obj, omega_radps)
        return obj


def _slot_setters(cls, *names):
    """The slots' own setters (their member descriptors' ``__set__``), for ``from_rows``: cheaper than
    ``object.__setattr__``, which looks each name up on the class first."""
    return tuple(cls.__dict__[name].__set__ for name in names)


_BOX_STATE_SETTERS = _slot_setters(BoxState, "t_s", "p_W_m", "theta_rad", "v_W_mps", "omega_radps")


@dataclass(frozen=True, eq=False, slots=True)
class Reference:
    """Desired box pose with its first and second time derivatives at ``t_s``."""

    t_s: float
    p_W_m: np.ndarray  # (2,)
    v_W_mps: np.ndarray  # (2,)
    a_W_mps2: np.ndarray  # (2,)
    theta_rad: float
    omega_radps: float
    alpha_radps2: float

    def __post_init__(self):
        _freeze(self, "p_W_m", (2,))
        _freeze(self, "v_W_mps", (2,))
        _freeze(self, "a_W_mps2", (2,))

    @classmethod
    def from_floats(
        cls, t_s, y_m, z_m, vy_mps, vz_mps, ay_mps2, az_mps2, theta_rad, omega_radps, alpha_radps2
    ) -> "Reference":
        """The same value as ``Reference(t_s, (y, z), (vy, vz), (ay, az), theta, omega, alpha)``,
        built faster (trajectories build several per control tick)."""
        arr, obj = _packed(y_m, z_m, vy_mps, vz_mps, ay_mps2, az_mps2), _new(cls)
        _set(obj, "t_s", t_s)
        _set(obj, "p_W_m", arr[0:2])
        _set(obj, "v_W_mps", arr[2:4])
        _set(obj, "a_W_mps2", arr[4:6])
        _set(obj, "theta_rad", theta_rad)
        _set(obj, "omega_radps", omega_radps)
        _set(obj, "alpha_radps2", alpha_radps2)
        return obj

    def as_floats(self) -> tuple[float, ...]:
        """The nine floats ``from_floats`` takes after ``t_s`` (gcs.core.trajectory.REFERENCE_FLOATS)."""
        (y, z), (vy, vz), (ay, az) = self.p_W_m.tolist(), self.v_W_mps.tolist(), self.a_W_mps2.tolist()
        return (y, z, vy, vz, ay, az, self.theta_rad, self.omega_radps, self.alpha_radps2)


@dataclass(frozen=True, eq=False, slots=True)
class Wrench:
    """Wrench on the box: force in the box frame {B} and torque about +x."""

    force_B_N: np.ndarray  # (2,)
    torque_Nm: float

    def __post_init__(self):
        _freeze(self, "force_B_N", (2,))

    def as_vector(self) -> np.ndarray:
        """[f_y^B, f_z^B, tau] in N, N, N m."""
        return np.array([self.force_B_N[0], self.force_B_N[1], self.torque_Nm])


@dataclass(frozen=True, eq=False, slots=True)
class Tensions:
    """Force each robot's cable exerts on the box, in {B}; row i is robot i+1 (both of its quadrotors)."""

    T_B_N: np.ndarray  # (2, 2): [[T1y, T1z], [T2y, T2z]]

    def __post_init__(self):
        _freeze(self, "T_B_N", (2, 2))

    @classmethod
    def from_vector(cls, T: Sequence[float] | np.ndarray) -> "Tensions":
        """From the stacked [T1y, T1z, T2y, T2z] used by the allocation matrices."""
        arr = _packed(*map(float, T)).reshape(2, 2)
        # Built without __init__: the array is fresh, shaped and read-only (hot path, every tick).
        obj = object.__new__(cls)
        object.__setattr__(obj, "T_B_N", arr)
        return obj

    def as_vector(self) -> np.ndarray:
        return self.T_B_N.reshape(4).copy()


class AllocationStatus(str, enum.Enum):
    """How well an allocation met its request."""

    OPTIMAL = "optimal"  # wrench reproduced, every constraint held
    RELAXED = "relaxed"  # constraints held, wrench only approximated (request outside the feasible set)
    INFEASIBLE_BEST_EFFORT = "infeasible-best-effort"  # solver failed: a safe fallback answer


@dataclass(frozen=True, eq=False, slots=True)
class AllocationResult:
    """Output of a tension allocator for one request."""

    tensions: Tensions
    status: AllocationStatus
    residual_N: float  # ||A T - w||, mixed N and N m
    active: tuple[str, ...] = field(default=())  # names of constraints at their bound
    solve_time_s: float = 0.0


@dataclass(frozen=True, eq=False, slots=True)
class Cone:
    """Admissible directions of a cable's pull in {B}: angles atan2(T^z, T^y) in [min, max]."""

    min_rad: float
    max_rad: float

    def __post_init__(self):
        width = self.max_rad - self.min_rad
        if not 0.0 < width < np.pi:
            raise ValueError("a cone must be wider than 0 and narrower than 180 deg")


@dataclass(frozen=True, eq=False, slots=True)
class Estimates:
    """Adaptive parameter estimates, physical for every law: mass, inertia about +x and both contacts
    in {B} as (y, z) pairs. The symmetric law's own parameters are the properties beta1 = J / p1_y and
    beta2 = p1_z / p1_y."""

    mass_kg: float
    inertia_kgm2: float
    p1_B_m: tuple[float, float]
    p2_B_m: tuple[float, float]

    @property
    def beta1_kgm(self) -> float:
        """J / p1_y, kg m (the symmetric law's first rotational parameter)."""
        return self.inertia_kgm2 / self.p1_B_m[0]

    @property
    def beta2(self) -> float:
        """p1_z / p1_y (the symmetric law's second rotational parameter)."""
        return self.p1_B_m[1] / self.p1_B_m[0]

    def values(self) -> dict[str, float]:
        """Every estimate as a float keyed by its log name (mass_kg, inertia_kgm2, p1y_B_m, ...)."""
        (p1y, p1z), (p2y, p2z) = self.p1_B_m, self.p2_B_m
        return {
            "mass_kg": self.mass_kg,
            "inertia_kgm2": self.inertia_kgm2,
            "p1y_B_m": p1y,
            "p1z_B_m": p1z,
            "p2y_B_m": p2y,
            "p2z_B_m": p2z,
        }


@dataclass(frozen=True, eq=False, slots=True)
class VehicleState:
    """Planar state of one quadrotor as the GCS sees it (PX4's estimate, converted to the plane)."""

    t_s: float
    p_W_m: np.ndarray  # (2,)
    v_W_mps: np.ndarray  # (2,)
    phi_rad: float  # planar tilt (thrust axis b3 = [-sin phi, cos phi])
    omega_radps: float

    def __post_init__(self):
        _freeze(self, "p_W_m", (2,))
        _freeze(self, "v_W_mps", (2,))

    @classmethod
    def from_floats(cls, t_s, y_m, z_m, vy_mps, vz_mps, phi_rad, omega_radps) -> "VehicleState":
        """The same value as ``VehicleState(t_s, (y, z), (vy, vz), phi, omega)``, built faster."""
        arr = _packed(y_m, z_m, vy_mps, vz_mps)
        return cls.from_rows(t_s, arr[0:2], arr[2:4], phi_rad, omega_radps)

    @classmethod
    def from_rows(cls, t_s, p_W_m, v_W_mps, phi_rad, omega_radps) -> "VehicleState":
        """The value holding these arrays as they are: read-only float64 (2,) (see ``BoxState.from_rows``)."""
        obj = _new(cls)
        set_t, set_p, set_v, set_phi, set_omega = _VEHICLE_STATE_SETTERS
        set_t(obj, t_s)
        set_p(obj, p_W_m)
        set_v(obj, v_W_mps)
        set_phi(obj, phi_rad)
        set_omega(obj, omega_radps)
        return obj


_VEHICLE_STATE_SETTERS = _slot_setters(VehicleState, "t_s", "p_W_m", "v_W_mps", "phi_rad", "omega_radps")


@dataclass(frozen=True, slots=True)
class VehicleSetpoint:
    """Exactly what SET_ATTITUDE_TARGET carries: attitude (FRD body to NED) and normalized thrust."""

    q_NED_FRD: tuple[float, float, float, float]  # [w, x, y, z]
    thrust_norm: float  # 0..1, PX4's normalized collective thrust


@dataclass(frozen=True, slots=True)
class EstimatorPosition:
    """Whether the vehicle's own estimator still has a position (the one LOCAL_POSITION_NED reports)."""

    horizontal: bool  # north and east (PX4: local position xy_valid)
    vertical: bool  # down (PX4: z_valid)
    why: str = ""  # the evidence of a loss, e.g. "XY_POSITION_CONTROL unhealthy"; "" while both hold
