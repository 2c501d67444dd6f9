"""Wiring of one mission run: links, box source, core objects, runtime, Ctrl-C, and the run folder.

Shared by `launch` (against the emulator) and `connect` (against real PX4 vehicles).
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import signal
import sys
from pathlib import Path

import numpy as np

from gcs.config import ExperimentConfig
from gcs.experiments import build_controller, build_layer, plant_params_of, trajectory_of
from gcs.core.metrics import window_metrics
from gcs.flight.runtime import RUN_COLUMNS, MissionResult, Runtime
from gcs.flight.wiring import make_box_source, make_links, runtime_settings

log = logging.getLogger("catenary.launch")
TEXT_COLUMNS = ("phase", "alloc_status")


class _Progress:
    """One status line on stderr, refreshed each second of mission time."""

    def __init__(self):
        self.last = -1.0

    def __call__(self, phase: str, t_mission_s: float, err_m: float, tensions_N: tuple[float, float]) -> None:
        if t_mission_s - self.last >= 1.0 or t_mission_s < self.last:
            self.last = t_mission_s
            sys.stderr.write(f"\r  t = {t_mission_s:6.1f} s  {phase:<14} |r - r_d| = {err_m * 1e3:7.1f} mm  "
                             f"T = {tensions_N[0]:5.2f}, {tensions_N[1]:5.2f} N   ")
            sys.stderr.flush()


async def fly_mission(cfg: ExperimentConfig, out: Path, lockstep: bool, observers=(), *, send_setpoints: bool = True,
                      arm: bool = True) -> MissionResult:
    """Fly (or, with ``send_setpoints`` False, only compute) the mission; Ctrl-C asks for the descent."""
    links = make_links(cfg, out)
    box = make_box_source(cfg)
    run = cfg.runs[0]
    controller = build_controller(cfg, run)
    layer = build_layer(cfg, run, controller, plant_params_of(cfg))
    runtime = Runtime(links, box, controller, layer, trajectory_of(cfg), runtime_settings(cfg, send_setpoints=send_setpoints, arm=arm),
                      lockstep, _Progress(), observers)
    loop = asyncio.get_running_loop()
    loop.add_signal_handler(signal.SIGINT, runtime.abort)
    for link in links:
        await link.open()
    await box.open()
    try:
        return await runtime.run()
    finally:
        loop.remove_signal_handler(signal.SIGINT)
        for link in links:
            await link.close()
        box.close()
        sys.stderr.write("\n")


def mission_columns(result: MissionResult) -> dict[str, np.ndarray]:
    return {k: np.array([r[i] for r in result.rows], dtype=object if k in TEXT_COLUMNS else float)
            for i, k in enumerate(RUN_COLUMNS)}


def write_run_folder(cfg: ExperimentConfig, out: Path, result: MissionResult, extra: dict) -> dict:
    """mission.csv, the figures of `simulate`, and summary.json; returns the summary."""
    tracking: dict = {}
    if result.rows:
        from gcs.report import plots
        from gcs.report.runlog import write_csv
        from sim_backend.box_sim import RunLog

        c = mission_columns(result)
        write_csv(out / "mission.csv", c)
        run_log = RunLog("mission", c)
        plots.tracking_figure(out / "tracking.png", [run_log], f"{cfg.title}: the mission over MAVLink")
        plots.tensions_figure(out / "tensions.png", RunLog("mission", {
            "t_s": c["t_s"], "tension1_N": np.hypot(c["T1y_B_N"], c["T1z_B_N"]),
            "tension2_N": np.hypot(c["T2y_B_N"], c["T2z_B_N"]),
            "angle1_deg": c["cable1_angle_B_deg"], "angle2_deg": c["cable2_angle_B_deg"]}),
            (cfg.cones.cable1_deg, cfg.cones.cable2_deg))
        if np.isfinite(c["mass_hat_kg"].astype(float)).any():
            b, n = cfg.box, len(c["t_s"])
            c_est = dict(c, mass_true_kg=np.full(n, b.mass_kg), beta1_true_kgm=np.full(n, b.inertia_kgm2 / b.p1_B_m[0]),
                         beta2_true=np.full(n, b.p1_B_m[1] / b.p1_B_m[0]))
            plots.estimates_figure(out / "estimates.png", [RunLog("mission", c_est)])
        starts = dict(result.phases)
        if "track" in starts:
            t0 = starts["track"] + 5.0  # skip the hand-over from the transfer
            end = min([t for name, t in result.phases if t > starts["track"]] or [c["t_s"][-1]])
            if end > t0:
                tracking = window_metrics(c, (t0, end))
                tracking["mass_estimate_final_kg"] = float(c["mass_hat_kg"][-1])
    summary = {"completed": result.completed, "preflight_passed": result.preflight_passed,
               "phases": [{"name": n, "t_s": t} for n, t in result.phases], "failsafes": result.failsafes,
               "tracking": tracking, "loop": loop_timing(result), **extra}
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=_json_default) + "\n")
    return summary


def loop_timing(result: MissionResult) -> dict:
    """Percentiles of the loop's timing in milliseconds (what the bench and the tests judge)."""
    out: dict = {"ticks": len(result.compute_s), "overruns": result.overruns}
    for name, values in (("lateness", result.lateness_s), ("compute", result.compute_s),
                         ("pose_age_at_send", result.pose_age_at_send_s)):
        if values:
            v = np.asarray(values) * 1e3
            out[name + "_ms"] = {"p50": float(np.percentile(v, 50)), "p99": float(np.percentile(v, 99)), "max": float(v.max())}
    return out


def _json_default(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    raise TypeError(f"not JSON: {type(v)}")
