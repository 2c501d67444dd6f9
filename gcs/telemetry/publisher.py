"""The GCS's telemetry publisher: an Observer of the runtime that publishes over Zenoh.

On the control loop ``on_tick`` only decides which rate groups are due (wall-clock rates from
config) and hands the immutable TickRecord to a bounded queue: a few microseconds, never I/O. One
thread encodes and puts; every publisher uses CongestionControl.DROP, so a slow or stalled
subscriber costs samples, never time. The same thread keeps the liveliness tokens and, four times
a second, encodes the status document; a thread of its own answers the status queryable from that
copy at a bounded rate (queries.py), so a flood of queries costs dropped queries, not loop time.
Nothing here subscribes: no Zenoh input reaches the mission.

The observer also measures what it sees of the loop: the wall time between consecutive ticks and
its own cost per tick, reported by ``summary()`` (summary.json, "telemetry").
"""

from __future__ import annotations

import collections
import hashlib
import logging
import queue
import threading
import time
from dataclasses import dataclass

import numpy as np

from gcs.config import ExperimentConfig, TelemetryConfig
from gcs.core.records import MissionEvent, TickRecord
from gcs.telemetry import schema
from gcs.telemetry.encoding import MIME, encode
from gcs.telemetry.handoff import Handoff
from gcs.telemetry.queries import RING, StatusServer
from gcs.telemetry.session import new_threads_niced, zenoh_config
from vehicle_bridge.link import status_age_s

log = logging.getLogger("catenary.telemetry")

_STOP = object()
RECENT_EVENTS = 20
SPORADIC = {"events", "mission/phase"}  # rare and small: put even before anyone listens
STATUS_REFRESH_S = 0.25  # the status reply is at most this old (plus the thread's 50 ms wait)


class TelemetryUnavailable(RuntimeError):
    """The Zenoh session could not be opened (e.g. the listen port is taken)."""


@dataclass(frozen=True)
class MissionInfo:
    """What does not change during a mission: its id, the law, the estimate bounds, the config."""

    mission_id: str
    law: str
    bounds: dict | None  # the adaptive law's projection bounds (gcs.telemetry.schema.estimates)
    heartbeat_timeout_s: float
    config: dict  # {"path", "title", "digest"}: sha256 of the validated config


def mission_info(cfg: ExperimentConfig, config_path, mission_id: str) -> MissionInfo:
    law = cfg.runs[0].law
    a, model = cfg.adaptive, cfg.model
    bounds: dict | None = None
    if law == "adaptive" and a.contacts == "symmetric":
        bounds = {
            "mass_kg": list(a.mass_bounds_kg),
            "beta1_kgm": list(a.beta1_bounds_kgm),
            "beta2": list(a.beta2_bounds),
        }
    elif law == "adaptive":
        h = a.contact_bounds_m
        box = lambda p: [[p[0] - h, p[0] + h], [p[1] - h, p[1] + h]]  # noqa: E731 (gcs.build.contact_bounds_of)
        bounds = {
            "mass_kg": list(a.mass_bounds_kg),
            "inertia_kgm2": list(a.inertia_bounds_kgm2),
            "p1_B_m": box(model.p1_B_m),
            "p2_B_m": box(model.p2_B_m),
        }
    digest = "sha256:" + hashlib.sha256(cfg.model_dump_json().encode()).hexdigest()
    return MissionInfo(
        mission_id,
        law,
        bounds,
        cfg.mission.heartbeat_timeout_s,
        # cone_margin_deg: the failsafe's own threshold, which the monitor's cone alarm uses.
        {
            "path": str(config_path),
            "title": cfg.title,
            "digest": digest,
            "cone_margin_deg": cfg.mission.cone_margin_deg,
        },
    )


def percentiles(values, scale: float = 1.0) -> dict:
    """mean, p50, p99 and max of ``values`` times ``scale`` (empty: all None)."""
    if len(values) == 0:
        return {"n": 0, "mean": None, "p50": None, "p99": None, "max": None}
    a = np.asarray(values, dtype=float) * scale
    return {
        "n": int(a.size),
        "mean": round(float(a.mean()), 4),
        "p50": round(float(np.percentile(a, 50)), 4),
        "p99": round(float(np.percentile(a, 99)), 4),
        "max": round(float(a.max()), 4),
    }


def _matching(publisher) -> bool:
    """Whether a subscriber matches (zenoh-python 1.x returns a MatchingStatus, older stubs say bool)."""
    status = publisher.matching_status
    return bool(getattr(status, "matching", status))


class TelemetryPublisher:
    """Publishes one mission under catenary/<mission_id>/; use as a context manager around the flight."""

    def __init__(self, tcfg: TelemetryConfig, info: MissionInfo):
        self.tcfg, self.info = tcfg, info
        self.prefix = schema.prefix(info.mission_id)
        rates = tcfg.rates_hz.model_dump()
        self._period = {g: 1.0 / rates[g] for g in schema.GROUPS if rates[g] > 0}
        self._next = {g: 0.0 for g in self._period}
        self.keys = sorted(k for g in self._period for k in schema.GROUPS[g])
        self._q = Handoff(tcfg.queue_size)
        # Loop side (written on the control loop only).
        self.ticks = 0
        self._last_tick: float | None = None
        self._intervals: list[float] = []
        self._costs: list[float] = []
        # Publisher-thread side.
        self.samples = self.bytes = self.errors = 0
        self.thread_s = 0.0
        self._seq: dict[str, int] = {}
        self._pubs: dict = {}
        self._link_tokens: dict[int, object] = {}
        self._phase, self._t_mission = "connect", None
        self._recent: collections.deque = collections.deque(maxlen=RECENT_EVENTS)
        self._links: dict[int, dict] = {}  # latest link/<n>/health body per vehicle
        self.session = self._thread = self._status = self._token = None
        self._status_at = -1e9
        self.started_unix_s = time.time()

    # -- lifetime ---------------------------------------------------------------------------------
    def open(self) -> TelemetryPublisher:
        import zenoh

        try:
            with new_threads_niced():
                self.session = zenoh.open(zenoh_config(self.tcfg, "gcs"))
        except zenoh.ZError as exc:
            raise TelemetryUnavailable(str(exc).split(" at ")[0]) from None
        self._zenoh, self._encoding = zenoh, zenoh.Encoding(MIME)
        key = f"{self.prefix}/status"
        queryable = self.session.declare_queryable(key, zenoh.handlers.RingChannel(RING))
        self._status = StatusServer(queryable, key, self._encoding)
        for key in self.keys + ["events", "mission/phase"]:
            self._pubs[key] = self.session.declare_publisher(
                f"{self.prefix}/{key}",
                encoding=self._encoding,
                congestion_control=zenoh.CongestionControl.DROP,
                priority=zenoh.Priority.INTERACTIVE_HIGH if key == "events" else zenoh.Priority.DATA,
            )
        # The first event, in every status from the first one on: a monitor anchors the events'
        # seq on it, so a forger racing the GCS to seq 1 is caught (docs: What the monitor trusts).
        now = time.time()
        self._recent.append(self._put("events", schema.event(MissionEvent(0.0, "info", "telemetry up")), 0.0, now))
        self._refresh_status(force=True)
        self._status.start()
        self._token = self.session.liveliness().declare_token(f"{self.prefix}/alive/gcs")
        self._thread = threading.Thread(target=self._run, name="telemetry", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        if self.session is None:
            return
        self._q.put(_STOP)
        self._thread.join(5.0)
        self._status.close()
        for token in self._link_tokens.values():
            token.undeclare()
        self._token.undeclare()
        self.session.close()
        self.session = None

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc):
        self.close()

    # -- on the control loop: return at once ------------------------------------------------------
    def on_tick(self, record: TickRecord) -> None:
        t0 = time.perf_counter()
        if self._last_tick is not None:
            self._intervals.append(t0 - self._last_tick)
        self._last_tick = t0
        self.ticks += 1
        now = time.monotonic()
        due = []
        for g, period in self._period.items():
            if now >= self._next[g]:
                due.append(g)
                self._next[g] = max(self._next[g] + period, now)
        if due:
            self._q.put((record, due, time.time()))
        self._costs.append(time.perf_counter() - t0)

    def on_event(self, event: MissionEvent) -> None:
        self._q.put((event, None, time.time()))

    @property
    def queue_dropped(self) -> int:
        """Ticks and events dropped because the publisher thread fell behind."""
        return self._q.dropped

    def summary(self) -> dict:
        """For summary.json: what was published and what the loop looked like from here."""
        return {
            "telemetry": {
                "mission_id": self.info.mission_id,
                "keys": self.keys,
                "samples": self.samples,
                "bytes": self.bytes,
                "queue_dropped": self.queue_dropped,
                "errors": self.errors,
                "status_queries": self._status.counts() if self._status else None,
                "ticks": self.ticks,
                "on_tick_us": percentiles(self._costs, 1e6),
                "tick_interval_ms": percentiles(self._intervals, 1e3),
                "publish_thread_us_per_tick": round(1e6 * self.thread_s / max(self.ticks, 1), 2),
            }
        }

    # -- the publisher thread ---------------------------------------------------------------------
    def _run(self) -> None:
        while True:
            try:
                item = self._q.get(timeout=0.05)
            except queue.Empty:
                item = None
            if item is _STOP:
                return
            if item is not None:
                t0 = time.thread_time()  # CPU time: what publishing costs, without waits for the GIL
                try:
                    self._handle(*item)
                except Exception:  # a bug here must never take the thread (and so all telemetry) down
                    self.errors += 1
                    log.exception("telemetry: could not publish")
                self.thread_s += time.thread_time() - t0
            self._refresh_status()

    def _refresh_status(self, force: bool = False) -> None:
        """Encode the status document for the status thread, at most every STATUS_REFRESH_S."""
        now = time.monotonic()
        if force or now - self._status_at >= STATUS_REFRESH_S:
            self._status_at = now
            try:
                self._status.offer(encode(self.status()))
            except Exception:
                self.errors += 1
                log.exception("telemetry: could not encode the status")

    def _handle(self, item, due, wall_s: float) -> None:
        if isinstance(item, MissionEvent):
            self._recent.append(self._put("events", schema.event(item), item.t_s, wall_s))
            if item.kind == "phase":
                self._set_phase(item.text, None, item.t_s, wall_s)
            return
        r: TickRecord = item
        self._set_phase(r.phase, r.t_mission_s, r.t_s, wall_s)
        info = self.info
        for g in due:
            if g != "link_health" and not any(_matching(self._pubs[k]) for k in schema.GROUPS[g]):
                continue  # nobody listens: skip the work (link health is kept for the status reply)
            for key, body in schema.bodies(r, g, info.law, info.bounds, info.heartbeat_timeout_s):
                self._put(key, body, r.t_s, wall_s)
                if g == "link_health":
                    self._links[body["n"]] = body
        for i, h in enumerate(r.health):
            # Alive as the link-loss failsafe judges it: the newest HEARTBEAT or CURRENT_MODE.
            alive = (
                status_age_s(r.telemetry[i], h.heartbeat_age_s) <= info.heartbeat_timeout_s
                if r.telemetry
                else h.alive(info.heartbeat_timeout_s)
            )
            if self._link_alive(i + 1, alive) and "link_health" not in due:
                # A link lost or back is news: its health goes out now, not at the next 2 Hz slot.
                body = schema.link_health(r, i, info.heartbeat_timeout_s)
                self._put(f"link/{i + 1}/health", body, r.t_s, wall_s)
                self._links[i + 1] = body

    def _set_phase(self, phase: str, t_mission_s, t_s: float, wall_s: float) -> None:
        if t_mission_s is not None:
            self._t_mission = t_mission_s
        if phase != self._phase:
            self._phase = phase
            self._put("mission/phase", schema.mission_phase(phase, self._t_mission), t_s, wall_s)

    def _put(self, key: str, body: dict, t_s: float, wall_s: float) -> dict:
        """Publish one sample if anyone listens, or always for the sporadic keys (``seq`` counts the
        samples put); returns the document."""
        pub = self._pubs[key]
        doc = {**schema.envelope(self._seq.get(key, 0) + 1, t_s, wall_s, self.info.mission_id), **body}
        if key in SPORADIC or _matching(pub):
            data = encode(doc)
            pub.put(data)
            self._seq[key] = doc["seq"]
            self.samples += 1
            self.bytes += len(data)
        return doc

    def _link_alive(self, n: int, alive: bool) -> bool:
        """Keep vehicle n's link token in step with its heartbeat; True when that changed."""
        token = self._link_tokens.get(n)
        if alive and token is None:
            self._link_tokens[n] = self.session.liveliness().declare_token(f"{self.prefix}/alive/link/{n}")
            return True
        if not alive and token is not None:
            token.undeclare()
            del self._link_tokens[n]
            return True
        return False

    def status(self) -> dict:
        """The status document (answered by the queryable catenary/<mission_id>/status)."""
        return {
            "schema": schema.VERSION,
            "mission_id": self.info.mission_id,
            "phase": self._phase,
            "t_mission_s": self._t_mission,
            "config": self.info.config,
            "health": {
                "links": [self._links[n] for n in sorted(self._links)],
                "loop": {"ticks": self.ticks, "tick_interval_ms": percentiles(self._intervals[-1000:], 1e3)},
                "telemetry": {"samples": self.samples, "queue_dropped": self.queue_dropped, "errors": self.errors},
                "status_queries": self._status.counts(),
            },
            "keys": self.keys,
            "recent_events": list(self._recent),
            "started_unix_s": self.started_unix_s,
            "wall_s": time.time(),
        }
