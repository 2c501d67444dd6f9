"""Normalized thrust <-> newtons: the one place both the GCS and the plant convert.

PX4 treats normalized thrust as linear in force with the hover thrust ``MPC_THR_HOVER``:
``F = m g thrust / thr_hover``, saturated at thrust 1 (so the maximum is m g / thr_hover).
The GCS must use the same mass and hover thrust as the vehicle, or every setpoint is off by the ratio.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class ThrustModel:
    mass_kg: float
    thr_hover: float  # MPC_THR_HOVER
    gravity_mps2: float
    _max_force_N: float = field(init=False, repr=False, compare=False)  # set in __post_init__

    def __post_init__(self):
        if not (self.mass_kg > 0 and 0.0 < self.thr_hover < 1.0):
            raise ValueError("thrust model needs mass > 0 and 0 < thr_hover < 1")
        # Computed once: both conversions run for every vehicle at every control tick.
        object.__setattr__(self, "_max_force_N", self.mass_kg * self.gravity_mps2 / self.thr_hover)

    @property
    def max_force_N(self) -> float:
        return self._max_force_N

    def to_newtons(self, thrust_norm: float) -> float:
        """Collective force for a normalized thrust (clipped to [0, 1])."""
        return min(max(thrust_norm, 0.0), 1.0) * self._max_force_N

    def to_norm(self, force_N: float) -> float:
        """Normalized thrust for a collective force (clipped to [0, 1])."""
        return min(max(force_N / self._max_force_N, 0.0), 1.0)
