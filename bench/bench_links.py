"""The two vehicle-link backends on the same mission: `catenary launch` with `[links] backend` =
pymavlink and mavsdk, in lockstep and in real time, interleaved, each repeated.

    python bench/bench_links.py [--repeats 2] [--duration-s 20]   # -> bench/results/links.json
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tests.integration.emulator_fixtures import emulator_config  # noqa: E402

BACKENDS = ("pymavlink", "mavsdk")


def children_cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)  # launch and, waited for by it, the emulator
    return r.ru_utime + r.ru_stime


def run(tmp: Path, backend: str, lockstep: bool, duration_s: float) -> dict:
    d = Path(tempfile.mkdtemp(dir=tmp))
    cfg, _ = emulator_config(d, extra=f'\n[links]\nbackend = "{backend}"\n', duration_s=duration_s)
    cmd = [sys.executable, "-m", "gcs.cli", "launch", "--config", str(cfg), "--out", str(d / "run")]
    cpu0, t0 = children_cpu_s(), time.monotonic()
    proc = subprocess.run(
        cmd + (["--lockstep"] if lockstep else []),
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        timeout=600,
    )
    wall, cpu = time.monotonic() - t0, children_cpu_s() - cpu0
    summary = json.loads((d / "run/summary.json").read_text()) if (d / "run/summary.json").exists() else {}
    return {
        "exit": proc.returncode,
        "completed": summary.get("completed", False),
        "wall_s": wall,
        "cpu_s": cpu,
        "rms_pos_m": summary.get("tracking", {}).get("rms_pos_m"),
        "failsafes": summary.get("failsafes"),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--duration-s", type=float, default=20.0, help="tracking phase of the mission")
    ap.add_argument("--out", default=str(ROOT / "bench/results/links.json"))
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp())
    report = {"benchmark": "links", "cores": os.cpu_count(), "duration_s": args.duration_s, "runs": []}
    for rep in range(args.repeats):
        for lockstep in (True, False):
            for backend in BACKENDS:  # interleaved, so machine noise hits both alike
                r = run(tmp, backend, lockstep, args.duration_s)
                r.update(backend=backend, lockstep=lockstep, repeat=rep)
                report["runs"].append(r)
                print(json.dumps(r), flush=True)
    report["summary"] = {
        f"{b}/{'lockstep' if ls else 'realtime'}": {
            k: statistics.median(r[k] for r in rs) for k in ("wall_s", "cpu_s", "rms_pos_m")
        }
        | {"completed": all(r["completed"] for r in rs)}
        for b in BACKENDS
        for ls in (True, False)
        if (
            rs := [
                r for r in report["runs"] if r["backend"] == b and r["lockstep"] == ls and r["rms_pos_m"] is not None
            ]
        )
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report["summary"], indent=2))


if __name__ == "__main__":
    main()
