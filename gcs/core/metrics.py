"""Run metrics from a logged run (pure). Definitions are documented in docs/metrics.md."""

from __future__ import annotations

import math

import numpy as np


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else math.nan


def settle_time_s(t: np.ndarray, ok: np.ndarray, t_from: float) -> float | None:
    """Time after ``t_from`` from which ``ok`` stays true to the end; None if it never does."""
    after = t >= t_from
    bad = np.nonzero(after & ~ok)[0]
    if len(bad) == 0:
        return 0.0
    last_bad = bad[-1]
    if last_bad + 1 >= len(t):
        return None
    return float(t[last_bad + 1] - t_from)


def window_metrics(columns: dict[str, np.ndarray], window_s: tuple[float, float]) -> dict:
    """RMS and maximum tracking errors over t in ``window_s`` (NaN when the window is empty)."""
    t = columns["t_s"]
    win = (t >= window_s[0]) & (t <= window_s[1])
    return {
        "window_s": [float(w) for w in window_s],
        "rms_pos_m": _rms(columns["pos_err_m"][win]),
        "rms_theta_deg": _rms(columns["theta_err_deg"][win]),
        "max_pos_err_m": float(np.max(columns["pos_err_m"][win])) if win.any() else math.nan,
    }


def disturbance_metrics(
    columns: dict[str, np.ndarray],
    disturbance_s: tuple[float, float],
    recovery_tol_m: float = 0.005,
    recovery_tol_deg: float = 0.5,
) -> dict:
    """Peaks from the disturbance's start, recovery times from its end (None: never back for good)."""
    t, start, end = columns["t_s"], float(disturbance_s[0]), float(disturbance_s[1])
    pos, theta = columns["pos_err_m"], np.abs(columns["theta_err_deg"])
    after = t >= start
    return {
        "disturbance_s": [start, end],
        "recovery_time_5mm_s": settle_time_s(t, pos < recovery_tol_m, end),
        "recovery_time_2cm_s": settle_time_s(t, pos < 0.02, end),
        "recovery_time_theta_0p5deg_s": settle_time_s(t, theta < recovery_tol_deg, end),
        "peak_pos_err_after_disturbance_m": float(np.max(pos[after])) if after.any() else math.nan,
        "peak_theta_err_after_disturbance_deg": float(np.max(theta[after])) if after.any() else math.nan,
    }


def run_metrics(
    columns: dict[str, np.ndarray],
    window_s: tuple[float, float],
    slip_events: int,
    disturbance_s: tuple[float, float] | None = None,
    recovery_tol_m: float = 0.005,
    recovery_tol_deg: float = 0.5,
) -> dict:
    """The summary.json metrics of one run; ``disturbance_s``: (start, end) of the first disturbance
    (a mass or inertia step ends as it starts, a gust after its duration)."""
    t = columns["t_s"]
    win = (t >= window_s[0]) & (t <= window_s[1])
    tensions = np.concatenate([columns["tension1_N"], columns["tension2_N"]])
    violation = np.maximum(columns["cone_violation1_deg"], columns["cone_violation2_deg"])
    status = columns["alloc_status"]
    m = {
        **window_metrics(columns, window_s),
        "max_cone_violation_deg": float(np.max(violation)),
        "min_tension_N": float(np.min(tensions)),
        "max_tension_N": float(np.max(tensions)),
        "tension_range_in_window_N": (
            [float(np.min(in_win)), float(np.max(in_win))]
            if (in_win := np.concatenate([columns["tension1_N"][win], columns["tension2_N"][win]])).size
            else None
        ),
        "slip_events": int(slip_events),
        "alloc_relaxed_fraction": float(np.mean(status == "relaxed")),
        "alloc_best_effort_ticks": int(np.sum(status == "infeasible-best-effort")),
        "completed_s": float(t[-1]),
    }
    if disturbance_s is not None:
        m.update(disturbance_metrics(columns, disturbance_s, recovery_tol_m, recovery_tol_deg))
    mass_hat = columns["mass_hat_kg"]
    if np.isfinite(mass_hat).any():
        truth = columns["mass_true_kg"]
        m["mass_estimate_final_kg"] = float(mass_hat[-1])
        m["mass_true_final_kg"] = float(truth[-1])
        within = np.abs(mass_hat - truth) <= 0.02 * truth
        m["mass_estimate_within_2pct_from_s"] = (
            None if (t_settle := settle_time_s(t, within, 0.0)) is None else float(t[0] + t_settle)
        )
    return m


def full_metrics(columns: dict[str, np.ndarray], after_s: float = 1.0) -> dict:
    """Extra metrics of the full plant: slack cables and releases."""
    t = columns["t_s"]
    late = t >= after_s
    attached = (columns["attached1"] > 0) & (columns["attached2"] > 0)
    slack = ((columns["cable1_N"] <= 0) | (columns["cable2_N"] <= 0)) & attached
    return {
        "slack_fraction_after_1s": float(np.mean(slack[late])) if late.any() else math.nan,
        "released": bool(not attached.all()),
        "release_time_s": float(t[np.argmin(attached)]) if not attached.all() else None,
    }
