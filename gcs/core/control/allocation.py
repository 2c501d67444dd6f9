"""Tension allocation: from a requested wrench-like vector to cable tensions, behind one interface.

Every allocator maps a request ``w`` (3,) through a 3 x 4 matrix ``A`` (the wrench map D for
known contacts, the adaptive map A_v, or D of the contact estimates, given anew each tick through
``set_matrix``) to tensions T = [T1y, T1z, T2y, T2z] in {B}, and returns an
``AllocationResult``. None raises or returns NaN for a bad request: a non-finite request gives the
previous tensions flagged ``INFEASIBLE_BEST_EFFORT``.

Objective shared by the constrained allocators (NOTES, "Tension allocation"):
    min ||T||^2 + rho ||A T - w||^2 + mu ||T - T_prev||^2
    s.t. each T_i inside its cone (corrected rows), axis_i . T_i <= tension_max_N.
The exact solver enforces A T = w as a hard equality whenever the constraints allow it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from gcs.core.control.geometry import cone_axis, cone_rows
from gcs.core.types import AllocationResult, AllocationStatus, Cone, Tensions


@dataclass(frozen=True)
class AllocationSettings:
    """Tuning of the constrained allocators, filled from [allocation] (gcs.config holds the defaults)."""

    rho: float  # weight of the soft wrench equality: the soft optimum misses A T = w by about |w| / rho
    mu: float  # smoothing weight on T - T_prev (useful with quadrotors in the loop)
    tension_max_N: float  # bound on each cable's pull along its cone axis
    residual_tol: float  # ||A T - w|| above this is reported as RELAXED
    eps: float  # OSQP eps_abs = eps_rel
    max_iter: int


class Allocator(Protocol):
    """What the controller needs from any allocator."""

    def allocate(self, w: np.ndarray) -> AllocationResult: ...

    def tensions(self, w) -> list[float]:
        """The tensions of ``allocate(w)`` alone, [T1y, T1z, T2y, T2z] (the vehicle layer's nominal
        path needs nothing else, three times per tick)."""
        ...

    def reset(self) -> None: ...

    def set_matrix(self, A) -> None:
        """Allocate through ``A`` (3 x 4, full rank) from now on; cheap when it is unchanged."""
        ...


def matrix_rows(A) -> tuple[tuple[float, ...], ...]:
    """A matrix's rows as plain floats: what the allocators compute with (cheaper than numpy on a
    3 x 4), and what tells a new matrix in ``set_matrix`` from the one they have."""
    return tuple(tuple(map(float, r)) for r in A)


class Constraints:
    """The inequality rows g_k . T + h_k >= 0 shared by the constrained allocators.

    Rows are kept as Python floats: on 4-vectors plain arithmetic is several times faster than
    numpy calls, and this runs every control tick.
    """

    def __init__(self, cones: tuple[Cone, Cone], tension_max_N: float):
        G, names = cone_rows(cones)
        upper = np.zeros((2, 4))
        for i, cone in enumerate(cones):
            upper[i, 2 * i : 2 * i + 2] = -cone_axis(cone)
        self.G = np.vstack([G, upper])
        self.h = np.array([0.0] * 4 + [tension_max_N] * 2)
        self.names = tuple(str(n) for n in names) + ("cable1_tmax", "cable2_tmax")
        # Row k involves only the two components of one cable: keep (first column, g_y, g_z, h_k).
        cable_of_row = (0, 0, 1, 1, 0, 1)
        self._rows = [
            (2 * c, float(self.G[k, 2 * c]), float(self.G[k, 2 * c + 1]), float(self.h[k]))
            for k, c in enumerate(cable_of_row)
        ]

    def margins(self, T) -> list[float]:
        """g_k . T + h_k for every row: >= 0 means satisfied."""
        return [gy * T[j] + gz * T[j + 1] + hk for j, gy, gz, hk in self._rows]

    def active(self, T, tol: float = 1e-6, margins=None) -> tuple[str, ...]:
        """Names of the rows at their bound (``margins`` may be passed when already known)."""
        scale = tol * max(1.0, abs(T[0]), abs(T[1]), abs(T[2]), abs(T[3]))
        if margins is None:
            margins = self.margins(T)
        return tuple([n for n, m in zip(self.names, margins) if m <= scale])

    def satisfied(self, T, tol: float = 1e-6) -> bool:
        scale = tol * max(1.0, max(abs(x) for x in T))
        return all(m >= -scale for m in self.margins(T))


def residual_norm(A_rows, T, w) -> float:
    """||A T - w|| with A given as row tuples (plain floats, see ``Constraints``)."""
    acc = 0.0
    for row, wk in zip(A_rows, w):
        r = row[0] * T[0] + row[1] * T[1] + row[2] * T[2] + row[3] * T[3] - wk
        acc += r * r
    return math.sqrt(acc)


def finite3(w) -> tuple[float, float, float] | None:
    """The request as three floats, or None if any is NaN or infinite."""
    w0, w1, w2 = float(w[0]), float(w[1]), float(w[2])
    return (w0, w1, w2) if abs(w0) + abs(w1) + abs(w2) < math.inf else None


def hold_previous(T_prev, t0: float) -> AllocationResult:
    """The answer to a non-finite request: hold the previous tensions (residual undefined: inf)."""
    return AllocationResult(
        Tensions.from_vector(T_prev), AllocationStatus.INFEASIBLE_BEST_EFFORT, math.inf, (), time.perf_counter() - t0
    )


class PseudoInverseAllocator:
    """T = A^+ w: exact wrench, no cone constraints (the paper's Experiment 1)."""

    def __init__(self, A: np.ndarray):
        self._A_rows: tuple[tuple[float, ...], ...] = ()
        self.set_matrix(A)
        self._T_prev = [0.0] * 4

    def set_matrix(self, A) -> None:
        rows = matrix_rows(A)
        if rows != self._A_rows:
            self._A_rows, self.A = rows, np.array(rows)
            self._pinv_rows = matrix_rows(np.linalg.pinv(self.A))

    def reset(self) -> None:
        self._T_prev = [0.0] * 4

    def allocate(self, w: np.ndarray) -> AllocationResult:
        t0 = time.perf_counter()
        w3 = finite3(w)
        if w3 is None:
            return hold_previous(self._T_prev, t0)
        T = self._solve(w3)
        return AllocationResult(
            Tensions.from_vector(T),
            AllocationStatus.OPTIMAL,
            residual_norm(self._A_rows, T, w3),
            (),
            time.perf_counter() - t0,
        )

    def tensions(self, w) -> list[float]:
        w3 = finite3(w)
        return list(self._T_prev) if w3 is None else self._solve(w3)

    def _solve(self, w3: tuple[float, float, float]) -> list[float]:
        T = [r[0] * w3[0] + r[1] * w3[1] + r[2] * w3[2] for r in self._pinv_rows]
        self._T_prev = T
        return T
