"""Closed-form cone-constrained allocation (NOTES): T = T_p + s n on the line A T = w.

T_p = A^+ w is orthogonal to the null direction n, so ||T||^2 + mu ||T - T_prev||^2 along the line
is a parabola in s with minimiser s* = mu/(1+mu) n . T_prev. Each constraint row bounds s from one
side; s* is clamped into the interval. When the interval is empty the request lies outside the
feasible set, and the soft problem of ``gcs.control.allocation`` is solved exactly over the four
edge rays instead: T = U x, x >= 0, a 4-variable non-negative least squares whose optimum is the
best of the 15 active-set solutions (their inverses are precomputed; only the linear term changes).

The hot path uses Python floats: on 4-vectors that is several times faster than numpy calls.
"""

from __future__ import annotations

import itertools
import time

import numpy as np

from gcs.control.allocation import AllocationSettings, Constraints, _best_effort, residual_norm
from gcs.control.geometry import null_direction
from gcs.frames import unit
from gcs.types import AllocationResult, AllocationStatus, Cone, Tensions


class ExactAllocator:
    """Exact solution of the cone-constrained allocation; the fast default."""

    def __init__(self, A: np.ndarray, cones: tuple[Cone, Cone], settings: AllocationSettings = AllocationSettings()):
        self.A = np.array(A, dtype=float)
        self.settings = settings
        self.constraints = Constraints(cones, settings.tension_max_N)
        self._A_rows = [tuple(map(float, r)) for r in self.A]
        self._pinv_rows = [tuple(map(float, r)) for r in np.linalg.pinv(self.A)]
        self._n = [float(x) for x in null_direction(self.A)]
        self._row_n = [gy * self._n[j] + gz * self._n[j + 1] for j, gy, gz, _ in self.constraints._rows]
        # Edge rays: columns u(min_1), u(max_1) for cable 1 and u(min_2), u(max_2) for cable 2.
        U = np.zeros((4, 4))
        for i, cone in enumerate(cones):
            U[2 * i : 2 * i + 2, 2 * i] = unit(cone.min_rad)
            U[2 * i : 2 * i + 2, 2 * i + 1] = unit(cone.max_rad)
        self._U = U
        rho, mu = settings.rho, settings.mu
        # Soft objective in x: x^T H x - 2 c^T x + const, H = U^T((1+mu) I + rho A^T A) U,
        # c = U^T(rho A^T w + mu T_prev) = C_w w + C_p T_prev.
        H = U.T @ ((1.0 + mu) * np.eye(4) + rho * self.A.T @ self.A) @ U
        self._C_w = rho * U.T @ self.A.T
        self._C_p = mu * U.T
        self._subsets = []
        for r in range(1, 5):
            for idx in itertools.combinations(range(4), r):
                inv = np.linalg.inv(H[np.ix_(idx, idx)])
                self._subsets.append((idx, [tuple(map(float, row)) for row in inv]))
        self._axis_scale = [float(np.cos(0.5 * (c.max_rad - c.min_rad))) for c in cones]
        self._T_prev = [0.0] * 4

    def reset(self) -> None:
        self._T_prev = [0.0] * 4

    def allocate(self, w: np.ndarray) -> AllocationResult:
        t0 = time.perf_counter()
        w0, w1, w2 = float(w[0]), float(w[1]), float(w[2])
        if not (abs(w0) + abs(w1) + abs(w2)) < float("inf"):  # NaN or inf anywhere
            return _best_effort(self._T_prev, self.A, np.asarray(w, dtype=float), t0)
        T_p = [r[0] * w0 + r[1] * w1 + r[2] * w2 for r in self._pinv_rows]
        margins = [gy * T_p[j] + gz * T_p[j + 1] + hk for j, gy, gz, hk in self.constraints._rows]
        lo, hi, feasible = -float("inf"), float("inf"), True
        for m, gn in zip(margins, self._row_n):
            if gn > 1e-12:
                lo = max(lo, -m / gn)
            elif gn < -1e-12:
                hi = min(hi, -m / gn)
            elif m < 0.0:
                feasible = False
        n, Tq = self._n, self._T_prev
        if feasible and lo <= hi:
            mu = self.settings.mu
            s = mu / (1.0 + mu) * (n[0] * Tq[0] + n[1] * Tq[1] + n[2] * Tq[2] + n[3] * Tq[3])
            s = min(max(s, lo), hi)
            T = [T_p[k] + s * n[k] for k in range(4)]
            margins = [m + s * gn for m, gn in zip(margins, self._row_n)]
            status = AllocationStatus.OPTIMAL
        else:
            T = self._relaxed(np.array([w0, w1, w2]))
            margins = None
            status = AllocationStatus.RELAXED
        self._T_prev = T
        return AllocationResult(
            Tensions.from_vector(T),
            status,
            residual_norm(self._A_rows, T, (w0, w1, w2)),
            self.constraints.active(T, margins=margins),
            time.perf_counter() - t0,
        )

    def _relaxed(self, w: np.ndarray) -> list[float]:
        """Soft problem over x >= 0 by active-set enumeration, then the tension cap per cable."""
        c = [float(v) for v in self._C_w @ w + self._C_p @ np.asarray(self._T_prev)]
        best_x, best_gain = [0.0] * 4, 0.0
        for idx, inv in self._subsets:
            x_s = [sum(row[k] * c[i] for k, i in enumerate(idx)) for row in inv]
            if min(x_s) < 0.0:
                continue
            gain = sum(x * c[i] for x, i in zip(x_s, idx))  # cost reduction c_S^T x_S at the optimum
            if gain > best_gain:
                best_gain = gain
                best_x = [0.0] * 4
                for x, i in zip(x_s, idx):
                    best_x[i] = x
        T = [float(v) for v in self._U @ np.array(best_x)]
        for i in range(2):  # the pull along the axis is (a_i + b_i) cos(half width)
            along = (best_x[2 * i] + best_x[2 * i + 1]) * self._axis_scale[i]
            if along > self.settings.tension_max_N:
                T[2 * i] *= self.settings.tension_max_N / along
                T[2 * i + 1] *= self.settings.tension_max_N / along
        return T
