"""Cone-constrained allocation as a QP in OSQP, set up once and updated each tick.

Only the linear term q changes between ticks when the matrix A is fixed, so each call is
``update(q=...)`` followed by a warm-started ``solve``. A matrix that moves (``set_matrix``: the
independent adaptive law's D of its contact estimates) enters the objective, not the constraints:
P's values are updated (``update(Px=...)``, the same sparsity, set up dense for it) and q with them.
OSQP's status is checked against its enum; anything but SOLVED falls back to the exact solver's
answer, flagged best-effort. Every call into osqp goes through ``OsqpProblem``, the one place that
knows osqp's private attributes.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp  # osqp takes its matrices in scipy's CSC format

from gcs.core.control.allocation import (
    AllocationSettings,
    Constraints,
    finite3,
    hold_previous,
    matrix_rows,
    residual_norm,
)
from gcs.core.control.allocation_exact import ExactAllocator
from gcs.core.types import AllocationResult, AllocationStatus, Cone, Tensions

_SOLVED = osqp.SolverStatus.OSQP_SOLVED
# Dense upper triangle of the 4 x 4 tension block, then the z entry: CSC row indices and column starts.
_TRIU_ROWS = np.array([i for j in range(4) for i in range(j + 1)] + [4])
_TRIU_INDPTR = np.array([0, 1, 3, 6, 10, 11])


class OsqpProblem:
    """An OSQP problem set up once whose linear term changes between solves (osqp 1.x).

    The public ``OSQP.solve()`` builds a namespace of every info field on each call, which costs
    more than the solve itself on a problem this small. So, when the extension object it wraps
    (``OSQP._solver``, private) is there and has what ``solve`` uses, that is called directly; else
    (another osqp, or ``fast=False``) the public API. Both run the same C calls: the same answers.
    """

    def __init__(self, P, q, A, lower, upper, fast: bool = True, **settings):
        self.solver = osqp.OSQP()
        self.solver.setup(P, q, A, lower, upper, **settings)  # lower <= A x <= upper (OSQP's l, u)
        self._x0, self._y0 = np.zeros(self.solver.n), np.zeros(self.solver.m)  # a cold start's iterates
        self._ext = self.private_extension(self.solver) if fast else None

    @property
    def fast(self) -> bool:
        """Whether solves go through osqp's private extension object."""
        return self._ext is not None

    @staticmethod
    def private_extension(solver):
        """The extension object of a set-up ``osqp.OSQP`` if it has what ``solve`` calls (probed
        without solving, which would move the warm start), else None."""
        ext: Any = getattr(solver, "_solver", None)  # private and untyped: probed, None fails the probe
        try:
            usable = (
                all(callable(getattr(ext, f)) for f in ("update_data_vec", "warm_start", "solve"))
                and len(ext.solution.x) == solver.n
                and isinstance(ext.info.status_val, int)
            )
        except (AttributeError, TypeError):
            usable = False
        return ext if usable else None

    def update_P(self, P_x: np.ndarray) -> None:
        """New values of P's stored entries (same sparsity, CSC order of its upper triangle)."""
        if self._ext is not None:
            self._ext.update_data_mat(P_x=P_x, P_i=None, A_x=None, A_i=None)
        else:
            self.solver.update(Px=P_x)

    def solve(self, q: np.ndarray, cold: bool = False) -> tuple[list[float], bool]:
        """(x, whether OSQP reports SOLVED) with the linear term set to ``q``, warm-started from the
        previous solution unless ``cold``."""
        ext = self._ext
        if ext is not None:
            ext.update_data_vec(q, None, None)
            if cold:
                ext.warm_start(self._x0, self._y0)
            ext.solve()
            # Each .solution / .info access copies the struct: read each once.
            return ext.solution.x.tolist(), ext.info.status_val == _SOLVED
        self.solver.update(q=q)
        if cold:
            self.solver.warm_start(x=self._x0, y=self._y0)
        result = self.solver.solve(raise_error=False)
        return result.x.tolist(), result.info.status_val == _SOLVED


class OsqpAllocator:
    """The QP of ``gcs.core.control.allocation`` solved by OSQP (eps <= 1e-6, polish on).

    ``fast=False`` keeps to osqp's public API (see ``OsqpProblem``).
    """

    def __init__(
        self,
        A: np.ndarray,
        cones: tuple[Cone, Cone],
        settings: AllocationSettings,
        fast: bool = True,
        varying: bool = False,
    ):
        """``varying=True`` sets P up with every entry of its upper triangle stored, so that
        ``set_matrix`` can change it (a fixed matrix keeps the sparse P it always had)."""
        self.settings = settings
        self.constraints = Constraints(cones, settings.tension_max_N)
        self._fallback = ExactAllocator(A, cones, settings)
        self._varying, self._fallback_stale = varying, False
        mu = settings.mu
        G, h = self.constraints.G, self.constraints.h
        self._load(matrix_rows(A))
        # Variables [T (4), z]. z is pinned to 0 by an equality row: OSQP counts equality rows as
        # active, so polishing always runs (with no active row its C code prints to stdout on
        # every solve). z costs nothing: its optimum is 0.
        P = self._P(self.A)
        if varying:
            P_csc = sp.csc_matrix((self._P_values(P), _TRIU_ROWS, _TRIU_INDPTR), shape=(5, 5))
        else:
            P_csc = sp.triu(sp.csc_matrix(P), format="csc")
        A_c = np.zeros((len(h) + 1, 5))
        A_c[: len(h), :4] = G
        A_c[len(h), 4] = 1.0
        infinity = 1e30  # OSQP_INFTY
        self._qp = OsqpProblem(
            P_csc,
            np.zeros(5),
            sp.csc_matrix(A_c),
            np.append(-h, 0.0),
            np.append(np.full(len(h), infinity), 0.0),
            verbose=False,
            eps_abs=settings.eps,
            eps_rel=settings.eps,
            polishing=True,
            max_iter=settings.max_iter,
            warm_starting=True,
            fast=fast,
        )
        self._q = np.zeros(5)
        self._q_p = -2.0 * mu * np.eye(4)
        self._T_prev = [0.0] * 4

    def _load(self, rows: tuple[tuple[float, ...], ...]) -> None:
        self._A_rows, self.A = rows, np.array(rows)
        self._q_w = -2.0 * self.settings.rho * self.A.T  # q = q_w w + q_p T_prev

    def _P(self, A: np.ndarray) -> np.ndarray:
        P = np.zeros((5, 5))
        P[:4, :4] = 2.0 * ((1.0 + self.settings.mu) * np.eye(4) + self.settings.rho * A.T @ A)
        P[4, 4] = 2.0
        return P

    @staticmethod
    def _P_values(P: np.ndarray) -> np.ndarray:
        """P's upper triangle in the dense pattern's CSC order (``_TRIU_ROWS``)."""
        return np.array([P[i, j] for j in range(4) for i in range(j + 1)] + [P[4, 4]])

    def set_matrix(self, A) -> None:
        """Allocate through ``A`` from now on (needs ``varying=True``; a no-op when unchanged)."""
        rows = matrix_rows(A)
        if rows == self._A_rows:
            return
        if not self._varying:
            raise ValueError("this OsqpAllocator was set up for a fixed matrix (varying=False)")
        self._load(rows)
        self._qp.update_P(self._P_values(self._P(self.A)))
        self._fallback_stale = True  # the fallback takes the matrix only when it is needed

    def reset(self) -> None:
        self._T_prev = [0.0] * 4
        self._fallback.reset()

    def set_previous(self, T) -> None:
        """Set the tensions the smoothing term pulls towards (normally the last answer)."""
        self._T_prev = [float(x) for x in T]

    def allocate(self, w: np.ndarray, warm: bool = True) -> AllocationResult:
        """Solve for ``w``; ``warm=False`` discards the previous iterate (for cold-start timing)."""
        t0 = time.perf_counter()
        w3 = finite3(w)
        if w3 is None:
            return hold_previous(self._T_prev, t0)
        q = self._q[:4]  # written in place: the array OSQP is updated from
        np.matmul(self._q_w, w3, out=q)
        if self.settings.mu:
            q += self._q_p @ np.array(self._T_prev)
        x, solved = self._qp.solve(self._q, cold=not warm)
        if not solved and warm:  # a warm start far from the answer (the matrix moved): once more from zero
            x, solved = self._qp.solve(self._q, cold=True)
        T = x[:4]
        if not solved or not all(math.isfinite(v) for v in T):
            if self._fallback_stale:
                self._fallback.set_matrix(self.A)
                self._fallback_stale = False
            self._fallback.set_previous(self._T_prev)
            fb = self._fallback.allocate(w)
            self._T_prev = fb.tensions.as_vector().tolist()
            return AllocationResult(
                fb.tensions,
                AllocationStatus.INFEASIBLE_BEST_EFFORT,
                fb.residual_N,
                fb.active,
                time.perf_counter() - t0,
            )
        self._T_prev = T
        residual = residual_norm(self._A_rows, T, w3)
        status = AllocationStatus.OPTIMAL if residual <= self.settings.residual_tol else AllocationStatus.RELAXED
        return AllocationResult(
            Tensions.from_vector(T), status, residual, self.constraints.active(T), time.perf_counter() - t0
        )

    def tensions(self, w) -> list[float]:
        """The tensions of ``allocate(w)`` (this solver has no cheaper path)."""
        return self.allocate(w).tensions.as_vector().tolist()
