"""Telemetry benchmarks: encoding, cost of publishing per control tick, and latency from the GCS's
control loop to a subscriber in another process, over Zenoh on loopback TCP.

    python bench/bench_telemetry.py      # -> bench/results/telemetry.json

- encode: building and encoding every key's payload from a representative tick (microseconds, bytes);
- per tick: a 100 Hz asyncio loop calls ``TelemetryPublisher.on_tick`` as the runtime does, with the
  default rates and with every key at 100 Hz, without and with a subscriber process; reported: the
  wall time of ``on_tick`` on the loop (GIL waits included), the publisher thread's CPU per tick,
  and the whole process's CPU per tick above an idle loop (Zenoh's own threads included);
- latency: ``wall_s`` stamped in ``on_tick`` to the subscriber's Zenoh callback, for box/state, with the
  subscriber taking every key (as a monitor does).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from gcs.telemetry import schema  # noqa: E402
from gcs.telemetry.encoding import encode  # noqa: E402
from gcs.telemetry.publisher import TelemetryPublisher, percentiles  # noqa: E402
from tests.integration.emulator_fixtures import free_tcp_port  # noqa: E402
from tests.telemetry_fixtures import BOUNDS, loopback_telemetry, sample_info, sample_record  # noqa: E402

FAST = {g: 100.0 for g in schema.GROUPS}


def bench_encoding(n: int = 2000) -> dict:
    """Building the payload bodies of every key from a tick, and encoding them (JSON)."""
    r = sample_record()
    docs = [
        {"schema": 1, "seq": 1, "t_s": r.t_s, "wall_s": time.time(), **body}
        for g in schema.GROUPS
        for _, body in schema.bodies(r, g, "adaptive", BOUNDS, 1.5)
    ]
    t0 = time.perf_counter()
    for _ in range(n):
        for g in schema.GROUPS:
            schema.bodies(r, g, "adaptive", BOUNDS, 1.5)
    build = (time.perf_counter() - t0) / n * 1e6
    t0 = time.perf_counter()
    for _ in range(n):
        for d in docs:
            encode(d)
    enc = (time.perf_counter() - t0) / n * 1e6
    return {
        "payloads_all_keys": len(docs),
        "bytes_all_keys": sum(len(encode(d)) for d in docs),
        "build_us_all_keys": round(build, 1),
        "encode_us_all_keys": round(enc, 1),
    }


def subscriber(endpoint: str, key: str, seconds: float, out: str) -> None:
    """Child process, subscribed to every key like a monitor: receive time minus the GCS's wall_s
    for every sample of ``key``."""
    import zenoh

    from gcs.config import TelemetryConfig
    from gcs.telemetry.encoding import decode
    from gcs.telemetry.session import zenoh_config

    lat = []

    def on_sample(s):  # no Zenoh call, no blocking: stamp and keep
        lat.append((time.time(), str(s.key_expr), s.payload.to_bytes()))

    with zenoh.open(zenoh_config(TelemetryConfig(), "monitor", [endpoint])) as session:
        sub = session.declare_subscriber(key.rsplit("/", 2)[0] + "/**", on_sample)
        print("ready", flush=True)
        time.sleep(seconds)
        sub.undeclare()
    ms = [(rx - decode(data)["wall_s"]) * 1e3 for rx, k, data in lat if k == key]
    Path(out).write_text(json.dumps(ms))


async def _loop(pub: TelemetryPublisher | None, seconds: float, period_s: float = 0.01) -> dict:
    """A 100 Hz loop on absolute deadlines calling on_tick with a fresh record each tick."""
    loop = asyncio.get_running_loop()
    records = [sample_record(12.5 + 0.01 * k) for k in range(100)]
    cpu0, t_next, k = time.process_time(), loop.time(), 0
    end = t_next + seconds
    while t_next < end:
        t_next += period_s
        await asyncio.sleep(max(0.0, t_next - loop.time()))
        if pub is not None:
            pub.on_tick(records[k % 100])
        k += 1
    await asyncio.sleep(0.2)  # let the publisher thread finish
    return {"ticks": k, "process_cpu_us_per_tick": (time.process_time() - cpu0) / k * 1e6}


def spawn_subscriber(endpoint: str, key: str, seconds: float, out: Path) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, __file__, "--subscriber", endpoint, key, str(seconds), str(out)],
        stdout=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    assert proc.stdout.readline().strip() == "ready"
    time.sleep(0.5)  # the subscription reaches the publisher
    return proc


def bench_tick(rates: dict | None, with_subscriber: bool, seconds: float, tmp: Path) -> dict:
    port = free_tcp_port()
    tcfg = loopback_telemetry(port, **({"rates_hz": rates} if rates else {}))
    idle = asyncio.run(_loop(None, 2.0))
    with TelemetryPublisher(tcfg, sample_info("bench")) as pub:
        proc = None
        if with_subscriber:
            proc = spawn_subscriber(
                f"tcp/127.0.0.1:{port}", "catenary/bench/box/state", seconds + 1.0, tmp / "lat.json"
            )
        res = asyncio.run(_loop(pub, seconds))
        s = pub.summary()["telemetry"]
        if proc is not None:
            proc.wait(30)
    out = {
        "ticks": s["ticks"],
        "samples_per_tick": round(s["samples"] / s["ticks"], 2),
        "bytes_per_tick": round(s["bytes"] / s["ticks"], 1),
        "on_tick_us": s["on_tick_us"],
        "publish_thread_cpu_us_per_tick": s["publish_thread_us_per_tick"],
        "process_cpu_us_per_tick_above_idle": round(
            res["process_cpu_us_per_tick"] - idle["process_cpu_us_per_tick"], 1
        ),
        "tick_interval_ms": s["tick_interval_ms"],
        "queue_dropped": s["queue_dropped"],
    }
    if with_subscriber:
        ms = json.loads((tmp / "lat.json").read_text())
        out["latency_ms"] = percentiles(ms)
        out["latency_ms"]["p90"] = round(float(np.percentile(ms, 90)), 4)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=10.0, help="length of each 100 Hz run")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--subscriber", nargs=4, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.subscriber:
        endpoint, key, seconds, out = args.subscriber
        subscriber(endpoint, key, float(seconds), out)
        return
    import tempfile

    results = {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "encoding": bench_encoding(),
        "runs": [],
    }
    print(json.dumps(results["encoding"], indent=1))
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.repeat):
            for name, rates, sub in (
                ("default rates, no subscriber", None, False),
                ("default rates, subscriber", None, True),
                ("every key at 100 Hz, no subscriber", FAST, False),
                ("every key at 100 Hz, subscriber", FAST, True),
            ):
                r = bench_tick(rates, sub, args.seconds, Path(tmp))
                r["name"], r["repeat"] = name, rep
                results["runs"].append(r)
                lat = r.get("latency_ms", {})
                print(
                    f"{name:<40} on_tick p50 {r['on_tick_us']['p50']:6.1f} p99 {r['on_tick_us']['p99']:7.1f} us; "
                    f"thread {r['publish_thread_cpu_us_per_tick']:6.1f} us/tick; "
                    f"process +{r['process_cpu_us_per_tick_above_idle']:6.1f} us/tick; "
                    f"{r['bytes_per_tick']:7.0f} B/tick"
                    + (f"; latency p50 {lat['p50']:.2f} p99 {lat['p99']:.2f} ms" if lat else ""),
                    flush=True,
                )
    out = ROOT / "bench/results/telemetry.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
