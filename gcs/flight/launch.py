"""Wiring of one mission run: links, box source, core objects, runtime, signals, and the run folder.

Shared by `launch` (against the emulator) and `connect` (against real PX4 vehicles). SIGINT, SIGTERM
and SIGHUP all mean the operator's Ctrl-C (the first a team descent and a summary, the next one
land now); mission.csv, events.jsonl (gcs.report.live_log) and mission.mcap (gcs.report.mcap_log)
are written as the mission goes; a child the mission depends on (launch's emulator) that dies ends
the mission at once, by name.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import signal
import subprocess
import sys
from pathlib import Path

from gcs.build import mission_core, mission_timing_of, verdict_settings
from gcs.config import ExperimentConfig
from gcs.core.mission import planned_flight_s
from gcs.core.records import MissionEvent
from gcs.core.verdict import MissionFacts, Truth, Verdict, judge
from gcs.flight.runtime import MissionResult, Runtime
from gcs.flight.status_line import StatusLine, attach, detach
from gcs.flight.wiring import flight_settings, make_box_source, make_links
from gcs.report.live_log import LiveRunLog
from gcs.report.mcap_log import McapRunLog
from gcs.report.mission_folder import loop_timing, write_mission_folder

log = logging.getLogger("catenary.launch")

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
CHILD_POLL_S = 0.2


class ChildWatch:
    """A child process the mission cannot fly without (launch's emulator); ``death`` says how it
    ended if it ended during the mission."""

    def __init__(self, proc: subprocess.Popen, name: str):
        self.proc, self.name = proc, name
        self.death: str | None = None

    async def wait(self) -> None:
        while self.proc.poll() is None:
            await asyncio.sleep(CHILD_POLL_S)

    def describe(self, t_s: float) -> str:
        return f"{self.name} (pid {self.proc.pid}) {exit_description(self.proc.returncode)} at t = {t_s:.2f} s"


def exit_description(returncode: int) -> str:
    """``exited with code 3``, or ``exited with code -9 (SIGKILL)`` for a signal."""
    if returncode < 0:
        with contextlib.suppress(ValueError):
            return f"exited with code {returncode} ({signal.Signals(-returncode).name})"
    return f"exited with code {returncode}"


async def fly_mission(
    cfg: ExperimentConfig,
    out: Path,
    lockstep: bool,
    observers=(),
    *,
    send_setpoints: bool = True,
    arm: bool = True,
    child: ChildWatch | None = None,
) -> MissionResult:
    """Fly (or, with ``send_setpoints`` False, only compute) the mission; a stop signal asks for the
    descent. Writes mission.csv and events.jsonl into ``out`` as it goes; should ``child`` exit
    meanwhile, the mission ends at once and ``child.death`` says so."""
    links = make_links(cfg, out)
    box = make_box_source(cfg, out)
    sysids = tuple(link.sysid for link in links)

    def make_core(ground_pose):
        return mission_core(cfg, ground_pose, send_setpoints=send_setpoints, arm=arm, sysids=sysids)

    # Background threads (mission.mcap, telemetry) hand the GIL back within 1 ms, not Python's 5 ms:
    # the control loop waits on them at most that long when it wakes.
    sys.setswitchinterval(0.001)
    live, mcap = LiveRunLog(out), McapRunLog(out, cfg)
    observers = (live, mcap, *observers)
    status = StatusLine(planned_s=planned_flight_s(mission_timing_of(cfg)), dry_run=not send_setpoints)
    runtime = Runtime(
        links, box, make_core, flight_settings(cfg, send_setpoints=send_setpoints), lockstep, status.update, observers
    )
    swapped = attach(status)  # a log record ends the status line first

    def box_t_s() -> float:
        return box.state.t_s if box.state is not None else 0.0

    def emit(kind: str, text: str) -> None:
        for o in observers:
            o.on_event(MissionEvent(box_t_s(), kind, text))

    signals = 0

    def on_signal(sig: signal.Signals) -> None:
        nonlocal signals
        signals += 1
        what = "team descent and a summary" if signals == 1 else "land all now"
        runtime.abort()
        status.aborted()
        log.warning("%s: as Ctrl-C, %s", sig.name, what)
        emit("info", f"{sig.name}: operator abort ({what})")

    loop = asyncio.get_running_loop()
    for sig in STOP_SIGNALS:
        loop.add_signal_handler(sig, on_signal, sig)
    try:
        for link in links:
            await link.open()
        await box.open()
        flight = asyncio.create_task(runtime.run())
        watching = [asyncio.create_task(child.wait())] if child is not None else []
        await asyncio.wait([flight, *watching], return_when=asyncio.FIRST_COMPLETED)
        if not flight.done():  # the child died: there is nothing left to fly
            assert child is not None
            child.death = child.describe(box_t_s())
            log.error("%s", child.death)
            emit("failsafe", child.death)
            flight.cancel()
            try:
                await flight
            except asyncio.CancelledError:
                pass
            return runtime.result
        for w in watching:
            w.cancel()
        return flight.result()
    finally:
        for sig in STOP_SIGNALS:
            loop.remove_signal_handler(sig)
        _hold_stop_signals()
        for link in links:
            await link.close()
        box.close()
        live.close()
        mcap.close()
        status.end()
        detach(swapped)


def _hold_stop_signals() -> None:
    """After the flight, until the process exits, SIGTERM and SIGHUP wait for the run folder (the
    summary being the point of the first one); SIGINT, and SIGKILL, still stop at once."""

    def finishing(signum, frame) -> None:
        log.warning("%s: writing the run folder first", signal.Signals(signum).name)

    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, finishing)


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
    cfg: ExperimentConfig,
    out: Path,
    result: MissionResult,
    extra: dict,
    truth: Truth | None = None,
    failure: str | None = None,
) -> dict:
    """The verdict, mission.csv, the figures and summary.json (gcs.report.mission_folder); returns the
    summary. ``failure`` (e.g. a dead emulator, ``ChildWatch.death``) comes first among the causes."""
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
    if failure is not None:
        verdict = Verdict(False, failure, (failure, *verdict.causes))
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
