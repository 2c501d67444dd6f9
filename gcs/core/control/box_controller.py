"""One controller tick: reference -> request (wrench or adaptive v) -> tension allocation."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from gcs.core.control.allocation import Allocator
from gcs.core.types import AllocationResult, BoxState, Estimates, Reference


class BoxLaw(Protocol):
    def request(self, state: BoxState, ref: Reference, dt_s: float) -> tuple[np.ndarray, Estimates | None]: ...


@dataclass(frozen=True, eq=False)
class BoxCommand:
    """What one tick produced: the allocation request, its allocation, and estimates if any."""

    request: np.ndarray  # (3,) w = [f_y^B N, f_z^B N, tau N m], or the adaptive v (N, N, N)
    allocation: AllocationResult
    estimates: Estimates | None


class BoxController:
    """A box law and an allocator whose matrix matches it (D for ``WrenchPD``, A_v for the symmetric
    adaptive law, D of the contact estimates for the independent one).

    A law with ``varying_matrix`` true gives its allocation matrix as ``matrix`` after each request
    and takes the allocated tensions back through ``learn`` (its contact estimates move with them).
    """

    def __init__(self, law: BoxLaw, allocator: Allocator):
        self.law, self.allocator = law, allocator
        self._varying = bool(getattr(law, "varying_matrix", False))

    def tick(self, state: BoxState, ref: Reference, dt_s: float) -> BoxCommand:
        law = self.law
        request, estimates = law.request(state, ref, dt_s)
        if not self._varying:
            return BoxCommand(request, self.allocator.allocate(request), estimates)
        self.allocator.set_matrix(law.matrix)  # type: ignore[attr-defined]
        allocation = self.allocator.allocate(request)
        law.learn(allocation.tensions)  # type: ignore[attr-defined]
        return BoxCommand(request, allocation, estimates)
