"""What mission.mcap costs: the writer thread's time per control tick and the file's size.

    python bench/bench_mcap.py      # -> bench/results/mcap.json

The default mission of configs/emulator.toml (short phases, 50 Hz, tests/unit/test_mission_step.py)
flown in-process on the kinematic world; its tick records and events are handed to McapRunLog with
its thread held asleep, then ``close`` converts and writes them all: the time per tick is the
thread's work (documents of every key, the scene, foxglove-sdk's MCAP writer with zstd) that a live
run spreads over the mission on a thread beside the control loop.
"""

from __future__ import annotations

import json
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from gcs.report.mcap_log import McapRunLog  # noqa: E402
from tests.unit.test_mission_step import config  # noqa: E402
from tests.unit.test_run_folder import fly  # noqa: E402

REPEATS = 3


def one_run() -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        log = McapRunLog(folder, config(), flush_s=1e6)  # asleep until close
        rows = fly(log)
        t0 = time.perf_counter()
        log.close()
        close_s = time.perf_counter() - t0
        size = (folder / "mission.mcap").stat().st_size
    mission_s = rows[-1][0] - rows[0][0]
    return {
        "ticks": len(rows),
        "mission_s": round(mission_s, 2),
        "per_tick_us": round(close_s / len(rows) * 1e6, 1),
        "bytes": size,
        "bytes_per_tick": round(size / len(rows), 1),
    }


def main() -> int:
    runs = [one_run() for _ in range(REPEATS)]
    best = min(runs, key=lambda r: r["per_tick_us"])
    out = {"machine": platform.platform(), "python": platform.python_version(), "runs": runs, "best": best}
    path = ROOT / "bench/results/mcap.json"
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(
        f"mission.mcap: {best['per_tick_us']:.0f} us of the writer thread per tick (best of {REPEATS}), "
        f"{best['bytes_per_tick']:.0f} B per tick ({best['ticks']} ticks) -> {path}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
