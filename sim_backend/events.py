"""Scheduled changes to the simulated world, applied when simulation time reaches ``t_s``."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from sim_backend.box_plant import BoxTruth


@dataclass(frozen=True)
class MassStep:
    t_s: float
    mass_kg: float

    def apply(self, box: BoxTruth) -> BoxTruth:
        return dataclasses.replace(box, mass_kg=self.mass_kg)

    def describe(self) -> str:
        return f"mass -> {self.mass_kg:g} kg"


@dataclass(frozen=True)
class InertiaStep:
    t_s: float
    inertia_kgm2: float

    def apply(self, box: BoxTruth) -> BoxTruth:
        return dataclasses.replace(box, inertia_kgm2=self.inertia_kgm2)

    def describe(self) -> str:
        return f"inertia -> {self.inertia_kgm2:g} kg m^2"


@dataclass(frozen=True)
class Wind:
    """The wind's force on the box from ``t_s`` on (a gust's end is a ``Wind`` back to the earlier one)."""

    t_s: float
    force_W_N: tuple[float, float]

    def apply(self, box: BoxTruth) -> BoxTruth:
        return dataclasses.replace(box, wind_W_N=self.force_W_N)

    def describe(self) -> str:
        return f"wind on box {self.force_W_N[0]:+.2f}, {self.force_W_N[1]:+.2f} N"


Event = MassStep | InertiaStep | Wind
