"""Where a log-scale error panel should end: above the round-off, not at an arbitrary 1e-9 floor."""

from __future__ import annotations

import numpy as np

DYNAMIC_RANGE = 1e-4  # four decades below the largest error: what a reader compares on a page
POSITION_RESOLUTION_M = 1e-6  # below 1 um a position error is round-off (float32 mocap, float64 sums)
ANGLE_RESOLUTION_DEG = 1e-6


def log_limits(values, resolution: float) -> tuple[float, float] | None:
    """(lo, hi) for a log axis over ``values``: lo is ``DYNAMIC_RANGE`` below the peak, or lower when
    the signal spends time below that (a third of its 5th percentile above the resolution: a steady
    0.01 mm after a 1 m start stays visible), and never below ``resolution``. None when the whole
    signal is below ``resolution`` (round-off): plot it as exactly 0 on a linear axis."""
    v = np.abs(np.asarray(values, dtype=float))
    v = v[np.isfinite(v)]
    if v.size == 0 or float(v.max()) < resolution:
        return None
    hi = float(v.max())
    low = float(np.percentile(v[v >= resolution], 5))
    lo = max(min(DYNAMIC_RANGE * hi, low / 3.0), resolution)
    return lo, hi * 1.5


def is_round_off(values, resolution: float) -> bool:
    """True when every finite value is below ``resolution`` in magnitude (or there is none)."""
    v = np.abs(np.asarray(values, dtype=float))
    v = v[np.isfinite(v)]
    return v.size == 0 or float(v.max()) < resolution


def round_off_note(values, unit: str) -> str:
    v = np.abs(np.asarray(values, dtype=float))
    v = v[np.isfinite(v)]
    if v.size == 0:
        return "no finite values"
    peak = float(v.max())
    return f"exactly 0 (round-off: |max| {peak:.1g} {unit})"
