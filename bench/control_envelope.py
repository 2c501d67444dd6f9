"""Control beyond the paper's circle: the case table and the agility envelope, on the full plant in-process.

    python bench/control_envelope.py [--workers 2] [--quick] [--no-agility] [--set section.key=JSON ...]
                                     [--out bench/results/control_envelope.json]

Every case is configs/full_exp3.toml's adaptive run (unknown mass, inertia and contacts; 100 Hz,
10 ms each way, MC_ROLL_P 12 unless the case says otherwise) with a few things changed:

- cases: true contacts at every corner of +-5 cm around the nominal ones (each edge independently,
  y and z: 16 corners), boxes of 0.05, 0.3 and 1.25 kg, a circle and a figure-eight at 1.5 m/s
  (peak); PX4's default MC_ROLL_P 6.5 with 25 ms each way at 100 Hz; a 0.3 N lateral gust for 2 s.
- agility: the fastest circle (radius 1 m) and figure-eight (1 m x 0.5 m half sizes) tracked under
  1 cm RMS without slip, in steps of 0.1 rad/s.

A case passes when no cable slips and the RMS position error over [10, 20] s is under 5 mm; a case in
which some vehicle's thrust setpoint reached full thrust is also counted as beyond the vehicles' thrust.
``--quick`` runs only the four corners where both edges move alike and their opposites.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

NOMINAL = ((0.5, -0.75), (-0.5, -0.75))
OFFSET_M = 0.05
MASSES_KG = (0.05, 0.3, 1.25)
SPEED_MPS = 1.5
F8_HALF = (1.0, 0.5)  # half width, half height; peak speed omega * hypot of them
PASS_RMS_M, AGILE_RMS_M = 0.005, 0.01
SATURATED_NORM = 0.999  # a vehicle's normalized thrust setpoint at its top


def run_case(spec: dict) -> dict:
    """One full-plant run of ``spec`` (see ``cases``); returns its metrics beside the spec."""
    from gcs.config import load_config
    from sim_backend import experiments

    cfg = load_config(ROOT / "configs/full_exp3.toml")
    t = spec["trajectory"]
    trajectory = (
        {"kind": "circle", "center_m": (0.0, 0.0), "radius_m": 1.0, "omega_radps": t["omega_radps"]}
        if t["kind"] == "circle"
        else {
            "kind": "figure_eight",
            "half_width_m": F8_HALF[0],
            "half_height_m": F8_HALF[1],
            "omega_radps": t["omega_radps"],
        }
    )
    cfg = cfg.model_validate(
        {
            **cfg.model_dump(),
            "runs": [cfg.runs[0].model_dump()],
            "box": {
                **cfg.box.model_dump(),
                "mass_kg": spec["mass_kg"],
                "inertia_kgm2": max(0.1, 0.27 * spec["mass_kg"]),  # a uniform 1 x 1.5 m plate, at least 0.1
                "p1_B_m": spec["p1"],
                "p2_B_m": spec["p2"],
            },
            "trajectory": trajectory,
            "vehicle": {**cfg.vehicle.model_dump(), "mc_roll_p": spec.get("mc_roll_p", 12.0)},
            "gcs": {**cfg.gcs.model_dump(), "delay_s": spec.get("delay_s", 0.010)},
            "sim": {**cfg.sim.model_dump(), "duration_s": 20.0},
            "events": [
                {"kind": "wind", "t_s": g[0], "duration_s": g[1], "force_W_N": (g[2], 0.0)}
                for g in [spec.get("gust")]
                if g
            ],
        }
    )
    if spec.get("set"):
        data = cfg.model_dump()
        for change in spec["set"]:  # "section.key=value", value as JSON
            name, value = change.split("=", 1)
            section, key = name.split(".")
            data[section][key] = json.loads(value)
        cfg = cfg.model_validate(data)
    gust = spec.get("gust")
    ((log, m),) = experiments.run_full_experiment(cfg)
    c = log.columns
    out = {
        **spec,
        "rms_pos_m": m["rms_pos_m"],
        "max_pos_err_m": m["max_pos_err_m"],
        "rms_theta_deg": m["rms_theta_deg"],
        "slips": m["slip_events"],
        "released": m["released"],
        "mass_hat_kg": m.get("mass_estimate_final_kg"),
        "max_thrust_norm": max(float(max(c[f"v{j}_thrust_norm"])) for j in range(1, 5)),
    }
    if gust:
        import numpy as np

        t = c["t_s"]
        end = gust[0] + gust[1]
        bad = (t >= end) & ((c["pos_err_m"] > 0.005) | (np.abs(c["theta_err_deg"]) > 0.5))
        idx = np.nonzero(bad)[0]
        out["settle_after_gust_s"] = float(t[idx[-1]] - end) if len(idx) else 0.0
        out["peak_after_gust_m"] = float(np.max(c["pos_err_m"][t >= gust[0]]))
    return out


def corners(quick: bool) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    offsets = list(itertools.product((-OFFSET_M, OFFSET_M), repeat=4))
    if quick:
        offsets = [o for o in offsets if o[0] == o[2] and o[1] == o[3]]
    (a, b), (c, d) = NOMINAL
    return [((a + o[0], b + o[1]), (c + o[2], d + o[3])) for o in offsets]


def cases(quick: bool) -> list[dict]:
    circle = {"kind": "circle", "omega_radps": SPEED_MPS}
    f8 = {"kind": "figure_eight", "omega_radps": round(SPEED_MPS / math.hypot(*F8_HALF), 4)}
    out = []
    for (p1, p2), mass, traj in itertools.product(corners(quick), MASSES_KG, (circle, f8)):
        out.append({"group": "contacts x mass x path", "p1": p1, "p2": p2, "mass_kg": mass, "trajectory": traj})
    nominal = {"p1": (0.5, -0.80), "p2": (-0.5, -0.80)}  # Exp. 3's truth: 5 cm below the guesses
    for mass in MASSES_KG:
        slow = {"kind": "circle", "omega_radps": 1.0}
        out.append(
            {"group": "MC_ROLL_P 6.5, 25 ms", **nominal, "mass_kg": mass, "trajectory": slow, "mc_roll_p": 6.5}
            | {"delay_s": 0.025}
        )
        out.append(
            {"group": "gust 0.3 N, 2 s", **nominal, "mass_kg": mass, "trajectory": slow, "gust": (10.0, 2.0, 0.3)}
        )
    return out


def agility(max_omega: float = 4.0) -> list[dict]:
    nominal = {"p1": (0.5, -0.80), "p2": (-0.5, -0.80), "mass_kg": 0.1}
    out = []
    for kind in ("circle", "figure_eight"):
        for k in range(10, round(max_omega * 10) + 1):
            out.append({"group": f"agility {kind}", **nominal, "trajectory": {"kind": kind, "omega_radps": k / 10}})
    return out


def peak_speed_mps(traj: dict) -> float:
    return traj["omega_radps"] * (1.0 if traj["kind"] == "circle" else math.hypot(*F8_HALF))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--no-agility", action="store_true")
    ap.add_argument(
        "--set", action="append", default=[], help="section.key=JSON value, e.g. adaptive.contacts='\"symmetric\"'"
    )
    ap.add_argument("--out", default=str(ROOT / "bench/results/control_envelope.json"))
    args = ap.parse_args()
    specs = [{**spec, "set": args.set} for spec in cases(args.quick) + ([] if args.no_agility else agility())]
    t0 = time.perf_counter()
    results = []
    with ProcessPoolExecutor(args.workers) as pool:
        for k, r in enumerate(pool.map(run_case, specs), 1):
            results.append(r)
            if k % 10 == 0 or k == len(specs):
                print(f"{k}/{len(specs)} runs, {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    summary = {}
    for group in dict.fromkeys(r["group"] for r in results):
        rows = [r for r in results if r["group"] == group]
        if group.startswith("agility"):
            ok = [r for r in rows if r["slips"] == 0 and r["rms_pos_m"] < AGILE_RMS_M]
            best = max(ok, key=lambda r: r["trajectory"]["omega_radps"], default=None)
            summary[group] = {
                "fastest_omega_radps": best and best["trajectory"]["omega_radps"],
                "peak_speed_mps": best and round(peak_speed_mps(best["trajectory"]), 3),
                "rms_pos_m": best and best["rms_pos_m"],
                "max_thrust_norm": best and best["max_thrust_norm"],
            }
            continue
        rms = [r["rms_pos_m"] for r in rows]
        summary[group] = {
            "runs": len(rows),
            "passed": sum(1 for r in rows if r["slips"] == 0 and r["rms_pos_m"] < PASS_RMS_M),
            "slipped": sum(1 for r in rows if r["slips"]),
            # Beyond what the vehicles can lift: some motor command reached full thrust.
            "thrust_saturated": sum(1 for r in rows if r["max_thrust_norm"] >= SATURATED_NORM),
            "passed_within_thrust": sum(
                1
                for r in rows
                if r["slips"] == 0 and r["rms_pos_m"] < PASS_RMS_M and r["max_thrust_norm"] < SATURATED_NORM
            ),
            "rms_pos_mm_median": sorted(rms)[len(rms) // 2] * 1e3,
            "rms_pos_mm_max": max(rms) * 1e3,
            "worst": max(rows, key=lambda r: r["rms_pos_m"]),
        }
    for group, s in summary.items():
        print(f"{group:<26} " + json.dumps({k: v for k, v in s.items() if k != "worst"}))
        if "worst" in s:
            w = s["worst"]
            print(
                f"{'':<26} worst: p1 {w['p1']} p2 {w['p2']} {w['mass_kg']} kg {w['trajectory']}: "
                f"{w['rms_pos_m'] * 1e3:.2f} mm, theta {w['rms_theta_deg']:.2f} deg, slips {w['slips']}"
            )
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"summary": summary, "runs": results}, indent=1, default=str) + "\n")
    print(f"{len(results)} runs in {time.perf_counter() - t0:.0f} s; wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
