"""Adaptive tracking on boxes the GCS does not know: asymmetric contacts, several masses, two paths.

    python bench/adaptive_cases.py [--plant full|box] [--contacts symmetric|independent] [--workers 2]
                                   [--quick] [--out bench/results/adaptive_cases.json]

Each case is configs/full_exp3.toml (full plant, 100 Hz, 10 ms each way; the GCS believes 0.05 kg,
0.05 kg m^2 and contacts [+-0.5, -0.75]) with the true box changed: contacts offset independently at
each edge by 5 cm in y and z, masses 0.05, 0.3 and 1.25 kg (inertia max(0.1, 0.27 m) kg m^2, a
uniform 1 x 1.5 m plate), on the 1 rad/s circle and a figure-eight at 0.75 rad/s. Only the
"adaptive" run, with [adaptive] contacts as given; ``--plant box`` flies the same cases on the box
plant (ideal tensions, the config's control rate). Prints RMS position error and theta over
[10, 20] s, the mean theta error (a steady tilt), slips and the final estimates against the truth.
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

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

CONTACTS = {  # (p1, p2) in {B}, m: each edge offset on its own, up to 5 cm in y and z
    "a": ((0.55, -0.70), (-0.45, -0.80)),
    "b": ((0.45, -0.80), (-0.55, -0.70)),
    "c": ((0.55, -0.80), (-0.55, -0.70)),
    "d": ((0.45, -0.70), (-0.45, -0.80)),
}
MASSES_KG = (0.05, 0.3, 1.25)
PATHS = {
    "circle 1 rad/s": {"kind": "circle", "center_m": (0.0, 0.0), "radius_m": 1.0, "omega_radps": 1.0},
    "eight 0.75 rad/s": {"kind": "figure_eight", "center_m": (0.0, 0.0), "omega_radps": 0.75},
}


def case_config(contacts: str, mass_kg: float, path: str, law_contacts: str = "symmetric", changes=()):
    from gcs.config import load_config

    cfg = load_config(ROOT / "configs/full_exp3.toml")
    p1, p2 = CONTACTS[contacts]
    box = cfg.box.model_copy(
        update={"mass_kg": mass_kg, "inertia_kgm2": max(0.1, 0.27 * mass_kg), "p1_B_m": p1, "p2_B_m": p2}
    )
    from gcs.config import ExperimentConfig

    data = cfg.model_dump()
    data["box"] = box.model_dump()
    data["trajectory"] = dict(PATHS[path])
    data["runs"] = [r for r in data["runs"] if r["name"] == "adaptive"]
    data["adaptive"]["contacts"] = law_contacts
    for change in changes:  # "section.key=value", value as JSON
        name, value = change.split("=", 1)
        section, key = name.split(".")
        data[section][key] = json.loads(value)
    return ExperimentConfig.model_validate(data)


def run_case(key: tuple[str, float, str, str, str, tuple[str, ...]]) -> dict:
    from sim_backend.experiments import run_experiment, run_full_experiment

    contacts, mass_kg, path, law_contacts, plant, changes = key
    cfg = case_config(contacts, mass_kg, path, law_contacts, changes)
    t0 = time.perf_counter()
    ((log, m),) = (run_full_experiment if plant == "full" else run_experiment)(cfg)
    cols = log.columns
    t = np.asarray(cols["t_s"])
    w0, w1 = cfg.sim.metrics_window_s
    sel = (t >= w0) & (t <= w1)
    e_th = np.asarray(cols["theta_rad"]) - np.asarray(cols["ref_theta_rad"])
    final = {k: float(np.asarray(v)[-1]) for k, v in cols.items() if "_hat" in k or "_true" in k}
    return {
        "contacts": contacts,
        "p1_B_m": CONTACTS[contacts][0],
        "p2_B_m": CONTACTS[contacts][1],
        "mass_kg": mass_kg,
        "path": path,
        "plant": plant,
        "law_contacts": law_contacts,
        "rms_pos_m": m["rms_pos_m"],
        "rms_theta_deg": m["rms_theta_deg"],
        "mean_theta_deg": math.degrees(float(np.mean(e_th[sel]))) if sel.any() else math.nan,
        "slip_events": m["slip_events"],
        "final": final,
        "wall_s": time.perf_counter() - t0,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--plant", choices=("full", "box"), default="full")
    ap.add_argument("--contacts", choices=("symmetric", "independent"), default="independent")
    ap.add_argument("--quick", action="store_true", help="contacts a only")
    ap.add_argument("--set", action="append", default=[], help="section.key=JSON value, e.g. gcs.delay_s=0.02")
    ap.add_argument("--out", default=str(ROOT / "bench/results/adaptive_cases.json"))
    args = ap.parse_args()
    contacts = ["a"] if args.quick else list(CONTACTS)
    grid = list(itertools.product(contacts, MASSES_KG, PATHS, [args.contacts], [args.plant], [tuple(args.set)]))
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        cases = list(pool.map(run_case, grid))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    doc = {"benchmark": "adaptive_cases", "plant": args.plant, "contacts": args.contacts, "set": args.set}
    doc["cases"] = cases
    Path(args.out).write_text(json.dumps(doc, indent=2, allow_nan=True) + "\n")
    print(f"{'contacts':>24} {'kg':>5} {'path':>17} {'rms mm':>7} {'th rms':>7} {'th mean':>8} {'slips':>5}  final")
    for c in cases:
        f = c["final"]
        est = " ".join(f"{k.replace('_hat', '')}={v:.3g}" for k, v in f.items() if "_hat" in k)
        print(
            f"{str(c['p1_B_m']) + str(c['p2_B_m']):>24} {c['mass_kg']:5.2f} {c['path']:>17} "
            f"{c['rms_pos_m'] * 1e3:7.2f} {c['rms_theta_deg']:6.2f}d {c['mean_theta_deg']:+7.2f}d "
            f"{c['slip_events']:5d}  {est}"
        )
    print(f"{len(grid)} runs in {time.perf_counter() - t0:.0f} s; wrote {args.out}")


if __name__ == "__main__":
    main()
