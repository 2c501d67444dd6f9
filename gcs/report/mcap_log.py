"""mission.mcap, written as the mission goes: the live view's channels (gcs.telemetry.foxglove_scene)
in a file Foxglove and PlotJuggler open.

An Observer like LiveRunLog: on the control loop ``on_tick`` and ``on_event`` only append the
immutable record to a deque (ticks at most MCAP_RATE_HZ); when the run ends a thread turns each
tick into the telemetry documents of
docs/telemetry.md (gcs.telemetry.schema.bodies, the publisher's own) and logs them through
foxglove-sdk's MCAP writer at the box clock (log_time in ns). Without link telemetry (in-process
simulation) each vehicle gets a reduced state document (its position, tilt and rates).
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from pathlib import Path

from gcs.core.records import MissionEvent, TickRecord
from gcs.telemetry import schema
from gcs.telemetry.foxglove_scene import BoxGeometry, FoxgloveChannels

log = logging.getLogger("catenary.report")

MISSION_MCAP = "mission.mcap"
# Ticks at most this often (box clock), which bounds the records held until the run ends and the
# time to write them then; mission.csv keeps every tick; events are all kept.
MCAP_RATE_HZ = 50.0


class McapRunLog:
    """Streams a mission to ``folder/mission.mcap``; ``close`` finishes the file (a run without a
    tick leaves none, as mission.csv)."""

    def __init__(self, folder: Path, cfg, mission_id: str | None = None, flush_s: float = 0.25):
        import foxglove

        from gcs.telemetry.publisher import mission_info

        info = mission_info(cfg, "", mission_id or "-")
        self.law, self.bounds, self.hb_s = info.law, info.bounds, info.heartbeat_timeout_s
        self.mission_id, self.flush_s = mission_id, flush_s
        self.path = folder / MISSION_MCAP
        self.ticks = 0
        self._context = foxglove.Context()
        # Compression on this thread: zstd's own threads would compete with the control loop for the cores.
        options = foxglove.mcap.MCAPWriteOptions(compression_threads=0)
        self._writer = foxglove.open_mcap(
            self.path, allow_overwrite=True, context=self._context, writer_options=options
        )
        self._channels = FoxgloveChannels(self._context, BoxGeometry.of(cfg))
        self._seq: collections.Counter = collections.Counter()
        self._phase: str | None = None
        self._q: collections.deque = collections.deque()  # append and popleft are thread-safe
        self._wake = threading.Event()
        self._closed = self._failed = False
        self._next_t_s: float | None = None  # the box time of the next tick to keep
        self._thread = threading.Thread(target=self._run, name="mcap-run-log", daemon=True)
        self._thread.start()

    # -- the control loop's side: memory only ----------------------------------------------------
    def on_tick(self, record: TickRecord) -> None:
        self.ticks += 1
        due = self._next_t_s is None or record.t_s >= self._next_t_s - 1e-9
        if due and not self._failed:  # after a write error nothing more is kept
            self._next_t_s = record.t_s + 1.0 / MCAP_RATE_HZ
            self._q.append(record)

    def on_event(self, event: MissionEvent) -> None:
        if not self._failed:
            self._q.append(event)

    # -- the writer thread ------------------------------------------------------------------------
    def _run(self) -> None:
        # The file is written once the run ends (close): the writer's Python work would take the GIL
        # from the control loop during the flight (measured beside four PX4 in the loop, writing
        # every tick as it went: the loop's compute p99 3.4 -> 11-15 ms, 15-60 overruns).
        while not self._closed:
            self._wake.wait(self.flush_s)
        self._drain()

    def _drain(self) -> None:
        while self._q and not self._failed:
            item = self._q.popleft()
            try:
                if isinstance(item, MissionEvent):
                    self._log("events", schema.event(item), item.t_s)
                else:
                    self._tick(item)
                    time.sleep(0)  # hand the GIL to the control loop between ticks, not after a batch
            except Exception as exc:  # a full disk, a bad value: the mission goes on without its MCAP
                log.error("mission.mcap: %s; stopped writing it (the mission goes on)", exc)
                self._failed = True

    def _log(self, key: str, body: dict, t_s: float) -> None:
        self._seq[key] += 1
        doc = schema.envelope(self._seq[key], t_s, time.time(), self.mission_id) | body
        self._channels.log(key, doc)

    def _tick(self, r: TickRecord) -> None:
        if r.phase != self._phase:
            self._phase = r.phase
            self._log("mission/phase", schema.mission_phase(r.phase, r.t_mission_s), r.t_s)
        # Vehicles before the box: the box's document draws the scene with this tick's vehicles.
        if not r.telemetry:
            for i, v in enumerate(r.vehicles):
                self._log(f"vehicle/{i + 1}/state", _kinematic(r, i), r.t_s)
        groups = ("vehicle_state", "vehicle_setpoint", "link_health") + tuple(
            g for g in schema.GROUPS if g not in ("vehicle_state", "vehicle_setpoint", "link_health", "mission_phase")
        )
        for group in groups:
            for key, body in schema.bodies(r, group, self.law, self.bounds, self.hb_s):
                self._log(key, body, r.t_s)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True  # after the mission's last append: the thread's last drain takes them all
        self._wake.set()
        t0 = time.monotonic()
        self._thread.join()
        try:
            self._writer.close()
        except Exception as exc:  # the run folder is still written
            log.error("mission.mcap: %s", exc)
        if not self.ticks:
            self.path.unlink(missing_ok=True)
        log.debug("mission.mcap closed in %.1f ms", (time.monotonic() - t0) * 1e3)


def _kinematic(r: TickRecord, i: int) -> dict:
    """A vehicle's state document without its link's telemetry (the fields the plant knows)."""
    v = r.vehicles[i]
    north = r.out_of_plane_m[i] if i < len(r.out_of_plane_m) else None
    return {
        "n": i + 1,
        "p_W_m": schema.vec(v.p_W_m),
        "v_W_mps": schema.vec(v.v_W_mps),
        "phi_rad": schema.num(v.phi_rad),
        "omega_radps": schema.num(v.omega_radps),
        "out_of_plane_m": None if north is None else schema.num(north),
    }
