"""The `catenary` command line."""

from __future__ import annotations

import argparse
import dataclasses
import errno
import json
import logging
import math
import os
import re
import signal
import socket
import sys
import tempfile
import time
from pathlib import Path

from gcs.config import ConfigError, ExperimentConfig, load_config
from gcs.ports import (
    MAX_INSTANCE,
    PortError,
    at_instance,
    check_free,
    check_hosts,
    emulator_binds,
    gcs_binds,
    port_of_error,
    taken,
)

log = logging.getLogger("catenary")

EXPERIMENTS = (1, 2, 3, 4)
REPO_CONFIGS = Path(__file__).resolve().parent.parent / "configs"


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""


PX4_PER_TEAM = 4  # `--vehicles px4 --instance N` flies PX4 SITL instances 4 N .. 4 N + 3


def _out(args, base: str) -> Path:
    """``--out`` as given, else a new timestamped folder under ``base`` (``base/latest`` links to it)."""
    if args.out:
        return Path(args.out)
    from gcs.report.run_folder import default_run_folder

    return default_run_folder(Path(base))


def _load(args, path: str | Path) -> ExperimentConfig:
    """The config at ``--instance`` (ports shifted), with every port this command binds checked free."""
    from gcs.flight.px4_sitl import hil_binds, hil_mission

    n = getattr(args, "instance", 0) or 0
    cfg = at_instance(load_config(path), n)
    px4 = getattr(args, "vehicles", "emulator") == "px4"
    if px4:  # PX4 instances 4 N .. 4 N + 3 on their own ports; the mocap and telemetry shifted as usual
        cfg = hil_mission(cfg, PX4_PER_TEAM * n)
    if getattr(args, "lockstep", False) and (problem := cfg.lockstep_problem()):
        raise ConfigError(f"{path}: {problem}")
    if args.command in ("launch", "connect"):
        check_hosts(cfg)
    if args.command == "launch":
        check_free(gcs_binds(cfg) + (hil_binds(cfg, PX4_PER_TEAM * n) if px4 else emulator_binds(cfg)))
    elif args.command == "emulate":
        check_free(emulator_binds(cfg))
    elif args.command == "connect":
        check_free(gcs_binds(cfg, telemetry=args.dry_run or args.arm))
    return cfg


def default_config(experiment: int, plant: str = "box") -> Path:
    name = f"{'paper' if plant == 'box' else 'full'}_exp{experiment}.toml"
    for base in (Path.cwd() / "configs", REPO_CONFIGS):
        if (base / name).exists():
            return base / name
    raise CliError(f"no default config {name} found in ./configs or {REPO_CONFIGS}; pass --config FILE")


class Progress:
    """A one-line progress display on stderr (redrawn on a terminal, sparse lines otherwise)."""

    def __init__(self, label: str, stream=sys.stderr):
        self.label, self.stream = label, stream
        self.tty = stream.isatty()
        self._last = -1
        self._t0 = time.perf_counter()

    def __call__(self, run: str, fraction: float) -> None:
        pct = int(fraction * 100)
        if self.tty:
            if pct != self._last:
                bar = "#" * (pct // 5) + "." * (20 - pct // 5)
                self.stream.write(
                    f"\r{self.label} {run:<18} [{bar}] {pct:3d}%  {time.perf_counter() - self._t0:5.1f} s"
                )
                self.stream.flush()
                if pct == 100:
                    self.stream.write("\n")
        elif pct // 25 != self._last // 25 or (pct == 100 and self._last != 100):
            self.stream.write(f"{self.label} {run}: {pct}%\n")
            self.stream.flush()
        self._last = pct if pct != 100 else -1


def _fmt(v, scale=1.0, digits=3) -> str:
    return "-" if v is None else f"{v * scale:.{digits}f}"


def summary_table(runs: list[dict]) -> str:
    head = (
        f"{'run':<18} {'rms pos':>10} {'rms theta':>10} {'max err':>10} {'cone viol':>10} {'tension':>15} {'slips':>5}"
        "  notes"
    )
    units = f"{'':<18} {'[mm]':>10} {'[deg]':>10} {'[mm]':>10} {'[deg]':>10} {'[N]':>15} {'':>5}"
    lines = [head, units]
    for r in runs:
        m = r["metrics"]
        notes = []
        if "recovery_time_5mm_s" in m:
            rec = m["recovery_time_5mm_s"]
            notes.append("no recovery <5 mm" if rec is None else f"recovers <5 mm in {rec:.2f} s")
        if "recovery_time_theta_0p5deg_s" in m:
            rec = m["recovery_time_theta_0p5deg_s"]
            notes.append("no recovery <0.5 deg" if rec is None else f"<0.5 deg in {rec:.2f} s")
        if "mass_estimate_final_kg" in m:
            notes.append(f"m_hat {m['mass_estimate_final_kg']:.4f} kg (true {m['mass_true_final_kg']:g})")
        tension = f"{m['min_tension_N']:.2f}..{m['max_tension_N']:.2f}"
        lines.append(
            f"{r['name']:<18} {_fmt(m['rms_pos_m'], 1e3):>10} {_fmt(m['rms_theta_deg']):>10} "
            f"{_fmt(m['max_pos_err_m'], 1e3):>10} {_fmt(m['max_cone_violation_deg'], digits=2):>10} "
            f"{tension:>15} {m['slip_events']:>5}  {'; '.join(notes)}"
        )
    return "\n".join(lines)


def cmd_simulate(args) -> int:
    if args.mission:
        return simulate_mission(args)
    if args.experiment is not None and args.experiment not in EXPERIMENTS:
        raise CliError(f"unknown experiment {args.experiment}: choose one of 1, 2, 3, 4")
    if args.config is None and args.experiment is None:
        raise CliError("give --experiment N (1-4) or --config FILE")
    path = Path(args.config) if args.config else default_config(args.experiment, args.plant)
    cfg = _load(args, path)
    if args.experiment is not None and cfg.experiment != args.experiment:
        raise CliError(f"{path} describes experiment {cfg.experiment}, not {args.experiment}")
    if args.plant == "full":
        from sim_backend.experiments import FULL_EVENTS

        for n, event in enumerate(cfg.events):
            if event.kind not in FULL_EVENTS:
                raise CliError(
                    f"{path}: events.{n}.kind: {event.kind} is not supported by --plant full "
                    f"(only {', '.join(FULL_EVENTS)})"
                )
    out = _out(args, f"runs/exp{cfg.experiment}-{args.plant}")
    out.mkdir(parents=True, exist_ok=True)
    from sim_backend.experiments import run_experiment, run_full_experiment  # heavy imports once input is valid

    print(f"{cfg.title or f'Experiment {cfg.experiment}'} ({args.plant} plant, config {path})")
    run = run_full_experiment if args.plant == "full" else run_experiment
    results = run(cfg, Progress(f"exp {cfg.experiment}"))
    summary = write_outputs(out, cfg, args.plant, str(path), results, gif=not args.no_gif, progress=Progress("gif"))
    print(summary_table(summary["runs"]))
    print(f"wrote {out}/: summary.json, " + ", ".join(f"{r['name']}.csv" for r in summary["runs"]) + ", figures *.png")
    return 0


def simulate_mission(args) -> int:
    """`simulate --plant full --mission`: the whole mission of `launch`, in-process, the same run folder."""
    if args.plant != "full":
        raise CliError("--mission flies the full plant: add --plant full")
    if args.experiment is not None:
        raise CliError("--mission takes a mission config (--config, default configs/emulator.toml), not --experiment")
    path = Path(args.config) if args.config else REPO_CONFIGS / "emulator.toml"
    cfg = _load(args, path)
    out = _out(args, "runs/mission-full")
    from gcs.report.run_folder import begin_run

    begin_run(out, command="simulate --mission", config=str(path))  # never leave an earlier run's verdict behind
    from gcs.build import verdict_settings
    from gcs.core.verdict import judge
    from gcs.report.mission_folder import write_mission_folder
    from sim_backend.experiments import run_full_mission

    print(f"{cfg.title or path.stem}: the mission in-process (full plant, config {path})")
    from gcs.report.mcap_log import McapRunLog

    mcap = McapRunLog(out, cfg)
    try:
        progress = Progress("mission")
        sim, problems, core = run_full_mission(cfg, lambda f: progress("in-process", f), (mcap,))
    except ValueError as exc:
        raise CliError(str(exc)) from None
    finally:
        mcap.close()
    phases = [("preflight", 0.0)] + (core.phases if sim is not None else [("done", 0.0)])
    failsafes = [f"preflight: {p}" for p in problems] + core.failsafes
    verdict = judge(
        core.facts, core.phases, core.failsafes, verdict_settings(cfg), problems, sim.truth if sim is not None else None
    )
    extra = {
        "plant": {
            "truth": dataclasses.asdict(sim.truth),
            "events": [{"t_s": t, "text": x} for t, x in sim.events],
            "ticks": sim.ticks,
        }
        if sim is not None
        else None
    }
    summary = write_mission_folder(
        cfg,
        out,
        rows=sim.rows if sim else [],
        phases=phases,
        failsafes=failsafes,
        verdict=verdict,
        preflight_passed=not problems,
        title=f"{cfg.title}: the mission in-process",
        extra=extra,
    )
    _report(summary, out)
    return 0 if summary["completed"] else 1


def write_outputs(
    out: Path, cfg: ExperimentConfig, plant: str, config_path: str, results, gif: bool = True, progress=None
) -> dict:
    """summary.json, a CSV per run and the figures; on the full plant also path_<run>.png, the
    snapshots and (``gif``) an animated GIF per run, reporting ``progress(name, fraction)`` as it goes."""
    from gcs.report import plots
    from gcs.report.jsonfile import write_json
    from gcs.report.runlog import write_csv

    summary = {"experiment": cfg.experiment, "plant": plant, "config": config_path, "title": cfg.title, "runs": []}
    for run_log, metrics in results:
        write_csv(out / f"{run_log.name}.csv", run_log.columns)
        summary["runs"].append(
            {"name": run_log.name, "metrics": metrics, "events": [{"t_s": t, "text": s} for t, s in run_log.events]}
        )
        plots.tensions_figure(
            out / f"tensions_{run_log.name}.png", run_log, (cfg.cones.cable1_deg, cfg.cones.cable2_deg)
        )
    logs = [r[0] for r in results]
    first = min((e.t_s for e in cfg.events), default=None)  # the first disturbance, marked on the plot
    plots.tracking_figure(out / "tracking.png", logs, cfg.title or f"Experiment {cfg.experiment}", first)
    adaptive = [
        log for log in logs if log.columns["mass_hat_kg"].size and not all(map(_isnan, log.columns["mass_hat_kg"]))
    ]
    if adaptive:
        from gcs.build import estimate_bounds_columns

        plots.estimates_figure(out / "estimates.png", adaptive, estimate_bounds_columns(cfg))
    if plant == "full":
        from gcs.report.path_plot import box_corners_B, path_figure

        corners, contacts = box_corners_B(cfg), [cfg.box.p1_B_m, cfg.box.p2_B_m]
        ground = cfg.plant.ground_z_m if cfg.plant is not None else None
        for log in logs:
            path_figure(out / f"path_{log.name}.png", log, corners, ground)
            plots.snapshots_figure(out / f"snapshots_{log.name}.png", log, corners, contacts, ground_z_m=ground)
            if gif:
                report = (lambda f, name=f"{log.name}.gif": progress(name, f)) if progress else None
                plots.animation_gif(out / f"{log.name}.gif", log, corners, contacts, ground_z_m=ground, progress=report)
    write_json(out / "summary.json", summary)
    return summary


def _isnan(x) -> bool:
    return x != x


def cmd_emulate(args) -> int:
    import asyncio

    from sim_backend.emulator import Emulator
    from sim_backend.experiments import ground_plant_state, initial_plant_state, plant_params_of
    from sim_backend.plant import Plant

    path = Path(args.config) if args.config else REPO_CONFIGS / "emulator.toml"
    cfg = _load(args, path)
    params = plant_params_of(cfg)
    if cfg.emulator is not None and cfg.emulator.start == "hover":
        from gcs.build import build_controller, build_layer, trajectory_of

        run = cfg.runs[0]
        layer = build_layer(cfg, run, build_controller(cfg, run))
        state = initial_plant_state(cfg, params, layer, trajectory_of(cfg))
    else:
        state = ground_plant_state(params)
    plant = Plant(params, state, 1.0 / cfg.sim.physics_rate_hz)
    from sim_backend.emulator_truth import truth_publisher

    truth = truth_publisher(cfg, args.mission_id)  # None unless --mission-id and [telemetry] truth
    emulator = Emulator(cfg, plant, speed=args.speed, lockstep=args.lockstep, truth=truth)
    e = emulator.ecfg
    ready = lambda: print(  # noqa: E731 - printed once the ports are open: scripts wait for this line
        f"emulating 4 PX4 vehicles (sysid 1-4) on {e.host}: API links bind {e.api_bind_base}-{e.api_bind_base + 3}, "
        f"ground-station links bind {e.gcs_bind_base}-{e.gcs_bind_base + 3}; box mocap sysid {e.mocap_sysid} -> "
        f"port {e.mocap_send_port}; {'lockstep' if args.lockstep else f'{args.speed:g}x real time'}. Ctrl-C stops.",
        flush=True,
    )

    from sim_backend.emulator_process import watch_parent

    running: list[asyncio.AbstractEventLoop] = []

    def on_sigterm(signum, frame) -> None:
        # SIGTERM (how `launch` stops its emulator, and the parent-death signal) ends the run
        # cleanly, like Ctrl-C. A plain handler, not the loop's: it outlives the loop, so a late
        # SIGTERM (the parent-death signal after the parent's pipe closed) cannot cut the report.
        if running and not running[0].is_closed():
            running[0].call_soon_threadsafe(emulator.stopped.set)

    signal.signal(signal.SIGTERM, on_sigterm)

    async def run_until_stopped():
        running.append(asyncio.get_running_loop())
        watch_parent(emulator.stopped.set)  # `launch` killed: its emulator must not hold the ports
        await emulator.run(args.duration, on_ready=ready)

    try:
        asyncio.run(run_until_stopped())
    except KeyboardInterrupt:
        pass
    except OSError as exc:
        raise CliError(f"cannot open the emulator's ports: {exc}") from None
    finally:
        if truth is not None:
            truth.close()
    if args.report:  # first: an orphaned emulator's stdout may be a broken pipe
        from gcs.report.jsonfile import write_json

        write_json(Path(args.report), emulator.report())
    try:
        _emulator_stats(emulator)
    except BrokenPipeError:  # the reader (launch) is gone; nothing left to say
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 0


def _emulator_stats(emulator) -> None:
    print(f"stopped at t = {emulator.t_s:.2f} s", flush=True)
    columns = {
        "rx_messages": "in",
        "tx_messages": "out",
        "rx_bad": "malformed",
        "rx_rejected_signature": "bad-sig",
        "rx_other_system": "not-for-us",
        "rx_bad_setpoint": "bad-setpoint",
        "rx_unhandled": "unhandled",
        "rx_unknown": "unknown-id",
        "rx_dropped_fault": "lost-in",
        "tx_dropped_fault": "lost-out",
    }
    print("link   " + " ".join(f"{title:>12}" for title in columns.values()))
    for name, st in emulator.stats().items():
        print(f"{name:<6} " + " ".join(f"{st.get(k, 0):>12}" for k in columns), flush=True)


def _report(summary: dict, out: Path) -> None:
    """The final line: the verdict, the tracking error, failsafes, the loop's overruns and lag."""
    m = summary["tracking"]
    rms = f"{m['rms_pos_m'] * 1e3:.1f} mm" if m.get("rms_pos_m") is not None else "n/a"
    verdict = "mission completed" if summary["completed"] else f"mission NOT completed: {summary['cause']}"
    if summary.get("dry_run"):  # the box never flew: its error against the plan says nothing
        verdict, rms = "DRY RUN (nothing sent, nothing flew)", "n/a (dry run)"
    loop = summary.get("loop") or {}
    timing = ""
    if loop.get("ticks"):
        timing = f"; loop: {loop['overruns']} overruns in {loop['ticks']} ticks"
        lag = (loop.get("pose_age_at_send_ms") or {}).get("p99")
        timing += f", pose age at send p99 {lag:.1f} ms" if lag is not None else ""
    failsafes = "; ".join(summary["failsafes"]) or "none"
    print(f"{verdict}; tracking rms {rms}; failsafes: {failsafes}{timing}; wrote {out}/")


def _announce(cfg: ExperimentConfig, mission_id: str, observers) -> None:
    if observers:
        from gcs.telemetry.session import reader_endpoints

        print(
            f"mission {mission_id}: telemetry on {', '.join(reader_endpoints(cfg.telemetry))} (catenary monitor)",
            flush=True,
        )


def _observed(observers) -> dict:
    """What the observers report for summary.json (the telemetry publisher's counts)."""
    out: dict = {}
    for o in observers:
        out.update(o.summary() if hasattr(o, "summary") else {})
    return out


def cmd_launch(args) -> int:
    import asyncio

    from gcs.flight.launch import ChildWatch, fly_mission, truth_from_report, write_run_folder
    from gcs.report.run_folder import begin_run
    from sim_backend.emulator_process import READY as EMULATOR_READY
    from sim_backend.emulator_process import EmulatorDidNotStart, emulator_process
    from sim_backend.hil_process import READY as HIL_READY

    path = Path(args.config) if args.config else REPO_CONFIGS / "emulator.toml"
    px4 = args.vehicles == "px4"
    if px4 and args.lockstep:
        raise CliError(
            "--vehicles px4 runs in real time: PX4 is in lockstep with the plant, not with the GCS (drop --lockstep)"
        )
    if px4 and args.instance > 1:  # PX4 instance 10's API link sends to 14550, QGroundControl's port
        raise CliError("--vehicles px4 takes --instance 0 or 1 (PX4 SITL instances 0-7): PX4's ports collide beyond")
    cfg = _load(args, path)
    out = _out(args, "runs/launch")
    from gcs.telemetry import mission_telemetry
    from gcs.telemetry.session import default_mission_id

    mission_id = args.mission_id or cfg.telemetry.mission_id or default_mission_id(path)
    status = begin_run(out, command="launch", mission_id=mission_id, config=str(path))  # moves the last run aside
    truth = out / ("px4_world.json" if px4 else "emulator.json")
    common = (
        "--config",
        str(path),
        "--mission-id",
        mission_id,
        "--instance",
        str(args.instance),
        "--report",
        str(truth),
    )
    if px4:
        sitl = ("--sitl", args.sitl) if args.sitl else ()
        first = ("--first", str(PX4_PER_TEAM * args.instance))
        child_args, ready, what = (
            ("px4", "--physics", "catenary", *first, *sitl, "--out", str(out / "px4")),
            HIL_READY,
            "PX4 world",
        )
    else:
        child_args, ready, what = ("emulate", *(["--lockstep"] if args.lockstep else [])), EMULATOR_READY, "emulator"
    try:
        with (
            mission_telemetry(cfg, path, mission_id) as observers,
            emulator_process(*child_args, *common, ready=ready, pass_warnings=True) as emulator,
        ):
            status.update(emulator_pid=emulator.pid)
            _announce(cfg, mission_id, observers)
            watch = ChildWatch(emulator, what)
            result = asyncio.run(fly_mission(cfg, out, lockstep=args.lockstep, observers=observers, child=watch))
    except EmulatorDidNotStart as exc:
        status.update(state="failed", error=f"the {what} did not start: {exc}")
        raise CliError(f"the {what} did not start: {exc}") from None
    report = json.loads(truth.read_text()) if truth.exists() else None
    extra = {"lockstep": args.lockstep, "mission_id": mission_id, "vehicles": args.vehicles, **_observed(observers)}
    extra["px4_world" if px4 else "emulator"] = report
    summary = write_run_folder(cfg, out, result, extra, truth_from_report(report), failure=watch.death)
    _report(summary, out)
    return 0 if summary["completed"] else 1


def cmd_connect(args) -> int:
    """The same GCS against real vehicles: preflight only, --dry-run (compute, send nothing) or --arm (fly)."""
    import asyncio

    from gcs.flight.launch import fly_mission, write_run_folder

    if args.dry_run and args.arm:
        raise CliError("--dry-run and --arm exclude each other")
    cfg = _load(args, args.config)
    from gcs.flight.wiring import box_url, vehicle_urls

    # Without [links] vehicle_urls: the emulator's (or PX4 SITL's) ports, for a rehearsal beside
    # `catenary emulate` in another terminal.
    urls = vehicle_urls(cfg)
    print(f"vehicles on {', '.join(urls)}; box pose on {box_url(cfg)}")
    if not (args.dry_run or args.arm):  # preflight only: nothing to keep, no run folder
        from gcs.flight.preflight import run_preflight
        from gcs.flight.wiring import flight_settings, make_box_source, make_links

        async def check() -> list[str]:
            links, box, s = make_links(cfg, None), make_box_source(cfg), flight_settings(cfg)
            for link in links:
                await link.open()
            await box.open()
            try:
                return await run_preflight(
                    links,
                    box,
                    period_s=1.0 / s.rate_hz,
                    connect_timeout_s=s.connect_timeout_s,
                    stale_s=s.stale_s,
                    min_battery_pct=s.min_battery_pct,
                    offboard_loss_action=None,
                    geofence=s.geofence,
                    world_origin_lla=s.world_origin_lla,
                )
            finally:
                for link in links:
                    await link.close()
                box.close()

        problems = asyncio.run(check())
        for p in problems:
            print(f"preflight: {p}")
        print(
            "preflight "
            + ("FAILED" if problems else "passed")
            + "; --dry-run computes setpoints without sending, --arm flies"
        )
        return 1 if problems else 0
    from gcs.report.run_folder import begin_run
    from gcs.telemetry import mission_telemetry
    from gcs.telemetry.session import default_mission_id

    out = _out(args, "runs/connect")
    mission_id = cfg.telemetry.mission_id or default_mission_id(args.config)
    begin_run(out, command="connect --dry-run" if args.dry_run else "connect --arm", mission_id=mission_id)
    with mission_telemetry(cfg, Path(args.config), mission_id) as observers:
        _announce(cfg, mission_id, observers)
        result = asyncio.run(
            fly_mission(cfg, out, lockstep=False, observers=observers, send_setpoints=not args.dry_run, arm=args.arm)
        )
    summary = write_run_folder(
        cfg, out, result, {"dry_run": args.dry_run, "mission_id": mission_id, **_observed(observers)}
    )
    _report(summary, out)
    if args.dry_run:  # nothing flew: the dry run succeeded if it computed through to the end without a failsafe
        return 0 if not summary["failsafes"] and summary["phases"][-1]["name"] == "done" else 1
    return 0 if summary["completed"] else 1


def cmd_px4_hil(args) -> int:
    """`catenary px4 --physics catenary`: four PX4 SITL instances flying the plant over HIL, until stopped."""
    import asyncio

    from gcs.flight.px4_sitl import SitlError, resolve_sitl_dir
    from sim_backend.emulator_process import watch_parent
    from sim_backend.emulator_truth import truth_publisher
    from sim_backend.experiments import ground_plant_state, plant_params_of
    from sim_backend.hil_process import READY, HilSession, hil_group, px4_params
    from sim_backend.hil_world import HilWorld
    from sim_backend.plant import Plant

    if args.instances != 4 or args.box_pose:
        raise CliError("--physics catenary flies the plant's four vehicles: no --instances or --box-pose")
    path = Path(args.config) if args.config else REPO_CONFIGS / "emulator.toml"
    cfg = _load(args, path)
    if cfg.vehicle is None or cfg.plant is None or cfg.cables is None:
        raise CliError(f"{path}: --physics catenary needs the full plant ([plant], [vehicle], [cables])")
    try:
        sitl = resolve_sitl_dir(args.sitl)
        params = plant_params_of(cfg)
        plant = Plant(params, ground_plant_state(params), 1.0 / cfg.sim.physics_rate_hz)
        world = HilWorld(cfg, plant, sitl, args.first, truth=truth_publisher(cfg, args.mission_id))
    except (SitlError, OSError, ValueError) as exc:
        raise CliError(str(exc)) from None
    out = Path(args.out or "runs/px4").resolve()
    params = px4_params(cfg, world.team.bodies[0].params.geometry)
    session = HilSession(cfg, world, hil_group(sitl, out, args.first, params))
    h = cfg.px4_hil
    ports = f"{h.tcp_port_base + args.first}-{h.tcp_port_base + args.first + 3}"

    def ready(elapsed_s: float, late: list[int]) -> None:
        estimators = f"not ready: instance(s) {', '.join(map(str, late))}" if late else "ready"
        print(
            f"{READY}: 4 PX4 instances {args.first}-{args.first + 3} (sysid {args.first + 1}-{args.first + 4}) fly "
            f"the catenary plant over HIL (TCP {ports}, lockstep, {h.speed:g}x real time); EKF2 {estimators} after "
            f"{elapsed_s:.1f} s; box mocap -> udp {world.ecfg.host}:{world.ecfg.mocap_send_port}; logs {out}. "
            "Ctrl-C stops.",
            flush=True,
        )

    async def main() -> None:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.add_signal_handler(sig, stop.set)
        watch_parent(stop.set)  # started by `launch`: never outlive it
        await session.run(stop, ready)

    try:
        asyncio.run(main())
    except (SitlError, TimeoutError, OSError) as exc:
        raise CliError(str(exc)) from None
    finally:
        if world.truth is not None:
            world.truth.close()
        if args.report:
            from gcs.report.jsonfile import write_json

            write_json(Path(args.report), session.report())
    return 0


def cmd_px4(args) -> int:
    """`catenary px4`: N real PX4 SITL instances (SIH), and optionally a static box pose, until Ctrl-C."""
    import asyncio

    if args.physics == "catenary":
        return cmd_px4_hil(args)

    from gcs.flight.px4_sitl import (
        BoxPosePublisher,
        Px4Group,
        SitlError,
        last_line,
        parse_box_pose,
        resolve_sitl_dir,
    )

    try:
        if args.instances < 0 or args.first + args.instances > 64:
            raise SitlError("--instances takes 0..64 (instance numbers first..first+N-1 must stay below 64)")
        box = parse_box_pose(args.box_pose) if args.box_pose else None
        if args.instances == 0 and box is None:
            raise SitlError("nothing to run: give --instances N and/or --box-pose y,z")
        group = None
        if args.instances:
            sitl = resolve_sitl_dir(args.sitl)
            group = Px4Group(sitl, Path(args.out or "runs/px4").resolve(), args.instances, args.first)
    except SitlError as exc:
        raise CliError(str(exc)) from None
    stop_requested = False

    def on_signal(signum, frame):  # SIGTERM as Ctrl-C: the group is always stopped through the finally
        nonlocal stop_requested
        stop_requested = True
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, on_signal)
    try:
        if group is not None:
            try:
                group.start()
                elapsed = group.wait_ready(args.ready_timeout)
            except SitlError as exc:
                raise CliError(str(exc)) from None
            print(group.ready_line(elapsed), flush=True)
        if box is not None:
            print(
                f"box pose y = {box[0]:g} m, z = {box[1]:g} m as ATT_POS_MOCAP (sysid {args.box_sysid}) "
                f"-> udp 127.0.0.1:{args.box_port} at {args.box_rate:g} Hz",
                flush=True,
            )

        async def serve() -> str:
            stop = asyncio.Event()
            loop = asyncio.get_running_loop()
            loop.add_signal_handler(signal.SIGTERM, stop.set)
            loop.add_signal_handler(signal.SIGINT, stop.set)
            tasks = []
            if box is not None:
                pub = BoxPosePublisher(box[0], box[1], port=args.box_port, sysid=args.box_sysid, rate_hz=args.box_rate)
                tasks.append(asyncio.create_task(pub.run(stop)))
            why = "stopped"
            while not stop.is_set():
                dead = group.dead() if group is not None else []
                if dead:
                    d = dead[0]
                    why = f"PX4 instance {d.index} exited ({d.proc.returncode}); {d.log_path}: {last_line(d.log_path)}"
                    stop.set()
                    break
                try:
                    await asyncio.wait_for(stop.wait(), 0.5)
                except asyncio.TimeoutError:
                    pass
            for t in tasks:
                await t
            return why

        why = asyncio.run(serve())
        if why != "stopped":
            print(f"catenary px4: {why}", file=sys.stderr)
            return 1
        return 0
    except KeyboardInterrupt:
        return 0
    finally:
        # asyncio.run leaves SIGTERM at its default: no signal may cut the stop short and orphan PX4.
        previous_int = signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        if group is not None:
            t0 = time.monotonic()
            group.stop(args.stop_timeout)
            print(f"stopped {len(group.instances)} PX4 instance(s) in {time.monotonic() - t0:.2f} s", flush=True)
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)


class OneLineParser(argparse.ArgumentParser):
    """argparse whose errors are one line on stderr (no usage block) and exit code 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


def number(lo: float | None = None, hi: float | None = None, *, above: float | None = None, integer: bool = False):
    """An argparse type: a finite number (an integer if ``integer``) in [lo, hi], or above ``above``."""

    def parse(text: str):
        try:
            v = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if integer else 'a number'}") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number")
        if above is not None and not v > above:
            raise argparse.ArgumentTypeError(f"{text!r}: must be above {above:g}")
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise argparse.ArgumentTypeError(f"{text!r}: must be in {lo:g}..{hi:g}")
        return v

    return parse


def mission_id(text: str) -> str:
    """A mission id is one Zenoh key chunk (and part of file names): letters, digits, '_', '.', '-'."""
    if not re.fullmatch(r"[A-Za-z0-9_.-]{1,64}", text) or text in (".", ".."):
        raise argparse.ArgumentTypeError(f"{text!r}: use 1-64 letters, digits, '_', '.' or '-' (no '/', '*', spaces)")
    return text


def _instance_option(parser) -> None:
    parser.add_argument(
        "--instance",
        metavar="N",
        type=number(0, MAX_INSTANCE, integer=True),
        default=0,
        help=f"shift every port by 100 N (0-{MAX_INSTANCE}): side by side with another mission or PX4 SITL "
        "(default 0: the configured ports)",
    )


def _writable_folder(path: str, option: str) -> None:
    """``path`` is, or can be made, a folder we can write in (tried with a temporary file, root or not)."""
    p = Path(path).absolute()
    base = p
    while not base.exists():
        base = base.parent
    if not base.is_dir():
        raise CliError(f"{option} {path}: {base} is a file, not a folder")
    try:
        with tempfile.TemporaryFile(dir=base):
            pass
    except OSError as exc:
        raise CliError(f"{option} {path}: cannot write in {base}: {exc.strerror or exc}") from None


def _writable_file(path: str, option: str) -> None:
    """``path`` is a file (new or existing) in an existing, writable folder."""
    p = Path(path).absolute()
    if p.is_dir():
        raise CliError(f"{option} {path}: is a folder, not a file")
    if not p.parent.is_dir():
        raise CliError(f"{option} {path}: no such folder {p.parent}")
    _writable_folder(str(p.parent), option)


def check_paths(args) -> None:
    """Output paths checked before anything runs: a bad one is one line, not a traceback at the end."""
    if getattr(args, "out", None):
        _writable_folder(args.out, "--out")
    for option in ("report", "record"):
        if getattr(args, option, None):
            _writable_file(getattr(args, option), f"--{option}")


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="catenary", description="Catenary-robot cooperative transport ground station")
    p.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("simulate", help="run one of the paper's experiments in-process (no network)")
    s.add_argument("--experiment", type=number(integer=True), help="experiment number, 1-4 (default: the config's)")
    s.add_argument("--config", help="experiment TOML (default: configs/paper_exp<N>.toml)")
    s.add_argument("--out", help="output folder (default: a new runs/exp<N>-<plant>/<time>/, linked as latest)")
    s.add_argument(
        "--plant",
        choices=["box", "full"],
        default="box",
        help="box: the box on ideal tensions; full: four quadrotors, cables, contacts"
        " (default config full_exp<N>.toml)",
    )
    s.add_argument(
        "--mission",
        action="store_true",
        help="with --plant full: fly the whole mission of `launch` in-process (default config configs/emulator.toml)",
    )
    s.add_argument(
        "--no-gif", action="store_true", help="with --plant full: skip the animated GIFs (the slowest output)"
    )
    s.set_defaults(func=cmd_simulate)
    e = sub.add_parser("emulate", help="run the full plant behind four PX4-like MAVLink endpoints (and a box mocap)")
    e.add_argument("--config", help="TOML with the plant and an [emulator] section (default: configs/emulator.toml)")
    e.add_argument(
        "--speed", type=number(hi=1000, above=0), default=1.0, help="run this many times faster than real time"
    )
    e.add_argument(
        "--lockstep",
        action="store_true",
        help="advance one control period when every flying vehicle has its setpoint (deterministic, fast)",
    )
    e.add_argument("--duration", type=number(above=0), help="stop after this many simulated seconds")
    e.add_argument("--report", help="on exit, write what really happened (events, final states) to this JSON file")
    e.add_argument(
        "--mission-id",
        type=mission_id,
        help="publish the plant's ground truth under catenary/<ID>/truth/ ([telemetry])",
    )
    _instance_option(e)
    e.set_defaults(func=cmd_emulate)
    la = sub.add_parser("launch", help="start the emulator and fly the whole mission against it over MAVLink")
    la.add_argument("--config", help="mission and emulator TOML (default: configs/emulator.toml)")
    la.add_argument("--out", help="run folder (default: a new runs/launch/<time>/, linked as runs/launch/latest)")
    la.add_argument("--lockstep", action="store_true", help="run as fast as the loop allows, deterministically")
    la.add_argument(
        "--vehicles",
        choices=("emulator", "px4"),
        default="emulator",
        help="who flies the plant's vehicles: the built-in emulator (default) or four real PX4 SITL instances "
        "over HIL (real time; PX4 instances 4N..4N+3 with --instance N)",
    )
    la.add_argument(
        "--sitl", help="with --vehicles px4: PX4 SITL tree (default $PX4_SITL_DIR, else ../shared/px4-sitl)"
    )
    la.add_argument(
        "--mission-id",
        type=mission_id,
        help="telemetry key prefix catenary/<ID>/ (default: <config stem>-<MMDD-HHMMSS>)",
    )
    _instance_option(la)
    la.set_defaults(func=cmd_launch)
    co = sub.add_parser(
        "connect", help="the same GCS against real PX4 vehicles (preflight only unless --dry-run or --arm)"
    )
    co.add_argument(
        "--config",
        required=True,
        help="mission TOML (configs/px4_real.toml; without [links] vehicle_urls: the emulator's ports)",
    )
    co.add_argument("--out", help="run folder (default: a new runs/connect/<time>/, linked as runs/connect/latest)")
    co.add_argument("--dry-run", action="store_true", help="connect and compute setpoints; never arm, command or send")
    co.add_argument("--arm", action="store_true", help="arm the vehicles and fly the mission")
    _instance_option(co)
    co.set_defaults(func=cmd_connect)
    px = sub.add_parser(
        "px4", help="start N real PX4 SITL instances (SIH physics) on this machine, and a static box pose"
    )
    px.add_argument(
        "--instances", type=number(0, 64, integer=True), default=4, help="how many PX4 instances (default 4: sysid 1-4)"
    )
    px.add_argument(
        "--first",
        type=number(0, 63, integer=True),
        default=0,
        help="first instance number (ports shift with it; default 0)",
    )
    px.add_argument(
        "--sitl", help="PX4 SITL tree with bin/px4 and etc/ (default $PX4_SITL_DIR, else ../shared/px4-sitl)"
    )
    px.add_argument("--out", help="working folders px4-<i>/ with px4.log (default runs/px4)")
    px.add_argument("--box-pose", help="also publish a static box pose y,z (m, z up) as ATT_POS_MOCAP, e.g. 0,0.75")
    px.add_argument(
        "--box-port",
        type=number(1, 65535, integer=True),
        default=14570,
        help="UDP port on 127.0.0.1 for the box pose (default 14570)",
    )
    px.add_argument(
        "--box-sysid", type=number(1, 255, integer=True), default=200, help="the box pose's MAVLink sysid (default 200)"
    )
    px.add_argument("--box-rate", type=number(0.1, 1000), default=50.0, help="box pose rate, Hz (default 50)")
    px.add_argument(
        "--physics",
        choices=("sih", "catenary"),
        default="sih",
        help="sih: PX4's own one-vehicle simulator (default); catenary: the four vehicles of the project's plant "
        "with the box, over MAVLink's HIL interface in lockstep",
    )
    px.add_argument(
        "--config", help="with --physics catenary: the mission and plant TOML (default configs/emulator.toml)"
    )
    px.add_argument("--report", help="with --physics catenary: write what really happened (JSON) here on stop")
    px.add_argument("--mission-id", type=mission_id, help="with --physics catenary: publish the plant's truth under it")
    px.add_argument(
        "--ready-timeout", type=number(above=0), default=60.0, help="s to wait for 'Ready for takeoff!' (default 60)"
    )
    px.add_argument(
        "--stop-timeout", type=number(above=0), default=5.0, help="s after SIGTERM before SIGKILL (default 5)"
    )
    _instance_option(px)
    px.set_defaults(func=cmd_px4)
    from gcs.telemetry.monitor import add_parser as add_monitor_parser

    add_monitor_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    level = logging.DEBUG if args.verbose else (logging.INFO if args.command == "emulate" else logging.WARNING)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    try:
        check_paths(args)
        return args.func(args)
    except (CliError, ConfigError, PortError) as e:
        print(f"catenary {args.command}: error: {e}", file=sys.stderr)
        return 2
    except socket.gaierror as e:  # a URL's host that does not resolve, met when a link opens
        print(f"catenary {args.command}: error: cannot resolve a host: {e.strerror or e}", file=sys.stderr)
        return 2
    except OSError as e:  # a port taken after the check, a path that went away: one line, not a traceback
        if e.errno == errno.EADDRINUSE:
            port = port_of_error(e)
            text = taken(port) if port is not None else f"an address is already in use: {e}"
        else:
            text = f"{e.strerror or e}" + (f": {e.filename}" if e.filename else "")
        print(f"catenary {args.command}: error: {text}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"catenary {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
