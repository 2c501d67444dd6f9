"""Plant speed: real-time factor of the full chain in-process (the closed loop of `simulate --plant
full`) and of the plant alone, optionally beside another revision measured in the same run, and
the per vehicle-step cost beside RotorPy stepping one multirotor (same machine, same process).

The machine is a noisy shared VM: every figure is the median of ``--repeats`` measurements, and
with ``--baseline`` the two trees are measured in alternation, so their ratio is fair.

    python bench/bench_plant.py                    # -> bench/results/plant.json
    python bench/bench_plant.py --baseline main    # and main's figures, interleaved, with the speed-up
    python bench/bench_plant.py --team-only        # the PX4 path's physics step -> bench/results/plant_team.json
    pip install -e '.[bench]'                      # brings RotorPy for the per vehicle-step comparison
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TARGET_REAL_TIME_FACTOR = 50.0


def measure(experiment: int, duration_s: float, plant_steps: int) -> dict:
    """One measurement of whatever tree ``gcs`` and ``sim_backend`` are imported from.

    Uses only what every revision has (run_full_experiment, Plant.step), so a baseline can run it.
    """
    from gcs.config import load_config

    try:
        from gcs.build import build_controller, build_layer, trajectory_of
        from sim_backend.experiments import initial_plant_state, plant_params_of, run_full_experiment
    except ImportError:  # a baseline from before gcs/build.py: its build_layer takes the plant's parameters
        from gcs.experiments import (
            build_controller,
            initial_plant_state,
            plant_params_of,
            run_full_experiment,
            trajectory_of,
        )
        from gcs.experiments import build_layer as build_layer_of_params

        def build_layer(cfg, run, controller):
            return build_layer_of_params(cfg, run, controller, plant_params_of(cfg))

    from gcs.core.frames import planar_angle_to_q_ned_frd
    from gcs.core.types import VehicleSetpoint
    from sim_backend.plant import Plant

    cfg = load_config(Path.cwd() / f"configs/full_exp{experiment}.toml")
    params = plant_params_of(cfg)
    layer = build_layer(cfg, cfg.runs[0], build_controller(cfg, cfg.runs[0]))
    state = initial_plant_state(cfg, params, layer, trajectory_of(cfg))
    # The process's first plant, timed apart: it loads the compiled inner loop (numba's cache), once
    # per process, like an import.
    t0 = time.perf_counter()
    plant = Plant(params, state, 1e-3)
    plant_start_s = time.perf_counter() - t0

    in_plant_s = [0.0]  # wall time spent inside the plant's step/advance during the closed loop
    originals = {name: getattr(Plant, name) for name in ("step", "advance")}

    def timed(method):
        def run(self, *args):
            t = time.perf_counter()
            method(self, *args)
            in_plant_s[0] += time.perf_counter() - t

        return run

    for name, method in originals.items():
        setattr(Plant, name, timed(method))
    try:
        t0 = time.perf_counter()
        results = run_full_experiment(cfg, duration_s=duration_s)
        closed_loop_wall_s = time.perf_counter() - t0
    finally:
        for name, method in originals.items():
            setattr(Plant, name, method)

    for j in range(4):  # hover-like setpoints, no GCS
        plant.set_setpoint(j, VehicleSetpoint(planar_angle_to_q_ned_frd(plant.state.vehicles[j][2]), 0.5))
    t0 = time.perf_counter()
    for _ in range(plant_steps):
        plant.step()
    step_us = (time.perf_counter() - t0) / plant_steps * 1e6
    advance_us = None
    if hasattr(plant, "advance"):  # ten steps per call, as the closed loop steps between control ticks
        t0 = time.perf_counter()
        for _ in range(plant_steps // 10):
            plant.advance(10)
        advance_us = (time.perf_counter() - t0) / (plant_steps // 10 * 10) * 1e6
    return {
        "closed_loop_real_time_factor": duration_s * len(results) / closed_loop_wall_s,
        "plant_start_s": plant_start_s,
        # The plant's own share of the closed loop (the rest is the GCS core and the logging).
        "plant_in_loop_real_time_factor": duration_s * len(results) / in_plant_s[0],
        "gcs_us_per_tick": (closed_loop_wall_s - in_plant_s[0])
        / (duration_s * len(results) * cfg.gcs.control_rate_hz)
        * 1e6,
        "plant_step_us": step_us,
        "plant_only_real_time_factor": 1e6 * plant.dt_s / step_us,
        "plant_advance_us": advance_us,
        "rms_pos_m": [m["rms_pos_m"] for _, m in results],
    }


def measure_team(plant_steps: int) -> dict:
    """Per physics step (us), in this process's runtime (numba, or CPython with CATENARY_PLANT_PURE=1):
    today's plant with four onboard-flown vehicles; the plant with four vehicles flown externally, given
    thrust and axis each step (``set_thrust``); and the PX4-in-the-loop physics step: four rigid
    bodies (sim_backend/quadrotor.py, iris geometry) and that plant (QuadrotorTeam.step)."""
    from gcs.config import load_config
    from gcs.core.frames import planar_angle_to_q_ned_frd
    from gcs.core.types import VehicleSetpoint
    from sim_backend import plant_jit
    from sim_backend.airframe import parse_airframe
    from sim_backend.experiments import ground_plant_state, plant_params_of
    from sim_backend.plant import Plant
    from sim_backend.quadrotor_team import QuadrotorTeam

    sys.path.insert(0, str(ROOT))
    from tests.unit.test_airframe import IRIS  # the iris's CA_ROTOR* lines, as PX4 SITL's airframe

    params = plant_params_of(load_config(ROOT / "configs/full_exp2.toml"))

    def airborne() -> Plant:  # vehicles 0.3 m above their landed places, cables slack: hover
        st = ground_plant_state(params)
        for v in st.vehicles:
            v[1] += 0.3
            v[6] = params.vehicles[0].mass_kg * params.gravity_mps2
        return Plant(params, st)

    def per_step_us(step, repeats: int = 5) -> float:
        samples = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            for _ in range(plant_steps):
                step()
            samples.append((time.perf_counter() - t0) / plant_steps * 1e6)
        return statistics.median(samples)

    onboard = airborne()
    for j in range(4):
        onboard.set_setpoint(j, VehicleSetpoint(planar_angle_to_q_ned_frd(0.0), 0.5))
    external = airborne()
    for j in range(4):
        external.fly_externally(j)
    weight = params.vehicles[0].mass_kg * params.gravity_mps2

    def external_step():
        for j in range(4):
            external.set_thrust(j, weight, (0.0, 0.0, 1.0), 0.0)
        external.step()

    team = QuadrotorTeam.of_plant(airborne(), parse_airframe(IRIS))
    for j in range(4):
        team.set_commands(j, [params.vehicles[j].thr_hover] * 4)
    onboard_us = per_step_us(onboard.step)
    team_us = per_step_us(team.step)
    return {
        "runtime": "numba" if plant_jit.COMPILED else "CPython",
        "onboard_plant_step_us": onboard_us,
        "external_plant_step_us": per_step_us(external_step),
        "team_step_us": team_us,
        "team_over_onboard": team_us / onboard_us,
        "team_real_time_factor_at_1kHz": 1e3 / team_us,
    }


def measure_team_in(pure: bool, plant_steps: int) -> dict:
    """``measure_team`` in a fresh interpreter of this tree, compiled or (``pure``) in CPython."""
    code = (
        f"import json, sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); import bench_plant; "
        f"print(json.dumps(bench_plant.measure_team({plant_steps})))"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT), "CATENARY_PLANT_PURE": "1" if pure else "0"}
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.splitlines()[-1])


def print_team(figures: list[dict]) -> None:
    for f in figures:
        print(
            f"  {f['runtime']:>7}: per step, onboard plant {f['onboard_plant_step_us']:.1f} us; externally flown plant "
            f"{f['external_plant_step_us']:.1f} us; 4 bodies + plant {f['team_step_us']:.1f} us "
            f"({f['team_over_onboard']:.1f}x onboard, {f['team_real_time_factor_at_1kHz']:.0f}x real time at 1 kHz)"
        )


def measure_in(tree: Path, experiment: int, duration_s: float, plant_steps: int) -> dict:
    """``measure`` in a fresh interpreter importing ``tree``'s code."""
    code = (
        f"import json, sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); import bench_plant; "
        f"print(json.dumps(bench_plant.measure({experiment}, {duration_s}, {plant_steps})))"
    )
    env = {**os.environ, "PYTHONPATH": str(tree)}
    proc = subprocess.run([sys.executable, "-c", code], cwd=tree, env=env, capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.splitlines()[-1])


def summarise(samples: list[dict]) -> dict:
    out = {}
    for key in (
        "closed_loop_real_time_factor",
        "plant_in_loop_real_time_factor",
        "gcs_us_per_tick",
        "plant_step_us",
        "plant_only_real_time_factor",
        "plant_advance_us",
        "plant_start_s",
    ):
        values = [s[key] for s in samples if s.get(key) is not None]
        if not values:
            continue
        out[key] = {"median": statistics.median(values), "min": min(values), "max": max(values), "samples": values}
    out["rms_pos_m"] = samples[0]["rms_pos_m"]
    return out


def rotorpy_step_us(steps: int, method: str) -> float | None:
    try:
        import numpy as np
        from rotorpy.vehicles.crazyflie_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
    except ImportError:
        return None
    quad = Multirotor(quad_params, integrator_kwargs={"method": method}) if method else Multirotor(quad_params)
    hover = float(np.sqrt(quad_params["mass"] * 9.81 / (4 * quad_params["k_eta"])))
    state = {
        "x": np.zeros(3),
        "v": np.zeros(3),
        "q": np.array([0, 0, 0, 1.0]),
        "w": np.zeros(3),
        "wind": np.zeros(3),
        "rotor_speeds": np.full(4, hover),
    }
    control = {"cmd_motor_speeds": np.full(4, hover)}
    samples = []
    for _ in range(3):
        t0 = time.perf_counter()
        s = dict(state)
        for _ in range(steps):
            s = quad.step(s, control, 1e-3)
        samples.append((time.perf_counter() - t0) / steps * 1e6)
    return float(statistics.median(samples))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--experiment", type=int, default=2, help="configs/full_exp<N>.toml (default 2: the QP run)")
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds of each closed-loop run")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--plant-steps", type=int, default=5000)
    ap.add_argument("--baseline", help="a revision (e.g. main) measured in alternation with this tree")
    ap.add_argument("--out", default=str(ROOT / "bench/results/plant.json"))
    ap.add_argument(
        "--team-only",
        action="store_true",
        help="only the PX4-in-the-loop physics step against the onboard plant -> bench/results/plant_team.json",
    )
    args = ap.parse_args()

    team = [measure_team_in(pure, args.plant_steps) for pure in (False, True)]
    if args.team_only:
        out = Path(args.out if args.out != ap.get_default("out") else ROOT / "bench/results/plant_team.json")
        report = {
            "benchmark": "plant_team",
            "machine": {"python": platform.python_version(), "processor": platform.machine(), "cores": os.cpu_count()},
            "physics_hz": 1000,
            "plant_steps": args.plant_steps,
            "externally_flown": team,
        }
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(report, indent=2) + "\n")
        print("PX4-in-the-loop physics step (median of 5):")
        print_team(team)
        print(f"wrote {out}")
        return

    with tempfile.TemporaryDirectory(prefix="bench_plant_") as tmp:
        trees = {"this tree": ROOT}
        if args.baseline:
            sys.path.insert(0, str(ROOT))  # here only: measure() must import the measured tree's code
            from bench.revisions import export_tree

            trees = {args.baseline: export_tree(args.baseline, Path(tmp)), **trees}
        samples: dict[str, list[dict]] = {name: [] for name in trees}
        for _ in range(args.repeats):
            for name, tree in trees.items():
                samples[name].append(measure_in(tree, args.experiment, args.duration, args.plant_steps))
    figures = {name: summarise(s) for name, s in samples.items()}
    ours = figures["this tree"]
    per_vehicle_us = ours["plant_step_us"]["median"] / 4  # the box and cables ride along with the four vehicles
    rotorpy_us = rotorpy_step_us(2000, "RK45")
    report = {
        "benchmark": "plant",
        "machine": {"python": platform.python_version(), "processor": platform.machine(), "cores": os.cpu_count()},
        "config": f"configs/full_exp{args.experiment}.toml",
        "simulated_s": args.duration,
        "repeats": args.repeats,
        "physics_hz": 1000,
        "target_real_time_factor": TARGET_REAL_TIME_FACTOR,
        "trees": figures,
        "per_vehicle_step_us": per_vehicle_us,
        "rotorpy_multirotor_step_us": {"RK45 (its default)": rotorpy_us, "RK23": rotorpy_step_us(2000, "RK23")},
        "ratio_rotorpy_RK45_over_ours_per_vehicle": (rotorpy_us / per_vehicle_us) if rotorpy_us else None,
        "externally_flown": team,
    }
    if args.baseline:
        base = figures[args.baseline]
        report["speedup_over_baseline"] = {
            key: ours[key]["median"] / base[key]["median"]
            for key in ("closed_loop_real_time_factor", "plant_only_real_time_factor")
        }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(report, indent=2) + "\n")
    print(f"exp {args.experiment}, {args.duration:g} s simulated, median of {args.repeats} (min..max):")
    for name, f in figures.items():
        c, p = f["closed_loop_real_time_factor"], f["plant_only_real_time_factor"]
        adv = f", {f['plant_advance_us']['median']:.1f} us in advance(10)" if "plant_advance_us" in f else ""
        inside = (
            f"; inside it the plant {f['plant_in_loop_real_time_factor']['median']:.0f}x, the GCS and logging "
            f"{f['gcs_us_per_tick']['median']:.0f} us per tick"
            if "gcs_us_per_tick" in f
            else ""
        )
        start = (
            f"; first plant of the process {f['plant_start_s']['median'] * 1e3:.0f} ms" if "plant_start_s" in f else ""
        )
        print(
            f"  {name:>10}: closed loop {c['median']:.1f}x ({c['min']:.1f}..{c['max']:.1f}){inside}; plant alone "
            f"{p['median']:.0f}x ({f['plant_step_us']['median']:.1f} us per step(){adv}){start}"
        )
    if args.baseline:
        s = report["speedup_over_baseline"]
        print(
            f"  speed-up over {args.baseline}: closed loop {s['closed_loop_real_time_factor']:.2f}x, "
            f"plant alone {s['plant_only_real_time_factor']:.2f}x"
        )
    inside, whole = ours["plant_in_loop_real_time_factor"]["median"], ours["closed_loop_real_time_factor"]["median"]
    print(
        f"  target >= {TARGET_REAL_TIME_FACTOR:g}x: the plant inside the closed loop {inside:.0f}x, "
        f"the whole closed loop (plant, GCS core, log) {whole:.1f}x"
    )
    if rotorpy_us:
        print(
            f"per vehicle-step: ours {per_vehicle_us:.1f} us, RotorPy RK45 {rotorpy_us:.1f} us "
            f"(ratio {rotorpy_us / per_vehicle_us:.1f}x)"
        )
    else:
        print(f"per vehicle-step: ours {per_vehicle_us:.1f} us (RotorPy not installed: pip install -e '.[bench]')")
    print("PX4-in-the-loop physics step (median of 5):")
    print_team(team)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
