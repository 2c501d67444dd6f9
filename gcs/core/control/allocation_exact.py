"""Closed-form cone-constrained allocation (NOTES): T = T_p + s n on the line A T = w.

T_p = A^+ w is orthogonal to the null direction n, so ||T||^2 + mu ||T - T_prev||^2 along the line
is a parabola in s with minimiser s* = mu/(1+mu) n . T_prev. Each constraint row bounds s from one
side; s* is clamped into the interval. When the interval is empty the request lies outside the
feasible set, and the soft problem of ``gcs.core.control.allocation`` is solved exactly over the four
edge rays instead: T = U x, x >= 0, a 4-variable QP in the ray weights x >= 0 (with the tension caps)
whose optimum is the cheapest feasible active-set solution; those are precomputed, since only the
linear term changes between calls.

The hot path uses Python floats: on 4-vectors that is several times faster than numpy calls.
"""

from __future__ import annotations

import itertools
import math
import time

import numpy as np

from gcs.core.control.allocation import (
    AllocationSettings,
    Constraints,
    finite3,
    hold_previous,
    matrix_rows,
    residual_norm,
)
from gcs.core.control.geometry import null_direction
from gcs.core.frames import unit
from gcs.core.types import AllocationResult, AllocationStatus, Cone, Tensions


class ExactAllocator:
    """Exact solution of the cone-constrained allocation; the fast default."""

    def __init__(self, A: np.ndarray, cones: tuple[Cone, Cone], settings: AllocationSettings):
        self.settings = settings
        self.constraints = Constraints(cones, settings.tension_max_N)
        # Edge rays: columns u(min_1), u(max_1) for cable 1 and u(min_2), u(max_2) for cable 2.
        U = np.zeros((4, 4))
        for i, cone in enumerate(cones):
            U[2 * i : 2 * i + 2, 2 * i] = unit(cone.min_rad)
            U[2 * i : 2 * i + 2, 2 * i + 1] = unit(cone.max_rad)
        self._U = U
        self._C_p = settings.mu * U.T
        # Cap per cable in ray coordinates: (a_i + b_i) cos(half width_i) <= tension_max_N.
        self._cap_sum = [settings.tension_max_N / float(np.cos(0.5 * (c.max_rad - c.min_rad))) for c in cones]
        self._T_prev = [0.0] * 4
        self._A_rows: tuple[tuple[float, ...], ...] = ()
        self.set_matrix(A)
        self._soft()  # a fixed matrix pays for the relaxed path's tables once, here

    def set_matrix(self, A) -> None:
        """Allocate through ``A`` (3 x 4, full rank) from now on; a no-op when it is the current one.

        The line's data (A^+, the null direction) are rebuilt at once; the relaxed path's tables
        only when a relaxed solve needs them (rarely: the request left the feasible set)."""
        rows = matrix_rows(A)
        if rows == self._A_rows:
            return
        self._A_rows, self.A = rows, np.array(rows)
        self._pinv_rows = matrix_rows(np.linalg.pinv(self.A))
        self._n = [float(x) for x in null_direction(self.A)]
        self._rows_n = [
            (j, gy, gz, hk, gy * self._n[j] + gz * self._n[j + 1]) for j, gy, gz, hk in self.constraints._rows
        ]
        self._candidates: list | None = None

    def _soft(self) -> list:
        """The relaxed path's tables for the current matrix (built on first use after a change)."""
        if self._candidates is None:
            U, rho, mu = self._U, self.settings.rho, self.settings.mu
            # Soft objective in x: x^T H x - 2 c^T x + const, H = U^T((1+mu) I + rho A^T A) U,
            # c = U^T(rho A^T w + mu T_prev) = C_w w + C_p T_prev.
            H = U.T @ ((1.0 + mu) * np.eye(4) + rho * self.A.T @ self.A) @ U
            self._C_w = rho * U.T @ self.A.T
            self._H = [tuple(map(float, row)) for row in H]
            self._candidates = self._active_sets(H, self._cap_sum)
        return self._candidates

    def reset(self) -> None:
        self._T_prev = [0.0] * 4

    def set_previous(self, T) -> None:
        """Set the tensions the smoothing term pulls towards (normally the last answer)."""
        self._T_prev = [float(x) for x in T]

    def allocate(self, w: np.ndarray) -> AllocationResult:
        t0 = time.perf_counter()
        w3 = finite3(w)
        if w3 is None:
            return hold_previous(self._T_prev, t0)
        T, margins, status = self._solve(w3, with_margins=True)
        return AllocationResult(
            Tensions.from_vector(T),
            status,
            residual_norm(self._A_rows, T, w3),
            self.constraints.active(T, margins=margins),
            time.perf_counter() - t0,
        )

    def tensions(self, w) -> list[float]:
        """The tensions ``allocate`` would return, alone (no status, residual or timing)."""
        w3 = finite3(w)
        return list(self._T_prev) if w3 is None else self._solve(w3, with_margins=False)[0]

    def _solve(self, w3, with_margins: bool) -> tuple[list[float], list[float] | None, AllocationStatus]:
        """(T, constraint margins at T if asked for and known, status); T becomes the previous tensions."""
        w0, w1, w2 = w3
        T_p = [r0 * w0 + r1 * w1 + r2 * w2 for r0, r1, r2 in self._pinv_rows]
        # One pass over the rows: margin at T_p, and the bound it puts on s (row . n = gn).
        lo, hi, feasible = -math.inf, math.inf, True
        margins_p: list[float] = []
        for j, gy, gz, hk, gn in self._rows_n:
            m = gy * T_p[j] + gz * T_p[j + 1] + hk
            margins_p.append(m)
            if gn > 1e-12:
                v = -m / gn
                if v > lo:
                    lo = v
            elif gn < -1e-12:
                v = -m / gn
                if v < hi:
                    hi = v
            elif m < 0.0:
                feasible = False
        margins: list[float] | None
        if feasible and lo <= hi:
            n, Tq, mu = self._n, self._T_prev, self.settings.mu
            s = mu / (1.0 + mu) * (n[0] * Tq[0] + n[1] * Tq[1] + n[2] * Tq[2] + n[3] * Tq[3]) if mu else 0.0
            s = lo if s < lo else (hi if s > hi else s)
            T = [T_p[0] + s * n[0], T_p[1] + s * n[1], T_p[2] + s * n[2], T_p[3] + s * n[3]]
            margins = [m + s * row[4] for m, row in zip(margins_p, self._rows_n)] if with_margins else None
            status = AllocationStatus.OPTIMAL
        else:
            T = self._relaxed(np.array(w3))
            margins = None
            status = AllocationStatus.RELAXED
        self._T_prev = T
        return T, margins, status

    @staticmethod
    def _active_sets(H: np.ndarray, cap_sum: list[float]) -> list:
        """Precomputed KKT solutions of every active set of the soft problem over the rays.

        Constraints: x >= 0 and x_{2i} + x_{2i+1} <= cap_sum[i]. For free variables F and active
        caps C, x_F = X c_F + x0 solves min x_F^T H_FF x_F - 2 c_F^T x_F with the caps in C tight.
        A convex QP's optimum is the cheapest feasible one of these.
        """
        out = []
        for r in range(1, 5):
            for F in itertools.combinations(range(4), r):
                for C in ((), (0,), (1,), (0, 1)):
                    if any(not (2 * i in F or 2 * i + 1 in F) for i in C):
                        continue  # a cap on a cable whose rays are both at zero cannot be active
                    E = np.array([[1.0 if j // 2 == i else 0.0 for j in F] for i in C]).reshape(len(C), r)
                    K = np.block([[2.0 * H[np.ix_(F, F)], E.T], [E, np.zeros((len(C), len(C)))]])
                    M = np.linalg.inv(K)
                    X = 2.0 * M[:r, :r]
                    x0 = M[:r, r:] @ np.array([cap_sum[i] for i in C]) if C else np.zeros(r)
                    out.append((F, C, [tuple(map(float, row)) for row in X], [float(v) for v in x0]))
        return sorted(out, key=lambda cand: len(cand[1]) > 0)  # cap-free sets first (see _relaxed)

    def _relaxed(self, w: np.ndarray) -> list[float]:
        """The soft problem over the edge rays, exactly: the best feasible active-set solution."""
        candidates = self._soft()
        c = [float(v) for v in self._C_w @ w + self._C_p @ np.asarray(self._T_prev)]
        cap0, cap1 = self._cap_sum
        best_x, best_cost, capped = [0.0] * 4, 0.0, False
        for F, C, X, x0 in candidates:
            if C and not capped:
                break  # the best cap-free solution respects the caps, so it is the optimum
            x_F = [sum(row[k] * c[j] for k, j in enumerate(F)) + b for row, b in zip(X, x0)]
            if min(x_F) < -1e-12:
                continue
            x = [0.0] * 4
            for v, j in zip(x_F, F):
                x[j] = max(v, 0.0)
            if x[0] + x[1] > cap0 * (1 + 1e-9) or x[2] + x[3] > cap1 * (1 + 1e-9):
                capped = True
                continue
            # At an active set's stationary point the cost x^T H x - 2 c^T x is -c^T x without caps.
            cost = self._cost(x, c, F) if C else -sum(x[j] * c[j] for j in F)
            if cost < best_cost:
                best_cost, best_x = cost, x
        return [float(v) for v in self._U @ np.array(best_x)]

    def _cost(self, x: list[float], c: list[float], F) -> float:
        H = self._H
        return sum(x[i] * H[i][j] * x[j] for i in F for j in F) - 2.0 * sum(x[j] * c[j] for j in F)
