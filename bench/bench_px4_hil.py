"""The same mission flown by the built-in emulator and by four real PX4 SITL instances on the plant.

    python bench/bench_px4_hil.py               # default mission, 2 runs each -> bench/results/px4_hil.json
    python bench/bench_px4_hil.py --runs 3 --config configs/emulator.toml

Each run is one `catenary launch` (real time, the GCS as users run it), alternating the two paths so
that a busy machine weighs on both alike: ``--vehicles emulator`` then ``--vehicles px4``. Per run:
wall time of the whole command (PX4's boot and EKF2 convergence included), CPU seconds of the
command and everything it started (getrusage of waited-for children: GCS, world, PX4 processes),
the box's tracking RMS and max error over the metrics window, and the verdict. The summary gives the
ratios PX4 / emulator of the medians, from the same session.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def children_cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def fly(vehicles: str, config: Path, out: Path, instance: int) -> dict:
    cpu0, t0 = children_cpu_s(), time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "launch", "--vehicles", vehicles, "--instance", str(instance)]
        + ["--config", str(config), "--out", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    wall_s, cpu_s = time.monotonic() - t0, children_cpu_s() - cpu0
    summary = json.loads((out / "summary.json").read_text()) if (out / "summary.json").exists() else {}
    tracking = summary.get("tracking") or {}
    return {
        "vehicles": vehicles,
        "exit_code": proc.returncode,
        "completed": bool(summary.get("completed")),
        "wall_s": wall_s,
        "cpu_s": cpu_s,
        "rms_pos_mm": 1e3 * tracking["rms_pos_m"] if tracking.get("rms_pos_m") is not None else None,
        "max_pos_mm": 1e3 * tracking["max_pos_err_m"] if tracking.get("max_pos_err_m") is not None else None,
        "rms_theta_deg": tracking.get("rms_theta_deg"),
        "verdict": summary.get("verdict"),
    }


def median(runs: list[dict], key: str) -> float | None:
    values = [r[key] for r in runs if r[key] is not None]
    return statistics.median(values) if values else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "configs" / "emulator.toml"))
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--instance", type=int, default=1, help="ports of --instance N (PX4 instances 4N..4N+3)")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "px4_hil.json"))
    args = ap.parse_args()
    runs: list[dict] = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.runs):
            for vehicles in ("emulator", "px4"):
                r = fly(vehicles, Path(args.config), Path(tmp) / f"{vehicles}-{k}", args.instance)
                runs.append(r)
                print(
                    f"{vehicles:8s} run {k + 1}: {'completed' if r['completed'] else 'NOT completed'}, "
                    f"rms {r['rms_pos_mm'] or float('nan'):.1f} mm, wall {r['wall_s']:.1f} s, cpu {r['cpu_s']:.1f} s",
                    flush=True,
                )
    by = {v: [r for r in runs if r["vehicles"] == v] for v in ("emulator", "px4")}
    summary = {
        v: {key: median(rs, key) for key in ("rms_pos_mm", "max_pos_mm", "rms_theta_deg", "wall_s", "cpu_s")}
        | {"completed": sum(r["completed"] for r in rs), "runs": len(rs)}
        for v, rs in by.items()
    }
    ratio = {
        key: summary["px4"][key] / summary["emulator"][key]
        for key in ("rms_pos_mm", "wall_s", "cpu_s")
        if summary["px4"][key] and summary["emulator"][key]
    }
    result = {"config": str(args.config), "summary": summary, "px4_over_emulator": ratio, "runs": runs}
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({"summary": summary, "px4_over_emulator": ratio}, indent=2))


if __name__ == "__main__":
    main()
