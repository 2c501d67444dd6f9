"""Wiring of one mission run: links, box source, core objects, runtime, Ctrl-C, and the run folder.

Shared by `launch` (against the emulator) and `connect` (against real PX4 vehicles).
"""

from __future__ import annotations

import asyncio
import logging
import math
import signal
import sys
from pathlib import Path

from gcs.build import mission_core, verdict_settings
from gcs.config import ExperimentConfig
from gcs.core.verdict import MissionFacts, Truth, judge
from gcs.flight.runtime import MissionResult, Runtime
from gcs.flight.wiring import flight_settings, make_box_source, make_links
from gcs.report.mission_folder import loop_timing, write_mission_folder

log = logging.getLogger("catenary.launch")


class _Progress:
    """One status line on stderr, refreshed each second of mission time."""

    def __init__(self):
        self.last = -1.0

    def __call__(self, phase: str, t_mission_s: float, err_m: float, tensions_N: tuple[float, float]) -> None:
        if t_mission_s - self.last >= 1.0 or t_mission_s < self.last:
            self.last = t_mission_s
            sys.stderr.write(
                f"\r  t = {t_mission_s:6.1f} s  {phase:<14} |r - r_d| = {err_m * 1e3:7.1f} mm  "
                f"T = {tensions_N[0]:5.2f}, {tensions_N[1]:5.2f} N   "
            )
            sys.stderr.flush()


async def fly_mission(
    cfg: ExperimentConfig, out: Path, lockstep: bool, observers=(), *, send_setpoints: bool = True, arm: bool = True
) -> MissionResult:
    """Fly (or, with ``send_setpoints`` False, only compute) the mission; Ctrl-C asks for the descent."""
    links = make_links(cfg, out)
    box = make_box_source(cfg)
    sysids = tuple(link.sysid for link in links)

    def make_core(ground_pose):
        return mission_core(cfg, ground_pose, send_setpoints=send_setpoints, arm=arm, sysids=sysids)

    runtime = Runtime(
        links, box, make_core, flight_settings(cfg, send_setpoints=send_setpoints), lockstep, _Progress(), observers
    )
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


def truth_from_report(report: dict | None) -> Truth | None:
    """The emulator's own account (``catenary emulate --report``) as the verdict's truth; None if absent."""
    if not report:
        return None
    vehicles = report["vehicles"]
    return Truth(
        box_z_m=float(report["box"]["z_m"]),
        box_theta_rad=float(report["box"]["theta_rad"]),
        slips=int(report["slips"]),
        cables_attached=tuple(bool(a) for a in report["cables_attached"]),
        vehicles_landed=tuple(bool(v["landed"]) for v in vehicles),
        vehicles_armed=tuple(bool(v["armed"]) for v in vehicles),
    )


def write_run_folder(
    cfg: ExperimentConfig, out: Path, result: MissionResult, extra: dict, truth: Truth | None = None
) -> dict:
    """The verdict, mission.csv, the figures and summary.json (gcs.report.mission_folder); returns the summary."""
    core = result.core
    if core is None or result.preflight_problems:
        verdict = judge(
            MissionFacts(ground_z_m=math.nan),
            [],
            [],
            verdict_settings(cfg),
            result.preflight_problems or ["no box pose"],
            truth,
        )
    else:
        verdict = judge(
            core.facts,
            core.phases,
            core.failsafes,
            verdict_settings(cfg),
            (),
            truth,
            dry_run=not core.settings.send_setpoints,
        )
    loop = loop_timing(result.compute_s, result.lateness_s, result.pose_age_at_send_s, result.overruns)
    return write_mission_folder(
        cfg,
        out,
        rows=result.rows,
        phases=result.phases,
        failsafes=result.failsafes,
        verdict=verdict,
        preflight_passed=result.preflight_passed,
        title=f"{cfg.title}: the mission over MAVLink",
        extra={"loop": loop, "box_source": result.box_source and result.box_source.as_dict(), **extra},
    )
