"""Real-time missions under a Zenoh flood from another process: what the control loop and the box pay.

    python bench/bench_query_flood.py --publisher --repeats 2 --rogue-nice 0 --rogue-nice 19
                                                           # -> bench/results/query_flood.json

Each run is `catenary launch` (real time, the emulator on a free block of ports, telemetry on a free
TCP port) with `catenary monitor --record` watching, and one of:

- ``none``: nothing else (the reference);
- ``queries``: a rogue Zenoh client querying `catenary/<id>/status` as fast as it can for
  ``--flood-s`` seconds from the moment the GCS's token appears;
- ``samples``: a rogue client putting fake samples on the mission's keys as fast as it can: fake
  `events` failsafes (with a foreign mission id, with the mission's id and repeated seqs), box
  states with seqs going backwards, and payloads with NaN.

With ``--publisher``, first the same floods against the publisher alone in this process (no
mission: a 100 Hz loop calling ``on_tick`` with absolute deadlines, as the runtime does), where
the machine's noise is smaller: the loop's lateness and overruns (> 5 ms late), this process's CPU
time, the publisher's counts.

Recorded per run: the loop (summary.json `loop`: overruns, lateness), whether the mission completed
and the emulator's account of the box, the status queries sent and answered (the rogue's count) and
answered or refused (the GCS's count), and for ``samples`` how many fake alerts the monitor took as
the mission's (should be 0) and how many samples it flagged suspect. Cases are interleaved, each
``--repeats`` times, since a shared machine's load drifts; the load average is recorded per run.
The rogue runs on the mission's own machine and, as fast as it goes, takes a whole core of it:
with ``--rogue-nice 19`` it only takes what the mission leaves idle, which is how a rogue on
another machine (whose CPU is not the mission's) looks from here.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tests.integration.emulator_fixtures import emulator_config  # noqa: E402

CLI = [sys.executable, "-m", "gcs.cli"]
CASES = ("none", "queries", "samples")
FAKE = "FAKE"  # in the text of every fake event, to find any the monitor took as the mission's


# -- the rogue (run as a child: --rogue KIND) ---------------------------------------------------------
def _session(endpoint: str, limit_s: float = 120.0):
    """A client of the GCS, retried until the GCS listens (the rogue starts before the mission)."""
    import zenoh

    end = time.monotonic() + limit_s
    while True:
        c = zenoh.Config()
        for key, value in (
            ("mode", "client"),
            ("connect/endpoints", [endpoint]),
            ("scouting/multicast/enabled", False),
        ):
            c.insert_json5(key, json.dumps(value))
        try:
            return zenoh, zenoh.open(c)
        except zenoh.ZError:
            if time.monotonic() > end:
                raise
            time.sleep(0.2)


def _wait_for_gcs(session, mission: str, limit_s: float = 120.0) -> bool:
    end = time.monotonic() + limit_s
    while time.monotonic() < end:
        if any(r.ok is not None for r in session.liveliness().get(f"catenary/{mission}/alive/gcs", timeout=0.5)):
            return True
        time.sleep(0.2)
    return False


def rogue(kind: str, endpoint: str, mission: str, seconds: float) -> dict:
    """Flood for ``seconds`` once the mission is up; returns the counts (as JSON on stdout)."""
    zenoh, session = _session(endpoint)
    counts = {"kind": kind, "sent": 0, "replies": 0, "started": False, "flood_s": 0.0}
    with session:
        if not _wait_for_gcs(session, mission):
            return counts
        counts["started"] = True
        prefix = f"catenary/{mission}"
        t0 = time.monotonic()
        if kind == "queries":

            def on_reply(reply):
                if reply.ok is not None:
                    counts["replies"] += 1

            while time.monotonic() - t0 < seconds:
                for _ in range(100):
                    session.get(f"{prefix}/status", on_reply, timeout=1.0)
                counts["sent"] += 100
            time.sleep(1.2)  # the last replies
        else:
            pubs = {k: session.declare_publisher(f"{prefix}/{k}") for k in ("events", "box/state", "tensions")}
            fakes = _fake_samples(mission)
            i = 0
            while time.monotonic() - t0 < seconds:
                key, data = fakes[i % len(fakes)]
                pubs[key].put(data)
                i += 1
            counts["sent"] = i
        counts["flood_s"] = round(time.monotonic() - t0, 2)
    return counts


def _fake_samples(mission: str) -> list[tuple[str, bytes]]:
    now = time.time()
    env = {"schema": 1, "t_s": 10.0, "wall_s": now}
    fail = {"kind": "failsafe", "text": f"{FAKE}: vehicle 1 battery critical", "vehicle": 1}
    box = {
        "t_mission_s": 5.0,
        "phase": "failsafe",
        "p_W_m": [0.0, 0.1],
        "theta_rad": 1.0,
        "v_W_mps": [0.0, -3.0],
        "omega_radps": 0.0,
        "pos_err_m": 2.0,
        "theta_err_rad": 1.0,
        "out_of_plane_m": 0.0,
    }
    docs = [
        ("events", {**env, "seq": 1, "mission_id": "rogue-mission", **fail}),  # foreign mission id
        ("events", {**env, "seq": 1, "mission_id": mission, **fail}),  # a repeat (the real stream is past 1)
        ("box/state", {**env, "seq": 1, "mission_id": mission, **box}),  # backwards
        ("box/state", {**env, "seq": 10**9, "mission_id": mission, **box}),  # a wild jump
    ]
    out = [(k, json.dumps(d).encode()) for k, d in docs]
    out.append(("tensions", b'{"schema": 1, "seq": 2, "t_s": NaN, "wall_s": 1e999}'))  # not JSON as sent
    return out


# -- one mission -------------------------------------------------------------------------------------
def run_case(case: str, flood_s: float, workdir: Path, rogue_nice: int = 0) -> dict:
    cfg, ports = emulator_config(workdir)
    endpoint, mission = ports["zenoh"], f"flood-{case}"
    rec = workdir / "monitor.jsonl"
    load_before = os.getloadavg()
    popen = dict(cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    monitor = subprocess.Popen(
        [*CLI, "monitor", "--connect", endpoint, "--mission", mission, "--record", str(rec)], **popen
    )
    flood = None
    if case != "none":
        cmd = [sys.executable, __file__, "--rogue", case, "--connect", endpoint, "--mission", mission]
        nice = ["nice", "-n", str(rogue_nice)] if rogue_nice else []
        flood = subprocess.Popen([*nice, *cmd, "--flood-s", str(flood_s)], **popen)
    t0 = time.monotonic()
    launch = subprocess.run(
        [*CLI, "launch", "--config", str(cfg), "--out", str(workdir / "run"), "--mission-id", mission],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    wall = time.monotonic() - t0
    rogue_counts = None
    if flood is not None:
        out, err = flood.communicate(timeout=flood_s + 180)
        rogue_counts = json.loads(out.strip().splitlines()[-1]) if out.strip() else {"error": err[-300:]}
    monitor.terminate()
    monitor.communicate(timeout=20)
    s = json.loads((workdir / "run/summary.json").read_text())
    t = s.get("telemetry", {})
    emu = s.get("emulator") or {}
    return {
        "case": case,
        "rogue_nice": rogue_nice if case != "none" else None,
        "exit": launch.returncode,
        "completed": s["completed"],
        "cause": s.get("cause"),
        "failsafes": s.get("failsafes"),
        "loop": s.get("loop"),
        "tick_interval_ms": t.get("tick_interval_ms"),
        "status_queries_gcs": t.get("status_queries"),
        "rogue": rogue_counts,
        "monitor": _monitor_counts(rec),
        "emulator": {k: emu.get(k) for k in ("box_z_m", "box", "slips", "completed", "dropped", "events") if k in emu},
        "tracking_rms_mm": None if not s.get("tracking") else _mm(s["tracking"].get("rms_pos_m")),
        "wall_s": round(wall, 1),
        "loadavg_before": [round(x, 2) for x in load_before],
        "loadavg_after": [round(x, 2) for x in os.getloadavg()],
    }


def _mm(x):
    return None if x is None else round(x * 1e3, 2)


def _monitor_counts(rec: Path) -> dict:
    """From the monitor's record: samples taken, suspect ones, and fake alerts taken as the mission's."""
    out = {"samples": 0, "suspect": 0, "fake_alerts_taken": 0, "undecodable": 0, "by_check": {}}
    if not rec.exists():
        return out
    for line in rec.read_text().splitlines():
        d = json.loads(line)
        if "undecodable" in d:
            out["undecodable"] += 1
            continue
        if "payload" not in d:
            continue
        out["samples"] += 1
        check = d.get("suspect")
        if check:
            out["suspect"] += 1
            out["by_check"][check] = out["by_check"].get(check, 0) + 1
        elif FAKE in str(d["payload"].get("text", "")):
            out["fake_alerts_taken"] += 1
    return out


# -- the publisher alone -------------------------------------------------------------------------------
def run_publisher(case: str, seconds: float) -> dict:
    import resource

    import numpy as np

    from gcs.telemetry.publisher import TelemetryPublisher
    from tests.integration.emulator_fixtures import free_tcp_port
    from tests.telemetry_fixtures import loopback_telemetry, sample_info, sample_record

    port = free_tcp_port()
    mission = f"pub-{case}"
    with TelemetryPublisher(loopback_telemetry(port), sample_info(mission)) as pub:
        flood = None
        if case != "none":
            cmd = [sys.executable, __file__, "--rogue", case, "--connect", f"tcp/127.0.0.1:{port}"]
            flood = subprocess.Popen(
                [*cmd, "--mission", mission, "--flood-s", str(seconds + 2.0)], stdout=subprocess.PIPE, text=True
            )
        time.sleep(2.0)  # the rogue is flooding
        r0, load = resource.getrusage(resource.RUSAGE_SELF), os.getloadavg()
        late, ticks = [], 0
        t0 = next_t = time.monotonic()
        record = sample_record()
        while next_t - t0 < seconds:
            pub.on_tick(record)
            ticks += 1
            next_t += 0.01
            wait = next_t - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            late.append(max(0.0, -wait))
        r1 = resource.getrusage(resource.RUSAGE_SELF)
        counts = json.loads(flood.communicate(timeout=60)[0].strip().splitlines()[-1]) if flood else None
        t = pub.summary()["telemetry"]
    lat = np.asarray(late) * 1e3
    return {
        "case": case,
        "ticks": ticks,
        "overruns_5ms": int((lat > 5.0).sum()),
        "lateness_ms": {
            "p50": round(float(np.percentile(lat, 50)), 3),
            "p99": round(float(np.percentile(lat, 99)), 3),
            "max": round(float(lat.max()), 3),
        },
        "process_cpu_s": round(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime, 3),
        "loop_s": seconds,
        "status_queries_gcs": t.get("status_queries"),
        "queue_dropped": t["queue_dropped"],
        "rogue": counts,
        "loadavg_before": [round(x, 2) for x in load],
    }


def _ratio(runs: list[dict], case: str, nice: int | None) -> dict:
    mine = [r for r in runs if r["case"] == case and r["rogue_nice"] == nice]
    base = [r for r in runs if r["case"] == "none"]

    def mean(rs, f):
        v = [f(r) for r in rs if f(r) is not None]
        return sum(v) / len(v) if v else None

    def p99(r):
        return (r["loop"] or {}).get("lateness_ms", {}).get("p99")

    def ovr(r):
        return (r["loop"] or {}).get("overruns")

    out = {
        "runs": len(mine),
        "completed": sum(bool(r["completed"]) for r in mine),
        "overruns": [ovr(r) for r in mine],
        "lateness_p99_ms": [p99(r) for r in mine],
    }
    m, b = mean(mine, p99), mean(base, p99)
    out["lateness_p99_vs_none"] = round(m / b, 2) if m is not None and b else None
    return out


def _revision() -> str | None:
    proc = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    return proc.stdout.strip() or None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--flood-s", type=float, default=20.0)
    ap.add_argument("--publisher", action="store_true", help="first the floods against the publisher alone")
    ap.add_argument("--publisher-only", action="store_true", help="only those (no missions)")
    ap.add_argument("--only", choices=CASES, action="append", help="run only these cases (repeatable)")
    ap.add_argument(
        "--rogue-nice",
        type=int,
        action="append",
        help="the rogue's nice value (repeatable: each is a variant; 19 approximates a rogue on another "
        "machine, whose CPU is not the mission's; default 0)",
    )
    ap.add_argument("--out", default=str(ROOT / "bench/results/query_flood.json"))
    ap.add_argument(
        "--before",
        metavar="FILE",
        help="a result of this bench run on earlier code, kept under 'before' for comparison",
    )
    ap.add_argument("--rogue", choices=("queries", "samples"), help=argparse.SUPPRESS)
    ap.add_argument("--connect", help=argparse.SUPPRESS)
    ap.add_argument("--mission", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.rogue:
        print(json.dumps(rogue(args.rogue, args.connect, args.mission, args.flood_s)), flush=True)
        return 0
    cases = args.only or list(CASES)
    publisher = []
    if args.publisher or args.publisher_only:
        for k in range(args.repeats):
            for case in cases:
                r = run_publisher(case, 10.0)
                publisher.append(r)
                print(
                    f"publisher {case:8} #{k + 1}: overruns {r['overruns_5ms']}/{r['ticks']}, "
                    f"lateness {r['lateness_ms']}"
                    f" ms, cpu {r['process_cpu_s']} s, queries {r['status_queries_gcs']}, rogue {r['rogue']}, "
                    f"load {r['loadavg_before']}",
                    flush=True,
                )
    runs = []
    nices = args.rogue_nice or [0]
    variants = [(c, n) for c in cases for n in ([None] if c == "none" else nices)]
    for k in range(0 if args.publisher_only else args.repeats):
        for case, nice in variants:
            with tempfile.TemporaryDirectory(prefix=f"flood-{case}-") as tmp:
                r = run_case(case, args.flood_s, Path(tmp), nice or 0)
            runs.append(r)
            loop = r["loop"] or {}
            print(
                f"{case:8} nice {nice} #{k + 1}: completed {r['completed']}, "
                f"overruns {loop.get('overruns')}/{loop.get('ticks')}, "
                f"lateness p99 {(loop.get('lateness_ms') or {}).get('p99')} ms, queries {r['status_queries_gcs']}, "
                f"rogue {r['rogue']}, monitor {r['monitor']}, load {r['loadavg_before']}",
                flush=True,
            )
    result = {
        "bench": "query_flood",
        "date_unix_s": time.time(),
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "python": platform.python_version()},
        "flood_s": args.flood_s,
        "code": _revision(),
        "publisher_alone": publisher,
        "summary": {f"{c} (rogue nice {n})" if n is not None else c: _ratio(runs, c, n) for c, n in variants}
        if runs
        else None,
        "runs": runs,
    }
    if args.before:
        result["before"] = json.loads(Path(args.before).read_text())
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"-> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
