"""Frozen value types that flow through the control core.

Conventions (see docs/frames.md): the paper's planar frame, y right, z up, theta about +x.
Suffixes carry frames and units: ``_W`` world, ``_B`` box body frame, ``_m``, ``_mps``,
``_mps2``, ``_rad``, ``_radps``, ``_radps2``, ``_N``, ``_Nm``, ``_kg``, ``_kgm2``, ``_s``.
Numpy fields are copied and made read-only, so a value cannot change after it is built.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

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
    arr.flags.writeable = False
    return arr


def _freeze(obj, name: str, shape: tuple[int, ...]) -> None:
    object.__setattr__(obj, name, frozen_array(getattr(obj, name), shape))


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
    def from_vector(cls, T: np.ndarray) -> "Tensions":
        """From the stacked [T1y, T1z, T2y, T2z] used by the allocation matrices."""
        arr = np.array(T, dtype=float).reshape(2, 2)
        arr.flags.writeable = False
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
    """Adaptive parameter estimates: mass, beta1 = J/p_y, beta2 = p_z/p_y."""

    mass_kg: float
    beta1_kgm: float
    beta2: float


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


@dataclass(frozen=True, slots=True)
class VehicleSetpoint:
    """Exactly what SET_ATTITUDE_TARGET carries: attitude (FRD body to NED) and normalized thrust."""

    q_NED_FRD: tuple[float, float, float, float]  # [w, x, y, z]
    thrust_norm: float  # 0..1, PX4's normalized collective thrust
