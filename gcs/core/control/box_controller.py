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
    """A box law and an allocator whose matrix matches it (D for ``WrenchPD``, A_v for adaptive)."""

    def __init__(self, law: BoxLaw, allocator: Allocator):
        self.law, self.allocator = law, allocator

    def tick(self, state: BoxState, ref: Reference, dt_s: float) -> BoxCommand:
        request, estimates = self.law.request(state, ref, dt_s)
        return BoxCommand(request, self.allocator.allocate(request), estimates)
