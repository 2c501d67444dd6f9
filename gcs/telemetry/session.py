"""From the [telemetry] section to a Zenoh session config, for each role.

- ``gcs``: as configured. The default is a peer listening on tcp/127.0.0.1:7447, so one machine
  needs nothing else; with ``mode = "client"`` it joins a zenohd router (``connect``).
- ``monitor``: a client of the GCS (its listen endpoints, or the router). It declares nothing that
  could reach the mission.
- ``truth``: the emulator's ground truth; a peer without listen endpoints that keeps retrying the
  same endpoints in the background, so it may start before the GCS.

``zenoh_config_file`` (TLS certificates, access control, ...) is read first and ``zenoh`` keys are
set after it, for every role; the role then fixes mode and endpoints.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import time
from pathlib import Path

from gcs.config import TelemetryConfig

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
ZENOH_NICE = 10  # the GCS's Zenoh threads below its control loop (and the emulator) for the CPU


def threads() -> set[int]:
    """This process's thread ids (Linux; empty elsewhere)."""
    try:
        return {int(t) for t in os.listdir("/proc/self/task")}
    except OSError:
        return set()


@contextlib.contextmanager
def new_threads_niced(nice: int = ZENOH_NICE):
    """Lower the CPU priority of the threads started inside the block (Zenoh's runtime, which
    routes whatever arrives: a flood from another process). Threads they start inherit it. Those
    threads run Rust only (the GCS gives Zenoh no Python callback), so none holds the GIL while
    it waits for the CPU; Python threads are never niced (the loop would wait on them)."""
    before = threads()
    try:
        yield
    finally:
        for tid in threads() - before:
            with contextlib.suppress(OSError):  # gone already, or not allowed: keep the default
                os.setpriority(os.PRIO_PROCESS, tid, max(os.getpriority(os.PRIO_PROCESS, tid), nice))


def default_mission_id(config_path: str | Path) -> str:
    """<config stem>-<MMDD-HHMMSS>: stable for one config, distinct per run, safe in a key expression."""
    stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", Path(config_path).stem) or "mission"
    return f"{stem}-{time.strftime('%m%d-%H%M%S')}"


def reader_endpoints(t: TelemetryConfig) -> list[str]:
    """Where a reader (monitor, truth) reaches the GCS."""
    return list(t.connect) if t.mode == "client" else list(t.listen) + list(t.connect)


def zenoh_config(t: TelemetryConfig, role: str, connect: list[str] | None = None):
    """The zenoh.Config for ``role`` ('gcs', 'monitor', 'truth'); ``connect`` overrides the endpoints."""
    import zenoh

    c = zenoh.Config.from_file(t.zenoh_config_file) if t.zenoh_config_file else zenoh.Config()
    for key, value in t.zenoh.items():
        c.insert_json5(key, json.dumps(value))
    if role == "gcs":
        mode, listen, endpoints = t.mode, list(t.listen) if t.mode == "peer" else [], list(t.connect)
    elif role in ("monitor", "truth"):
        mode, listen, endpoints = ("client" if role == "monitor" else "peer"), [], connect or reader_endpoints(t)
    else:
        raise ValueError(f"unknown role {role!r}")
    c.insert_json5("mode", json.dumps(mode))
    c.insert_json5("listen/endpoints", json.dumps(listen))
    c.insert_json5("connect/endpoints", json.dumps(endpoints))
    c.insert_json5("scouting/multicast/enabled", json.dumps(t.multicast_scouting))
    if role == "truth":
        c.insert_json5("connect/exit_on_failure", "false")  # the GCS may not be up yet: retry in the background
    return c
