"""Plant speed: real-time factor of the full chain in-process, and per vehicle-step cost beside
RotorPy stepping one multirotor in the same run (same machine, same process, as a ratio).

    pip install -e '.[bench]'        # brings RotorPy
    python bench/bench_plant.py      # -> bench/results/plant.json
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from gcs.config import load_config
from gcs.experiments import build_controller, build_layer, initial_plant_state, plant_params_of, run_full_experiment, trajectory_of
from gcs.frames import planar_angle_to_q_ned_frd
from gcs.types import VehicleSetpoint
from sim_backend.plant import Plant

ROOT = Path(__file__).resolve().parent.parent


def plant_only_step_us(cfg, steps: int) -> float:
    """Median-of-3 cost of one plant step (box + 4 vehicles, onboard loops, cables), no GCS."""
    params = plant_params_of(cfg)
    run = cfg.runs[0]
    controller = build_controller(cfg, run)
    layer = build_layer(cfg, run, controller, params)
    samples = []
    for _ in range(3):
        plant = Plant(params, initial_plant_state(cfg, params, layer, trajectory_of(cfg)), 1e-3)
        for j in range(4):
            plant.set_setpoint(j, VehicleSetpoint(planar_angle_to_q_ned_frd(plant.state.vehicles[j][2]), 0.5))
        t0 = time.perf_counter()
        for _ in range(steps):
            plant.step()
        samples.append((time.perf_counter() - t0) / steps * 1e6)
    return float(np.median(samples))


def rotorpy_step_us(steps: int, method: str) -> float | None:
    try:
        from rotorpy.vehicles.crazyflie_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
    except ImportError:
        return None
    quad = Multirotor(quad_params, integrator_kwargs={"method": method}) if method else Multirotor(quad_params)
    hover = float(np.sqrt(quad_params["mass"] * 9.81 / (4 * quad_params["k_eta"])))
    state = {"x": np.zeros(3), "v": np.zeros(3), "q": np.array([0, 0, 0, 1.0]), "w": np.zeros(3),
             "wind": np.zeros(3), "rotor_speeds": np.full(4, hover)}
    control = {"cmd_motor_speeds": np.full(4, hover)}
    samples = []
    for _ in range(3):
        t0 = time.perf_counter()
        s = dict(state)
        for _ in range(steps):
            s = quad.step(s, control, 1e-3)
        samples.append((time.perf_counter() - t0) / steps * 1e6)
    return float(np.median(samples))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds of the closed-loop run")
    ap.add_argument("--out", default=str(ROOT / "bench/results/plant.json"))
    args = ap.parse_args()
    cfg = load_config(ROOT / "configs/full_exp2.toml")

    t0 = time.perf_counter()
    (log, metrics), = run_full_experiment(cfg, duration_s=args.duration)
    wall = time.perf_counter() - t0
    plant_us = plant_only_step_us(cfg, 5000)
    rotorpy_us = rotorpy_step_us(2000, "RK45")
    rotorpy_rk23_us = rotorpy_step_us(2000, "RK23")
    per_vehicle_us = plant_us / 4  # the box and cables ride along with the four vehicles
    report = {
        "benchmark": "plant",
        "machine": {"python": platform.python_version(), "processor": platform.machine(), "cores": __import__("os").cpu_count()},
        "closed_loop": {
            "config": "configs/full_exp2.toml", "simulated_s": args.duration, "wall_s": wall,
            "real_time_factor": args.duration / wall, "physics_hz": 1000, "control_hz": cfg.gcs.control_rate_hz,
            "rms_pos_m": metrics["rms_pos_m"],
        },
        "plant_step_us": plant_us,
        "plant_only_real_time_factor": 1000.0 / plant_us,
        "per_vehicle_step_us": per_vehicle_us,
        "rotorpy_multirotor_step_us": {"RK45 (its default)": rotorpy_us, "RK23": rotorpy_rk23_us},
        "ratio_rotorpy_RK45_over_ours_per_vehicle": (rotorpy_us / per_vehicle_us) if rotorpy_us else None,
        "target_real_time_factor": 50.0,
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(report, indent=2) + "\n")
    print(f"closed loop: {args.duration:.0f} s simulated in {wall:.2f} s -> {args.duration / wall:.1f}x real time")
    print(f"plant step (box + 4 vehicles): {plant_us:.1f} us -> plant alone {1000 / plant_us:.1f}x real time at 1 kHz")
    print(f"per vehicle-step: ours {per_vehicle_us:.1f} us", end="")
    if rotorpy_us:
        print(f", RotorPy RK45 {rotorpy_us:.1f} us (ratio {rotorpy_us / per_vehicle_us:.1f}x), RK23 {rotorpy_rk23_us:.1f} us")
    else:
        print(" (RotorPy not installed: pip install -e '.[bench]')")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
