"""The mission's verdict on the cases of the mission-core issue: in-process, and with --launch also over MAVLink.

    python bench/mission_cases.py [--launch] [--out bench/results/mission_cases.json]
    python bench/mission_cases.py --set control --launch --out bench/results/mission_control.json

Each case is configs/emulator.toml with a few keys changed: the shipped mission, heavy boxes (the GCS
still believes 0.05 kg), a mission timeout, a fast circle and long transfers. For each: the
verdict (completed, cause), the failsafes, the tracking RMS, what the plant says happened to the
box (slips, final height) and the wall time. In-process and over MAVLink should agree.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

CASES = {
    "shipped": {},
    "box 1.5 kg": {"box": {"mass_kg": 1.5}},
    "box 2.0 kg": {"box": {"mass_kg": 2.0}},
    "box 2.5 kg": {"box": {"mass_kg": 2.5}},
    "box 3.0 kg": {"box": {"mass_kg": 3.0}},
    "timeout 30 s": {"mission": {"timeout_s": 30.0}},
    "circle 1.5 rad/s": {"trajectory": {"omega_radps": 1.5}},
    "transfer 8 s": {"mission": {"transfer_s": 8.0}},
    "transfer 10 s": {"mission": {"transfer_s": 10.0}},
}
# Control beyond the paper's circle (the control issue's cases, as whole missions): --set control.
F8_1P5 = {
    "kind": "figure_eight",
    "center_m": [0.0, 2.5],
    "half_width_m": 1.0,
    "half_height_m": 0.5,
    "omega_radps": 1.3416,
}
CONTROL_CASES = {
    "shipped": {},
    "circle 1.5 m/s": {"trajectory": {"omega_radps": 1.5}},
    "figure-eight 1.5 m/s": {"trajectory": F8_1P5},
    "box 0.05 kg": {"box": {"mass_kg": 0.05}},
    "box 1.25 kg": {"box": {"mass_kg": 1.25}},
    "contacts +5/-5 cm, 0.3 kg": {"box": {"mass_kg": 0.3, "p1_B_m": [0.55, -0.70], "p2_B_m": [-0.45, -0.80]}},
    "contacts -5/+5 cm, 0.3 kg, f8": {
        "box": {"mass_kg": 0.3, "p1_B_m": [0.45, -0.85], "p2_B_m": [-0.55, -0.75]},
        "trajectory": F8_1P5,
    },
    "MC_ROLL_P 6.5": {"vehicle": {"mc_roll_p": 6.5}},
}
SETS = {"verdict": CASES, "control": CONTROL_CASES}


def toml_value(v) -> str:
    return json.dumps(v) if not isinstance(v, bool) else str(v).lower()


def write_case(changes: dict, path: Path, port_base: int) -> Path:
    """configs/emulator.toml with ``changes`` merged in and the emulator's ports moved to ``port_base``
    (clear of PX4 SITL's and of a `catenary emulate` on the defaults), as a new TOML file."""
    cfg = tomllib.loads((ROOT / "configs/emulator.toml").read_text())
    for section, keys in changes.items():
        if "kind" in keys:  # another kind of trajectory: its own keys only
            cfg[section] = dict(keys)
        else:
            cfg.setdefault(section, {}).update(keys)
    cfg["emulator"].update(
        api_bind_base=port_base,
        api_send_base=port_base + 10,
        gcs_bind_base=port_base + 20,
        gcs_send_port=port_base + 30,
        mocap_bind_port=port_base + 31,
        mocap_send_port=port_base + 32,
    )
    cfg.setdefault("telemetry", {})["listen"] = [f"tcp/127.0.0.1:{port_base + 40}"]
    lines = []
    for key, value in cfg.items():
        if not isinstance(value, (dict, list)):
            lines.append(f"{key} = {toml_value(value)}")
    for key, value in cfg.items():
        if isinstance(value, dict):
            lines.append(f"\n[{key}]")
            lines += [
                f"{k} = {toml_value(v)}"
                for k, v in value.items()
                if not isinstance(v, list) or not v or not isinstance(v[0], dict)
            ]
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            for item in value:
                lines.append(f"\n[[{key}]]")
                lines += [f"{k} = {toml_value(v)}" for k, v in item.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def run(mode: str, config: Path, out: Path) -> dict:
    args = ["simulate", "--plant", "full", "--mission"] if mode == "in-process" else ["launch", "--lockstep"]
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "gcs.cli", *args, "--config", str(config), "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=900,
    )
    wall = time.perf_counter() - t0
    s = json.loads((out / "summary.json").read_text())
    truth = s["plant"]["truth"] if mode == "in-process" and s.get("plant") else s.get("emulator") or {}
    box_z = truth.get("box_z_m", (truth.get("box") or {}).get("z_m"))
    return {
        "exit": proc.returncode,
        "completed": s["completed"],
        "cause": s["cause"],
        "failsafes": s["failsafes"],
        "tracking_rms_mm": (s["tracking"].get("rms_pos_m") or float("nan")) * 1e3,
        "slips": truth.get("slips"),
        "box_final_z_m": box_z,
        "wall_s": round(wall, 1),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--launch", action="store_true", help="also fly each case over MAVLink against the emulator")
    ap.add_argument("--out", default=str(ROOT / "bench/results/mission_cases.json"))
    ap.add_argument("--port-base", type=int, default=24500, help="the emulator's ports (UDP base .. base + 32)")
    ap.add_argument("--only", help="run only the cases whose name contains this")
    ap.add_argument("--set", choices=sorted(SETS), default="verdict", help="which cases (default: the verdict's)")
    args = ap.parse_args()
    modes = ["in-process"] + (["launch"] if args.launch else [])
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, changes in SETS[args.set].items():
            if args.only and args.only not in name:
                continue
            config = write_case(changes, Path(tmp) / f"{len(results)}.toml", args.port_base)
            results[name] = {}
            for mode in modes:
                r = results[name][mode] = run(mode, config, Path(tmp) / f"{len(results)}-{mode}")
                print(
                    f"{name:<18} {mode:<10} completed={r['completed']!s:<5} slips={r['slips']} "
                    f"rms={r['tracking_rms_mm']:.2f} mm  {r['wall_s']:5.1f} s  cause: {r['cause']}",
                    flush=True,
                )
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
