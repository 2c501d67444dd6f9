"""Where the cascade holds: a full-plant config's first run (default Experiment 2: known box) over
controller rate x transport delay x MC_ROLL_P (PX4's range), with the vehicle gains and lead the GCS
designs for each cell (gcs.core.control.lead). Results to bench/results/stability_map.json and a table.

A cell "holds" when no cable slips off its edge, no cable is slack after t = 1 s, and the RMS
position error over [10, 20] s is under 1 cm; "degraded" when it stays attached but misses one of
the last two; "lost" when a cable comes free or the state diverges.

    python bench/stability_map.py [--workers 2] [--config configs/full_exp3.toml --out FILE]
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from gcs.config import load_config

ROOT = Path(__file__).resolve().parent.parent
RATES_HZ = (50.0, 100.0, 250.0)
DELAYS_S = (0.0, 0.010, 0.025)
ROLL_P = (4.0, 6.5, 9.0, 12.0)


def cell(args: tuple[str, float, float, float]) -> dict:
    from sim_backend.experiments import run_full_experiment

    config, rate, delay, roll_p = args
    cfg = load_config(config)
    cfg = cfg.model_copy(
        update={
            "runs": cfg.runs[:1],
            "gcs": cfg.gcs.model_copy(update={"control_rate_hz": rate, "delay_s": delay}),
            "vehicle": cfg.vehicle.model_copy(update={"mc_roll_p": roll_p}),
        }
    )
    ((log, m),) = run_full_experiment(cfg)
    rms = m["rms_pos_m"]
    if m["released"] or not math.isfinite(rms):
        verdict = "lost"
    elif m["slack_fraction_after_1s"] > 0.0 or rms >= 0.01:
        verdict = "degraded"
    else:
        verdict = "holds"
    return {
        "control_rate_hz": rate,
        "delay_s": delay,
        "mc_roll_p": roll_p,
        "verdict": verdict,
        "rms_pos_m": rms,
        "rms_theta_deg": m["rms_theta_deg"],
        "slack_fraction_after_1s": m["slack_fraction_after_1s"],
        "slip_events": m["slip_events"],
        "release_time_s": m["release_time_s"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--config", default=str(ROOT / "configs/full_exp2.toml"), help="its first run is mapped")
    ap.add_argument("--out", default=str(ROOT / "bench/results/stability_map.json"))
    args = ap.parse_args()
    grid = [(args.config, *cell) for cell in itertools.product(RATES_HZ, DELAYS_S, ROLL_P)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        cells = list(pool.map(cell, grid))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(
        json.dumps({"benchmark": "stability_map", "config": args.config, "cells": cells}, indent=2, allow_nan=True)
        + "\n"
    )
    print(f"{'rate':>6} {'delay':>6} " + " ".join(f"{'P=' + format(p, 'g'):>16}" for p in ROLL_P))
    for rate, delay in itertools.product(RATES_HZ, DELAYS_S):
        row = [c for c in cells if c["control_rate_hz"] == rate and c["delay_s"] == delay]
        text = []
        for c in sorted(row, key=lambda c: c["mc_roll_p"]):
            rms = c["rms_pos_m"]
            text.append(f"{c['verdict']:>8} {'' if not math.isfinite(rms) else f'{rms * 1e3:5.1f}mm':>7}")
        print(f"{rate:5.0f}Hz {delay * 1e3:4.0f}ms " + " ".join(text))
    print(f"{len(grid)} runs in {time.perf_counter() - t0:.0f} s; wrote {args.out}")


if __name__ == "__main__":
    main()
