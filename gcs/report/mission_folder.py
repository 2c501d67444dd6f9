"""A mission's run folder, the same for ``launch``, ``connect`` and ``simulate --mission``.

summary.json (the verdict first: completed, cause, causes; then phases, failsafes, tracking metrics,
loop timing and whatever the caller adds; strict JSON), mission.csv (one row per control tick,
docs/run-log.md) and the figures (the mission's phases shaded): tracking.png, tensions.png,
path.png (the box in the y-z plane), estimates.png (adaptive runs). The
summary is written last, whole, and then the folder's in-progress mark goes (gcs.report.run_folder).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gcs.config import ExperimentConfig
from gcs.core.metrics import window_metrics
from gcs.core.records import RUN_COLUMNS, TEXT_COLUMNS
from gcs.core.verdict import Verdict
from gcs.report.jsonfile import write_json
from gcs.report.run_folder import end_run

TRACK_SETTLE_S = 5.0  # the tracking metrics skip the hand-over from the transfer


@dataclass
class MissionLog:
    """What the figures read: a name and the columns (``plots`` takes any object with these)."""

    name: str
    columns: dict[str, np.ndarray]
    events: list[tuple[float, str]] = field(default_factory=list)


def mission_columns(rows: list[tuple]) -> dict[str, np.ndarray]:
    return {
        k: np.array([r[i] for r in rows], dtype=object if k in TEXT_COLUMNS else float)
        for i, k in enumerate(RUN_COLUMNS)
    }


def tracking_metrics(c: dict[str, np.ndarray], phases: list[tuple[str, float]]) -> dict:
    """RMS and maximum errors over the track phase after its first seconds (docs/metrics.md)."""
    starts = dict(phases)
    if "track" not in starts:
        return {}
    t0 = starts["track"] + TRACK_SETTLE_S
    end = min([t for _, t in phases if t > starts["track"]] or [c["t_s"][-1]])
    if end <= t0:
        return {}
    out = window_metrics(c, (t0, end))
    out["mass_estimate_final_kg"] = float(c["mass_hat_kg"][-1])
    return out


def write_mission_folder(
    cfg: ExperimentConfig,
    out: Path,
    *,
    rows: list[tuple],
    phases: list[tuple[str, float]],
    failsafes: list[str],
    verdict: Verdict,
    preflight_passed: bool,
    title: str,
    extra: dict | None = None,
) -> dict:
    """Write everything; returns the summary."""
    tracking: dict = {}
    if rows:
        from gcs.report import plots
        from gcs.report.runlog import write_csv

        c = mission_columns(rows)
        write_csv(out / "mission.csv", c)
        plots.tracking_figure(out / "tracking.png", [MissionLog("mission", c)], title)
        plots.tensions_figure(
            out / "tensions.png",
            MissionLog(
                "mission",
                {
                    "t_s": c["t_s"],
                    "phase": c["phase"],
                    "tension1_N": np.hypot(c["T1y_B_N"], c["T1z_B_N"]),
                    "tension2_N": np.hypot(c["T2y_B_N"], c["T2z_B_N"]),
                    "angle1_deg": c["cable1_angle_B_deg"],
                    "angle2_deg": c["cable2_angle_B_deg"],
                },
            ),
            (cfg.cones.cable1_deg, cfg.cones.cable2_deg),
        )
        from gcs.report.path_plot import box_corners_B, path_figure

        ground = cfg.plant.ground_z_m if cfg.plant is not None else None
        path_figure(out / "path.png", MissionLog("mission", c), box_corners_B(cfg), ground, f"{title}: the box path")
        if np.isfinite(c["mass_hat_kg"].astype(float)).any():
            from gcs.build import estimate_bounds_columns
            from gcs.core.records import truth_values

            b, n = cfg.box, len(c["t_s"])
            truth = truth_values(b.mass_kg, b.inertia_kgm2, b.p1_B_m, b.p2_B_m)
            c_est = dict(c, **{k: np.full(n, v) for k, v in truth.items()})
            plots.estimates_figure(out / "estimates.png", [MissionLog("mission", c_est)], estimate_bounds_columns(cfg))
        tracking = tracking_metrics(c, phases)
    summary = {
        "completed": verdict.completed,
        "cause": verdict.cause,
        "causes": list(verdict.causes),
        "preflight_passed": preflight_passed,
        "phases": [{"name": n, "t_s": t} for n, t in phases],
        "failsafes": failsafes,
        "tracking": tracking,
        **(extra or {}),
    }
    write_json(out / "summary.json", summary)
    end_run(out)
    return summary


def loop_timing(
    compute_s: list[float], lateness_s: list[float] = (), pose_age_at_send_s: list[float] = (), overruns: int = 0
) -> dict:
    """Percentiles of the loop's timing in milliseconds (what the bench and the tests judge)."""
    out: dict = {"ticks": len(compute_s), "overruns": overruns}
    for name, values in (("lateness", lateness_s), ("compute", compute_s), ("pose_age_at_send", pose_age_at_send_s)):
        if len(values):
            v = np.asarray(values) * 1e3
            out[name + "_ms"] = {
                "p50": float(np.percentile(v, 50)),
                "p99": float(np.percentile(v, 99)),
                "max": float(v.max()),
            }
    return out
