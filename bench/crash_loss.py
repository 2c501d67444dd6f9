"""What `kill -9` of `catenary launch` loses, and whether its emulator survives it.

Each run launches the default mission (a 10 s track; stale_s 1 s, heartbeat_timeout_s 3 s, so a loaded
machine does not end it first) on free ports, kills launch with SIGKILL at a
random moment between the start of take-up-slack and ``--window`` s of wall time later, and then
compares mission.csv on disk with what the mission had computed: the emulator, stopped by the
kill (parent-death signal), reports its clock, which in lockstep is one control period ahead of
the GCS's last tick and in real time is the kill's moment. Also: the emulator's pid gone and its
ports free again.

    python bench/crash_loss.py                      # 3 lockstep runs -> bench/results/crash_loss.json
    python bench/crash_loss.py --runs 1 --realtime  # one real-time run as well
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from gcs.build import control_rate_hz  # noqa: E402
from gcs.config import load_config  # noqa: E402
from tests.integration.emulator_fixtures import _free  # noqa: E402
from tests.integration.test_crash_safety import alive, emulator_pid, emulator_ports, launch, wait_for_phase  # noqa: E402


def one_run(lockstep: bool, window_s: float, rng: random.Random) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        tmp_path = Path(tmp)
        proc, out, ports = launch(tmp_path, lockstep=lockstep)
        period_s = 1.0 / control_rate_hz(load_config(tmp_path / "emulator.toml"))
        try:
            wait_for_phase(proc, out, "take_up_slack")
            pid = emulator_pid(out)
            delay_s = rng.uniform(0.0, window_s)
            time.sleep(delay_s)
            proc.kill()
            proc.wait(10)
        finally:
            if proc.poll() is None:
                proc.kill()
        t0 = time.monotonic()
        while alive(pid) and time.monotonic() - t0 < 10.0:
            time.sleep(0.01)
        emulator_gone_s = time.monotonic() - t0
        rows = (out / "mission.csv").read_text().splitlines()
        size = (out / "mission.csv").stat().st_size
        last_t_s = float(rows[-1].split(",")[0])
        report = out / "emulator.json"
        if not report.exists():  # no account of when the kill came: say so rather than guess
            return {
                "lockstep": lockstep,
                "error": "no emulator.json",
                "kill_after_take_up_slack_s": round(delay_s, 3),
                "emulator_alive_after": alive(pid),
                "files": sorted(p.name for p in out.iterdir()),
            }
        t_emulator_s = json.loads(report.read_text())["t_s"]
        gap_s = t_emulator_s - last_t_s
        # Lockstep: the emulator is one period ahead of the last tick computed.
        lost_rows = max(0, round(gap_s / period_s) - (1 if lockstep else 0))
        per_row = size / max(1, len(rows))
        return {
            "lockstep": lockstep,
            "kill_after_take_up_slack_s": round(delay_s, 3),
            "rows_on_disk": len(rows) - 1,
            "bytes_on_disk": size,
            "last_row_t_s": last_t_s,
            "emulator_t_s_at_kill": t_emulator_s,
            "gap_s": round(gap_s, 4),
            "rows_lost": lost_rows,
            "bytes_lost_est": round(lost_rows * per_row),
            "mission_s_lost": round(lost_rows * period_s, 3),
            "status_json_left": (out / "status.json").exists(),
            "summary_json_present": (out / "summary.json").exists(),
            "emulator_alive_after": alive(pid),
            "emulator_gone_after_s": round(emulator_gone_s, 3),
            "ports_free": all(_free(p) for p in emulator_ports(ports)),
        }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--realtime", action="store_true", help="also one real-time run")
    ap.add_argument("--window", type=float, default=12.0, help="kill within this many s after take-up-slack")
    ap.add_argument("--seed", type=int, default=None)
    args = ap.parse_args()
    rng = random.Random(args.seed)
    runs = [one_run(True, args.window, rng) for _ in range(args.runs)]
    if args.realtime:
        runs.append(one_run(False, args.window * 2, rng))
    for r in runs:
        print(json.dumps(r))
    path = ROOT / "bench/results/crash_loss.json"
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps({"benchmark": "crash_loss", "runs": runs}, indent=2) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
