"""Allocation and controller-tick timing on a realistic request sequence.

The requests are those of the paper's Experiment 2 (box-level, 1 kHz, 20 s, including the initial
1 m transient where about 1.5 % of requests lie outside the cones). Every allocator replays the same
sequence in order, so "warm" means warm-started from the previous tick, as in the control loop.
Results (median and p99, microseconds) go to bench/results/allocation.json. "osqp_construct_and_solve"
builds a new OsqpAllocator per request (OSQP setup plus the exact fallback it carries) and solves.

    python bench/bench_allocation.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np
import osqp

from gcs.build import allocation_settings, build_controller, cones_of, trajectory_of
from gcs.config import load_config
from gcs.core.control.allocation import PseudoInverseAllocator
from gcs.core.control.allocation_exact import ExactAllocator
from gcs.core.control.allocation_osqp import OsqpAllocator
from gcs.core.control.geometry import wrench_matrix
from gcs.core.types import BoxState
from sim_backend.experiments import run_experiment

ROOT = Path(__file__).resolve().parent.parent
TARGETS_US = {"exact": 15.0, "osqp_warm": 50.0, "tick_pd_osqp": 100.0}


def stats(samples_ns: list[int]) -> dict:
    us = np.array(samples_ns) / 1e3
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)), "n": len(us)}


def time_calls(fn, args_list) -> list[int]:
    out = []
    for args in args_list:
        t0 = time.perf_counter_ns()
        fn(*args)
        out.append(time.perf_counter_ns() - t0)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="replays of the sequence; the best median is kept")
    ap.add_argument("--out", default=str(ROOT / "bench/results/allocation.json"))
    args = ap.parse_args()

    cfg = load_config(ROOT / "configs/paper_exp2.toml")
    ((log, _),) = run_experiment(cfg)
    c = log.columns
    requests = [(np.array([a, b, t]),) for a, b, t in zip(c["req_0"], c["req_1"], c["req_2"])]
    relaxed_share = float(np.mean(c["alloc_status"] == "relaxed"))
    D = wrench_matrix(np.array(cfg.model.p1_B_m), np.array(cfg.model.p2_B_m))
    cones, settings = cones_of(cfg), allocation_settings(cfg)

    results: dict[str, dict] = {}

    def best(name, make, fn_of, args_list):
        runs = []
        for _ in range(args.repeat):
            obj = make()
            runs.append(stats(time_calls(fn_of(obj), args_list)))
        results[name] = min(runs, key=lambda r: r["median_us"])

    best("pinv", lambda: PseudoInverseAllocator(D), lambda a: a.allocate, requests)
    best("exact", lambda: ExactAllocator(D, cones, settings), lambda a: a.allocate, requests)
    best("osqp_warm", lambda: OsqpAllocator(D, cones, settings), lambda a: a.allocate, requests)
    best(
        "osqp_cold_start",
        lambda: OsqpAllocator(D, cones, settings),
        lambda a: lambda w: a.allocate(w, warm=False),
        requests,
    )
    best(
        "osqp_construct_and_solve",
        lambda: None,
        lambda _: lambda w: OsqpAllocator(D, cones, settings).allocate(w),
        requests[::40],
    )

    # A whole controller tick: reference, wrench law, allocation (on the logged states).
    traj = trajectory_of(cfg)
    states = [
        (BoxState(t, [y, z], th, [vy, vz], om), t)
        for t, y, z, th, vy, vz, om in zip(
            c["t_s"], c["y_m"], c["z_m"], c["theta_rad"], c["vy_mps"], c["vz_mps"], c["omega_radps"]
        )
    ]
    run_cfg = {r.name: r for r in cfg.runs}["qp"]
    for name, allocator in (("tick_pd_osqp", "qp"), ("tick_pd_exact", "exact")):
        run = run_cfg.model_copy(update={"allocator": allocator})
        best(
            name,
            lambda run=run: build_controller(cfg, run),
            lambda ctl: lambda s, t: ctl.tick(s, traj.at(t), 1e-3),
            states,
        )
    adaptive_cfg = load_config(ROOT / "configs/paper_exp3.toml")
    ad_run = {r.name: r for r in adaptive_cfg.runs}["adaptive"]
    best(
        "tick_adaptive_osqp",
        lambda: build_controller(adaptive_cfg, ad_run),
        lambda ctl: lambda s, t: ctl.tick(s, traj.at(t), 1e-3),
        states,
    )

    report = {
        "benchmark": "allocation",
        "sequence": f"Experiment 2 requests, {len(requests)} ticks, {relaxed_share:.2%} outside the cones",
        "machine": {
            "python": platform.python_version(),
            "processor": platform.machine(),
            "numpy": np.__version__,
            "osqp": osqp.__version__,
            "cores": __import__("os").cpu_count(),
        },
        "results": results,
        "ratios": {
            "osqp_warm / exact": results["osqp_warm"]["median_us"] / results["exact"]["median_us"],
            "osqp_construct_and_solve / osqp_warm": results["osqp_construct_and_solve"]["median_us"]
            / results["osqp_warm"]["median_us"],
        },
        "targets_us": {k: {"target_median": v, "met": results[k]["median_us"] <= v} for k, v in TARGETS_US.items()},
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(report, indent=2) + "\n")
    width = max(map(len, results))
    for k, r in results.items():
        print(f"{k:<{width}}  median {r['median_us']:8.1f} us   p99 {r['p99_us']:8.1f} us   (n={r['n']})")
    for k, v in report["ratios"].items():
        print(f"{k}: {v:.2f}x")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
