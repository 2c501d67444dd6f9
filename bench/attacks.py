"""Hostile inputs against a running mission (issue 13), signing off and on: box kept, mission outcome.

Each attack comes from another process on loopback, with MAVLink signing off and on; what happened
to the box (the emulator's truth) and to the mission.

    python bench/attacks.py [--only NAME] [--signing on|off|both] [--realtime] [--out bench/results/attacks.json]

Each case flies `catenary launch` (lockstep; the soak in real time, as is every case with --realtime)
against the emulator on a free port block and, 1 s after the GCS reports the track phase, performs
one attack (bench/attack_kit.py):

- nan_pose: one ATT_POS_MOCAP with NaN fields (the mocap's sysid) to the GCS's mocap port;
- future_stamps: 20 plausible ATT_POS_MOCAP stamped 10000 s to the GCS's mocap port;
- forged_signature: one HEARTBEAT as vehicle 1, signed with a random key at the maximum signing
  timestamp (2**48 - 1), to the GCS's vehicle 1 port (then: does the GCS still hear vehicle 1?);
- rogue_disarm / rogue_attitude / rogue_heartbeat: COMMAND_LONG disarm of vehicle 1 (param1 0, plain
  and with the force magic 21196), 50 SET_ATTITUDE_TARGET at 60 deg tilt, a ground station's
  HEARTBEAT, to the emulator's vehicle ports from another socket;
- hijack_emulator / hijack_gcs: 1-byte datagrams at 500/s to every emulator vehicle port and its
  mocap port (or every GCS port) for 5 s; "diverted" counts the datagrams the victim then sent to
  the attacker's sockets;
- soak: 10 % loss and 20 ms jitter on every vehicle link, both ways (the emulator's
  [[emulator.link_faults]]; the mocap link has no fault keys), real time, no attacker.

Every mission: [mission] timeout_s = 120 (instead of 300: some attacks leave the mission to it); in
lockstep also heartbeat_timeout_s = 3 (the emulator's heartbeats are 1 Hz of sim time, and lockstep
on a loaded machine runs slower than real time: with 1.5 s a clean mission can lose a vehicle).

"box kept" is the emulator's truth: no cable slipped and both still hold the box at the end.
Writes one record per (attack, signing) to --out and prints a table.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.attack_kit import ATTACKS, fly, mission_config, soak_faults  # noqa: E402

# case -> (attacks, real time by default)
CASES: dict[str, tuple[list[str], bool]] = {name: ([name], False) for name in ATTACKS}
CASES["clean"] = ([], False)
CASES["soak"] = ([], True)


def run_case(name: str, signing: bool, realtime: bool, tmp: Path, heartbeat_timeout_s: float | None = None) -> dict:
    attacks, case_realtime = CASES[name]
    hb = "" if heartbeat_timeout_s is None else f"-hb{heartbeat_timeout_s:g}"
    folder = tmp / f"{name}-{'signed' if signing else 'unsigned'}{hb}"
    folder.mkdir()
    lockstep = not (realtime or case_realtime)
    # Lockstep: 3 s heartbeat timeout (bench/attack_kit.py mission_config); real time: the shipped 1.5 s.
    hb_s = heartbeat_timeout_s or (3.0 if lockstep else None)
    cfg, ports = mission_config(
        folder, signing, extra=soak_faults() if name == "soak" else "", heartbeat_timeout_s=hb_s
    )
    outcome = fly(
        cfg,
        ports,
        folder / "run",
        attacks,
        signing=signing,
        lockstep=lockstep,
        progress=lambda text: print(text, flush=True),
    )
    rec = {
        "attack": name,
        "signing": signing,
        "lockstep": lockstep,
        "heartbeat_timeout_s": hb_s or 1.5,
        **outcome.record(),
    }
    if outcome.summary is None:
        rec["stderr_tail"] = outcome.stderr_tail[-600:]
    return rec


def table(records: list[dict]) -> str:
    head = (
        f"{'attack':<17} {'signing':<7} {'mode':<8} {'box kept':<8} {'completed':<9} {'rms mm':>7} {'max mm':>7}  cause"
    )
    lines = [head, "-" * len(head)]
    for r in records:
        lines.append(
            f"{r['attack']:<17} {'on' if r['signing'] else 'off':<7} {'lockstep' if r['lockstep'] else 'realtime':<8} "
            f"{r['box_kept']!s:<8} {r['completed']!s:<9} {r['tracking_rms_mm'] or float('nan'):7.2f} "
            f"{r['tracking_max_mm'] or float('nan'):7.2f}  {r['cause'] or ''}"
        )
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", help="run only the cases whose name contains this (" + ", ".join(CASES) + ")")
    ap.add_argument("--signing", choices=["on", "off", "both"], default="both")
    ap.add_argument("--realtime", action="store_true", help="fly every case in real time (default: lockstep)")
    ap.add_argument("--out", default=str(ROOT / "bench/results/attacks.json"))
    ap.add_argument(
        "--heartbeat-timeout",
        type=float,
        help="[mission] heartbeat_timeout_s for every case (default: 3 in lockstep, the shipped 1.5 in real time)",
    )
    ap.add_argument("--runs", help="keep each case's run folder under this directory (default: a temporary one)")
    args = ap.parse_args()
    names = [n for n in CASES if not args.only or args.only in n]
    if not names:
        ap.error(f"--only {args.only!r} matches none of: {', '.join(CASES)}")
    signings = {"on": [True], "off": [False], "both": [False, True]}[args.signing]
    records = []
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="attacks-") as tmp:
        if args.runs:
            tmp = args.runs
            Path(tmp).mkdir(parents=True, exist_ok=True)
        for name in names:
            for signing in signings:
                print(f"[{time.monotonic() - t0:6.0f} s] {name}, signing {'on' if signing else 'off'} ...", flush=True)
                r = run_case(name, signing, args.realtime, Path(tmp), args.heartbeat_timeout)
                records.append(r)
                print(
                    f"  box kept {r['box_kept']}, completed {r['completed']}, rms {r['tracking_rms_mm']} mm, "
                    f"cause: {r['cause']}; attack saw: {json.dumps(r['attacks'])}",
                    flush=True,
                )
    print(table(records))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    # A partial run (--only, --signing) replaces its own cases and keeps the others.
    kept = json.loads(out.read_text())["cases"] if out.exists() else []

    def key(r):
        return r["attack"], r["signing"], r["lockstep"], r.get("heartbeat_timeout_s")

    done = {key(r) for r in records}
    merged = [r for r in kept if key(r) not in done] + records
    out.write_text(json.dumps({"generated_unix_s": round(time.time()), "cases": merged}, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
