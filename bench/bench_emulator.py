"""Emulator benchmarks: lockstep real-time factor with a minimal pymavlink controller on four
vehicles, telemetry rates achieved per link, and CPU per vehicle in real-time mode.

    python bench/bench_emulator.py      # -> bench/results/emulator.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.lockstep_client import LockstepTeam  # noqa: E402
from tests.integration.emulator_fixtures import emulator_config, running_emulator  # noqa: E402

TICKS = os.sysconf("SC_CLK_TCK")


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS  # utime + stime


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--periods", type=int, default=3000, help="lockstep control periods (10 ms each)")
    ap.add_argument("--realtime-s", type=float, default=10.0, help="wall seconds of the real-time CPU measurement")
    ap.add_argument("--out", default=str(ROOT / "bench/results/emulator.json"))
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp())
    report = {"benchmark": "emulator", "cores": os.cpu_count()}

    cfg, ports = emulator_config(tmp)
    with running_emulator(cfg, "--lockstep") as proc:
        team = LockstepTeam(ports)
        try:
            team.fly(periods=150, thrust=0.0, arm_after=10**9)  # warm up: stream before arming
            cpu0, team.telemetry = cpu_s(proc.pid), {}
            sim_s, wall_s, _ = team.fly(periods=args.periods, thrust=0.55, arm_after=0)
            cpu = cpu_s(proc.pid) - cpu0
            report["lockstep"] = {
                "periods": args.periods,
                "simulated_s": sim_s,
                "wall_s": wall_s,
                "real_time_factor": sim_s / wall_s,
                "target": 10.0,
                "emulator_cpu_s": cpu,
                "emulator_cpu_per_simulated_s": cpu / sim_s,
                "telemetry_hz_per_vehicle_api_link": {k: v / sim_s / 4 for k, v in sorted(team.telemetry.items())},
            }
        finally:
            team.close()

    cfg, ports = emulator_config(tmp)
    with running_emulator(cfg) as proc:
        team = LockstepTeam(ports)  # here only as a listener on the API links
        try:
            time.sleep(1.0)
            team.read_telemetry()
            team.telemetry = {}
            cpu0, wall0 = cpu_s(proc.pid), time.perf_counter()
            end = wall0 + args.realtime_s
            while time.perf_counter() < end:
                time.sleep(0.05)
                team.read_telemetry()
            wall = time.perf_counter() - wall0
            cpu = cpu_s(proc.pid) - cpu0
            report["real_time"] = {
                "wall_s": wall,
                "emulator_cpu_fraction": cpu / wall,
                "cpu_fraction_per_vehicle": cpu / wall / 4,
                "telemetry_hz_per_vehicle_api_link": {k: v / wall / 4 for k, v in sorted(team.telemetry.items())},
            }
        finally:
            team.close()

    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(report, indent=2) + "\n")
    ls, rt = report["lockstep"], report["real_time"]
    print(
        f"lockstep: {ls['simulated_s']:.1f} s simulated in {ls['wall_s']:.2f} s"
        f" -> {ls['real_time_factor']:.1f}x real time "
        f"(emulator CPU {ls['emulator_cpu_per_simulated_s'] * 1e3:.0f} ms per simulated s)"
    )
    print(
        f"real time: emulator uses {rt['emulator_cpu_fraction'] * 100:.1f} % of a core, "
        f"{rt['cpu_fraction_per_vehicle'] * 100:.1f} % per vehicle"
    )
    print(
        "telemetry per vehicle (API link, real time): "
        + ", ".join(f"{k} {v:.1f} Hz" for k, v in rt["telemetry_hz_per_vehicle_api_link"].items())
    )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
