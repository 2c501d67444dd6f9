"""`catenary monitor`: a live terminal view of a mission's telemetry over Zenoh.

Read-only by construction: a Zenoh client that only subscribes, queries the status and watches
liveliness; it declares no publisher, queryable or token, and the GCS subscribes to nothing, so
nothing it does can command or disturb the mission. Zenoh callbacks only hand what arrives to a
bounded queue; the main loop decodes, checks (checks.py), records and draws. What fails a check is
shown as suspect, apart from the mission's data and alerts. Without a mission it says so and waits.
With ``--foxglove`` what passed the checks is also served live to Foxglove (foxglove_live.py).
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import shutil
import signal
import sys
import time
from pathlib import Path

from gcs.config import TelemetryConfig, load_config
from gcs.telemetry import schema
from gcs.telemetry.checks import Suspect
from gcs.telemetry.encoding import decode
from gcs.telemetry.foxglove_live import DEFAULT_HOST, DEFAULT_PORT, FoxgloveLive
from gcs.telemetry.foxglove_scene import BoxGeometry
from gcs.telemetry.handoff import Handoff
from gcs.telemetry.monitor_view import ALERT_KINDS, MissionView, render
from gcs.telemetry.session import reader_endpoints, zenoh_config

INBOX_MAX = 20000  # samples waiting to be drawn; beyond it they are dropped here, never at the GCS's cost
CONTROL_MAX = 1000  # status replies and liveliness changes: apart, so a flood of samples cannot crowd them out
STATUS_EVERY_S = 2.0
HOLD_EVENTS_S = 5.0  # events wait this long at most for the first status (monitor_view.MissionView)
NICE = 10  # CPU priority below the mission's processes
MAX_KEY_CHARS = 120  # a received key longer than any documented one is cut before it is kept


def add_parser(sub) -> None:
    m = sub.add_parser("monitor", help="watch a running mission's telemetry (read-only)")
    m.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help="Zenoh endpoint of the GCS or router, e.g. tcp/HOST:7447 (repeatable; default: from "
        "--config, else tcp/127.0.0.1:7447)",
    )
    m.add_argument("--mission", help="mission id (default: the one running; the newest if several)")
    m.add_argument("--config", help="read [telemetry] (mode, endpoints, TLS) from this TOML")
    m.add_argument("--record", metavar="FILE", help="append every sample received to FILE (JSON lines)")
    m.add_argument("--once", action="store_true", help="print one snapshot once every published key arrived, then exit")
    m.add_argument("--json", action="store_true", help="print snapshots as JSON (with --once: one document)")
    m.add_argument(
        "--timeout", type=float, default=30.0, help="with --once: give up after this many seconds (exit 1; default 30)"
    )
    m.add_argument(
        "--foxglove",
        action="store_true",
        help="also serve the mission live to Foxglove (WebSocket on 127.0.0.1, --foxglove-port)",
    )
    m.add_argument(
        "--foxglove-port",
        type=_port,
        default=DEFAULT_PORT,
        metavar="P",
        help=f"with --foxglove (default {DEFAULT_PORT})",
    )
    m.set_defaults(func=cmd_monitor)


def _port(text: str) -> int:
    if not text.isdigit() or not 1 <= int(text) <= 65535:
        raise argparse.ArgumentTypeError(f"{text!r}: must be a port, 1..65535")
    return int(text)


def cmd_monitor(args) -> int:
    cfg = load_config(args.config) if args.config else None
    tcfg = cfg.telemetry if cfg is not None else TelemetryConfig()
    endpoints = args.connect or reader_endpoints(tcfg)
    signal.signal(signal.SIGTERM, _interrupt)  # stop as on Ctrl-C: the record file is closed whole
    # On the mission's own machine the monitor must not take CPU from the GCS or the simulator (a
    # backlog after a stall is decoded flat out); threads started from here on (Zenoh's, the
    # Foxglove server's) inherit it.
    os.nice(NICE)
    live = None
    if args.foxglove:
        geometry = BoxGeometry.of(cfg) if cfg is not None else BoxGeometry()
        try:
            live = FoxgloveLive(DEFAULT_HOST, args.foxglove_port, geometry)
        except RuntimeError as exc:  # the port is taken, or not allowed (foxglove's FoxgloveError)
            why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            print(f"catenary monitor: error: --foxglove-port {args.foxglove_port}: {why}", file=sys.stderr)
            return 2
        print(f"catenary monitor: Foxglove live view on {live.url} (Foxglove: Open connection)", file=sys.stderr)
    try:
        return Monitor(tcfg, endpoints, args, live).run()
    except KeyboardInterrupt:
        return 0
    finally:
        if live is not None:
            live.stop()


def _interrupt(*_):
    raise KeyboardInterrupt


class Monitor:
    def __init__(self, tcfg: TelemetryConfig, endpoints: list[str], args, live: FoxgloveLive | None = None):
        self.tcfg, self.endpoints, self.args = tcfg, endpoints, args
        self.live = live  # the Foxglove view: gets every sample that passed the checks
        self.source = ", ".join(endpoints)
        self.deadline = time.monotonic() + args.timeout if args.once else None
        self.inbox: Handoff | None = None
        self.control: Handoff | None = None
        self.record = open(args.record, "a") if args.record else None
        self.tty = sys.stdout.isatty() and not args.json
        self._said = None
        self._told: set[str] = set()  # suspect checks already printed on a pipe

    def say(self, text: str) -> None:
        """A status line on stderr, once per distinct text (stdout carries the snapshots)."""
        if text != self._said:
            self._said = text
            print(f"catenary monitor: {text}", file=sys.stderr, flush=True)

    def expired(self) -> bool:
        return self.deadline is not None and time.monotonic() > self.deadline

    def run(self) -> int:
        import zenoh

        self.z = zenoh
        try:
            while (session := self._open()) is None:
                if self.expired():
                    self.say("no mission running: nothing answers at " + self.source)
                    return 1
                time.sleep(1.0)
            with session:
                while True:
                    mission = self._find_mission(session)
                    if mission is None:
                        self.say("no mission running at " + self.source)
                        return 1
                    code = self._watch(session, mission)
                    if self.args.once:
                        return code
                    self.say(f"mission {mission} ended; waiting for the next (Ctrl-C stops)")
        finally:
            if self.record is not None:
                self.record.close()

    def _open(self):
        try:
            return self.z.open(zenoh_config(self.tcfg, "monitor", self.endpoints))
        except self.z.ZError:
            self.say(f"no mission running: nothing answers at {self.source}; waiting (Ctrl-C stops)")
            return None

    def _find_mission(self, session) -> str | None:
        """The mission to watch: --mission, else the running one (the newest id if several)."""
        pattern = f"{schema.ROOT}/{self.args.mission or '*'}/alive/gcs"
        while not self.expired():
            ids = sorted(
                {
                    str(r.ok.key_expr).split("/")[1]
                    for r in session.liveliness().get(pattern, timeout=1.0)
                    if r.ok is not None
                }
            )
            if len(ids) > 1:  # a token costs nothing to fake: prefer the ids whose status answers
                answering = sorted(
                    {
                        str(r.ok.key_expr).split("/")[1]
                        for r in session.get(f"{schema.ROOT}/*/status", timeout=1.0)
                        if r.ok is not None
                    }
                    & set(ids)
                )
                ids = answering or ids
            if ids:
                if len(ids) > 1:
                    self.say(f"missions running: {', '.join(ids)}; watching {ids[-1]} (choose with --mission)")
                return ids[-1]
            what = f"mission {self.args.mission} is not" if self.args.mission else "no mission"
            self.say(f"{what} running at {self.source}; waiting (Ctrl-C stops)")
            time.sleep(0.5)
        return None

    # -- Zenoh callbacks: hand over, never block ------------------------------------------------------
    def _on_sample(self, sample) -> None:
        self.inbox.put(("sample", str(sample.key_expr), sample.payload.to_bytes()))

    def _on_alive(self, sample) -> None:
        self.control.put(("alive", str(sample.key_expr), sample.kind == self.z.SampleKind.PUT))

    def _on_mission(self, sample) -> None:
        self.control.put(("mission", str(sample.key_expr), sample.kind == self.z.SampleKind.PUT))

    def _on_status(self, reply) -> None:
        if reply.ok is not None:
            rid = reply.replier_id
            source = str(rid.zid) if rid is not None else "?"
            self.control.put(("status", source, reply.ok.payload.to_bytes()))

    # -- the main loop --------------------------------------------------------------------------------
    def _watch(self, session, mission: str) -> int:
        prefix = schema.prefix(mission)
        view = MissionView(mission)
        self.inbox = Handoff(INBOX_MAX)  # nothing left over from a previous mission
        self.control = Handoff(CONTROL_MAX)
        self.say(f"watching mission {mission} at {self.source}")
        sub = session.declare_subscriber(f"{prefix}/**", self._on_sample)
        live = session.liveliness().declare_subscriber(f"{prefix}/alive/**", self._on_alive, history=True)
        # Other missions' GCS tokens: one appearing while this one is live is flagged (not followed).
        others = session.liveliness().declare_subscriber(f"{schema.ROOT}/*/alive/gcs", self._on_mission, history=True)
        next_status = next_draw = 0.0
        release_at = time.monotonic() + HOLD_EVENTS_S
        try:
            while True:
                now = time.monotonic()
                if view.pending and view.status is None and now > release_at:
                    view.release_pending()
                    self._decided(view)
                if now >= next_status:
                    next_status = now + STATUS_EVERY_S
                    session.get(f"{prefix}/status", self._on_status, timeout=STATUS_EVERY_S)
                self._drain(view, len(prefix) + 1)
                ended = view.alive.get("alive/gcs") is False
                if self.args.once and (not view.missing() or ended or self.expired()):
                    self._print_once(view)
                    return 0 if not view.missing() else 1
                if ended:
                    self._draw(view)
                    return 0
                if now >= next_draw:
                    next_draw = now + (0.25 if self.tty else 1.0)
                    if not self.args.once:
                        self._draw(view)
                    if self.record is not None:
                        self.record.flush()
                time.sleep(0.01)
        finally:
            sub.undeclare()
            live.undeclare()
            others.undeclare()

    def _drain(self, view: MissionView, cut: int) -> None:
        for _ in range(5000):
            try:  # status and liveliness first: what anchors the checks
                kind, key, data = self.control.get(0)
            except queue.Empty:
                try:
                    kind, key, data = self.inbox.get(0)
                except queue.Empty:
                    return
            rx = time.time()
            rel = key[cut:][:MAX_KEY_CHARS]
            if kind == "alive":
                view.on_alive(rel, data)
                self._write({"rx_wall_s": rx, "key": rel, "alive": data})
                continue
            if kind == "mission":
                other = key.split("/")[1][:MAX_KEY_CHARS]
                if data and other != view.mission_id:
                    self._suspect(view.flag_mission(other))
                continue
            try:
                doc = decode(data)
            except ValueError as exc:
                if kind != "status":
                    self._write({"rx_wall_s": rx, "key": rel, "undecodable": len(data)})
                self._suspect(view.on_undecodable(rel if kind != "status" else "status", str(exc)[:80]))
                continue
            if kind == "status":
                self._suspect(view.on_status(doc, key))
            else:
                view.on_sample(rel, doc)
            self._decided(view, rx)

    def _decided(self, view: MissionView, rx: float | None = None) -> None:
        """Record and print the samples the view has decided on (held events may come later)."""
        while view.decided:
            rel, doc, suspect = view.decided.popleft()
            line = {"rx_wall_s": rx if rx is not None else time.time(), "key": rel, "payload": doc}
            if suspect is not None:
                line["suspect"] = suspect.check
            self._write(line)
            self._suspect(suspect)
            if suspect is None and self.live is not None:
                self.live.log(rel, doc)
            if suspect is None and rel in ("events", "truth/events") and self._log_lines():
                alert = "ALERT " if doc.get("kind") in ALERT_KINDS else ""
                print(f"{alert}event {doc.get('t_s')} s {rel}: {doc.get('kind')}: {doc.get('text')}", flush=True)

    def _log_lines(self) -> bool:
        return not self.tty and not self.args.json and not self.args.once

    def _suspect(self, suspect: Suspect | None) -> None:
        """On a pipe, the first of each check at once (the rest are counted on the summary line)."""
        if suspect is not None and self._log_lines() and suspect.check not in self._told:
            self._told.add(suspect.check)
            print(f"SUSPECT {suspect.key}: {suspect.check}: {suspect.detail}", flush=True)

    def _write(self, line: dict) -> None:
        if self.record is not None:
            self.record.write(json.dumps(line) + "\n")

    def _draw(self, view: MissionView) -> None:
        if self.args.json:
            print(json.dumps(view.snapshot()), flush=True)
        elif self.tty:
            size = shutil.get_terminal_size((80, 24))  # the layout fits the terminal, and widens with it
            lines = render(view, self.source, color=True, width=size.columns, height=size.lines - 1)
            sys.stdout.write("\x1b[H\x1b[2J" + "\n".join(lines) + "\n")
            sys.stdout.flush()
        elif view.latest:  # a log, not a screen: one line per refresh, once there is data
            L = view.latest
            box, t = L.get("box/state"), L.get("tensions")
            phase = L.get("mission/phase", {}).get("phase", "?")
            err = f"{box['pos_err_m'] * 1e3:.1f} mm" if box and box["pos_err_m"] is not None else "-"
            margins = ", ".join("-" if m is None else f"{m * 57.2958:+.1f}" for m in t["cone_margin_rad"]) if t else "-"
            print(
                f"{view.mission_id}: phase {phase}, |e| {err}, cone margins {margins} deg, "
                f"{len(L)} keys, {sum(view.missed.values())} lost, {sum(view.suspect_counts.values())} suspect",
                flush=True,
            )

    def _print_once(self, view: MissionView) -> None:
        if self.args.json:
            print(json.dumps(view.snapshot(), indent=2), flush=True)
        else:
            print("\n".join(render(view, self.source)), flush=True)
        if view.missing():
            self.say(f"still missing after {self.args.timeout:g} s: {', '.join(view.missing())}")


def record_summary(path: Path) -> dict:
    """Per key: samples and seq gaps in a --record file (used by tests and for a quick look); the
    samples the monitor found suspect are left out."""
    out: dict = {}
    for line in path.read_text().splitlines():
        d = json.loads(line)
        if "payload" not in d or "suspect" in d:
            continue
        k = out.setdefault(d["key"], {"samples": 0, "missed": 0, "last": None})
        seq = d["payload"]["seq"]
        if k["last"] is not None and seq > k["last"] + 1:
            k["missed"] += seq - k["last"] - 1
        k["samples"] += 1
        k["last"] = seq
    return out
