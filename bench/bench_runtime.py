"""GCS runtime benchmarks against the emulator (real time, as with real vehicles):

1. loop period jitter (tick start after its deadline) and compute time per tick at 100 Hz and 250 Hz;
2. latency from a box pose's arrival to the setpoints leaving (the pose's age when they are sent;
   in lockstep the tick is triggered by the pose itself, so that run isolates the GCS's own share);
3. teams per GCS process: N missions (4 vehicles each, one emulator each) in one asyncio loop at
   100 Hz, for growing N, until the loop misses its deadlines.

    python bench/bench_runtime.py                  # -> bench/results/runtime.json
    python bench/bench_runtime.py --teams 1 2 3 4 6

Every mission is the default one with a 10 s tracking phase. Emulators are separate processes and
share the machine's cores with the GCS, as they would with a SITL team on one computer.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import logging
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from gcs.config import load_config  # noqa: E402
from gcs.flight.launch import fly_mission, write_run_folder  # noqa: E402
from sim_backend.emulator_process import emulator_process  # noqa: E402
from tests.integration.emulator_fixtures import emulator_config  # noqa: E402


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process so far (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def mission_config(tmp: Path, name: str, rate_hz: float = 100.0) -> Path:
    d = tmp / name
    d.mkdir(parents=True)
    path, _ = emulator_config(d, duration_s=10.0, control_rate_hz=rate_hz)
    return path


def fly(paths: list[Path], lockstep: bool = False) -> list[dict]:
    """Fly one mission per config concurrently in this process; one summary each."""
    with contextlib.ExitStack() as stack:
        emulators = [
            stack.enter_context(
                emulator_process("emulate", "--config", str(p), *(["--lockstep"] if lockstep else []), cwd=ROOT)
            )
            for p in paths
        ]
        cfgs = [load_config(p) for p in paths]

        async def all_missions():
            return await asyncio.gather(*(fly_mission(c, p.parent, lockstep) for c, p in zip(cfgs, paths)))

        t0, cpu0, emu0 = time.perf_counter(), time.process_time(), [cpu_s(e.pid) for e in emulators]
        results = asyncio.run(all_missions())
        wall = time.perf_counter() - t0
        gcs_cpu = (time.process_time() - cpu0) / wall
        emu_cpu = [(cpu_s(e.pid) - c) / wall for e, c in zip(emulators, emu0)]
    out = []
    for cfg, p, r in zip(cfgs, paths, results):
        s = write_run_folder(cfg, p.parent, r, {})
        out.append(
            {
                "completed": s["completed"],
                "failsafes": s["failsafes"],
                "wall_s": wall,
                "gcs_cpu_cores": gcs_cpu,
                "emulator_cpu_cores": emu_cpu,
                "rms_pos_mm": s["tracking"].get("rms_pos_m", float("nan")) * 1e3,
                "loop": s["loop"],
            }
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rates", type=float, nargs="+", default=[100.0, 250.0])
    ap.add_argument("--teams", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    ap.add_argument("--out", default=str(ROOT / "bench/results/runtime.json"))
    args = ap.parse_args()
    logging.basicConfig(level=logging.ERROR)
    tmp = Path(tempfile.mkdtemp(prefix="bench_runtime_"))
    report: dict = {"benchmark": "runtime", "cores": os.cpu_count(), "rates": {}, "teams": {}}

    for rate in args.rates:
        [r] = fly([mission_config(tmp, f"rate{rate:g}", rate)])
        report["rates"][f"{rate:g}"] = r
        lt, ct, age = r["loop"]["lateness_ms"], r["loop"]["compute_ms"], r["loop"]["pose_age_at_send_ms"]
        print(
            f"{rate:5g} Hz: lateness p50 {lt['p50']:.2f} / p99 {lt['p99']:.2f} / max {lt['max']:.2f} ms; compute p50 "
            f"{ct['p50']:.2f} / p99 {ct['p99']:.2f} ms; "
            f"pose age at send p50 {age['p50']:.2f} / p99 {age['p99']:.2f} ms; "
            f"overruns {r['loop']['overruns']}; rms {r['rms_pos_mm']:.1f} mm; completed {r['completed']}"
        )
    [r] = fly([mission_config(tmp, "lockstep")], lockstep=True)
    report["lockstep_pose_to_setpoints"] = r
    age = r["loop"]["pose_age_at_send_ms"]
    print(f"lockstep (tick on the pose): pose arrival -> setpoints sent p50 {age['p50']:.2f} / p99 {age['p99']:.2f} ms")

    for n in args.teams:
        rs = fly([mission_config(tmp, f"teams{n}-{k}") for k in range(n)])
        p99 = max(x["loop"]["lateness_ms"]["p99"] for x in rs)
        overrun_frac = sum(x["loop"]["overruns"] for x in rs) / max(1, sum(x["loop"]["ticks"] for x in rs))
        ok = all(x["completed"] for x in rs)
        report["teams"][str(n)] = {
            "lateness_p99_ms_worst": p99,
            "overrun_fraction": overrun_frac,
            "gcs_cpu_cores": rs[0]["gcs_cpu_cores"],
            "emulator_cpu_cores": rs[0]["emulator_cpu_cores"],
            "all_completed": ok,
            "rms_pos_mm": [x["rms_pos_mm"] for x in rs],
            "failsafes": [x["failsafes"] for x in rs],
        }
        print(
            f"{n} team(s): worst lateness p99 {p99:.2f} ms, overruns {100 * overrun_frac:.2f} %, all completed {ok}; "
            f"GCS {rs[0]['gcs_cpu_cores']:.2f} cores, emulators {sum(rs[0]['emulator_cpu_cores']):.2f} cores"
        )
        if not ok or p99 > 10.0:
            break
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
