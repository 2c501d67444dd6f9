"""The telemetry publisher and `catenary monitor` over real Zenoh sessions on loopback TCP (no emulator)."""

import json
import queue
import subprocess
import sys
import time

import zenoh

from gcs.config import TelemetryRatesConfig
from gcs.core.records import MissionEvent
from gcs.telemetry import schema
from gcs.telemetry.encoding import decode
from gcs.telemetry.publisher import STATUS_REFRESH_S, TelemetryPublisher
from gcs.telemetry.session import zenoh_config
from tests.conftest import ROOT
from tests.integration.emulator_fixtures import free_tcp_port
from tests.telemetry_fixtures import loopback_telemetry, sample_info, sample_record


class Reader:
    """A client session collecting every sample and liveliness change under catenary/<mission>/."""

    def __init__(self, tcfg, mission: str):
        self.prefix = schema.prefix(mission)
        self.inbox = queue.SimpleQueue()
        self.session = zenoh.open(zenoh_config(tcfg, "monitor"))
        self.sub = self.session.declare_subscriber(
            f"{self.prefix}/**", lambda s: self.inbox.put((str(s.key_expr), s.payload.to_bytes()))
        )
        self.live = self.session.liveliness().declare_subscriber(
            f"{self.prefix}/alive/**",
            lambda s: self.inbox.put((str(s.key_expr), s.kind == zenoh.SampleKind.PUT)),
            history=True,
        )
        self.samples: dict[str, list[dict]] = {}
        self.alive: dict[str, bool] = {}

    def drain(self) -> None:
        cut = len(self.prefix) + 1
        while True:
            try:
                key, data = self.inbox.get_nowait()
            except queue.Empty:
                return
            if isinstance(data, bool):
                self.alive[key[cut:]] = data
            else:
                self.samples.setdefault(key[cut:], []).append(decode(data))

    def until(self, cond, timeout=5.0) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.drain()
            if cond():
                return True
            time.sleep(0.02)
        return False

    def status(self) -> dict:
        replies = [r.ok for r in self.session.get(f"{self.prefix}/status", timeout=3.0) if r.ok is not None]
        return decode(replies[0].payload.to_bytes())

    def close(self):
        self.sub.undeclare()
        self.live.undeclare()
        self.session.close()


def test_every_key_status_and_liveliness_reach_a_reader():
    rates = TelemetryRatesConfig(box_state=100.0, wrench=0.0)
    tcfg = loopback_telemetry(free_tcp_port(), rates_hz=rates)
    periodic = {k for g, keys in schema.GROUPS.items() if g != "wrench" for k in keys}
    with TelemetryPublisher(tcfg, sample_info("itest")) as pub:
        reader = Reader(tcfg, "itest")
        try:
            assert reader.until(lambda: reader.alive.get("alive/gcs"))
            time.sleep(0.3)  # the subscription reaches the publisher
            pub.on_event(MissionEvent(10.0, "failsafe", "vehicle 2: battery low", 2))
            for k in range(40):
                pub.on_tick(sample_record(12.5 + 0.01 * k))
                time.sleep(0.01)
            assert reader.until(lambda: periodic | {"events"} <= set(reader.samples)), set(reader.samples)
            for key, docs in reader.samples.items():
                for d in docs:
                    assert schema.validate(key, d) == [], key
            assert "wrench" not in reader.samples  # rate 0: off
            seqs = [d["seq"] for d in reader.samples["box/state"]]
            assert seqs == list(range(1, len(seqs) + 1)) and len(seqs) >= 30  # 100 Hz: (nearly) every tick
            assert reader.samples["events"][0]["kind"] == "failsafe" and reader.samples["events"][0]["vehicle"] == 2
            assert all(reader.alive.get(f"alive/link/{n}") for n in schema.VEHICLES)

            time.sleep(STATUS_REFRESH_S + 0.1)  # the status is a snapshot at most this old
            st = reader.status()
            assert schema.validate("status", st) == []
            assert st["mission_id"] == "itest" and st["phase"] == "track"
            assert st["config"]["digest"] == "sha256:0" and set(st["keys"]) == periodic
            assert [e["text"] for e in st["recent_events"]] == ["telemetry up", "vehicle 2: battery low"]
            assert len(st["health"]["links"]) == 4 and st["health"]["loop"]["ticks"] == 40

            pub.on_tick(sample_record(13.0, healthy=False))  # heartbeats 9 s old: the links' tokens go
            assert reader.until(lambda: not any(reader.alive.get(f"alive/link/{n}") for n in schema.VEHICLES))
            assert reader.until(lambda: reader.samples["link/1/health"][-1]["alive"] is False)
        finally:
            pub.close()
            ended = reader.until(lambda: reader.alive.get("alive/gcs") is False)
            reader.close()
        assert ended  # the mission's end is visible to monitors


def test_rates_are_per_key_in_wall_time():
    rates = TelemetryRatesConfig(box_state=20.0, tensions=5.0)
    tcfg = loopback_telemetry(free_tcp_port(), rates_hz=rates)
    with TelemetryPublisher(tcfg, sample_info("rates")) as pub:
        reader = Reader(tcfg, "rates")
        try:
            assert reader.until(lambda: reader.alive.get("alive/gcs"))
            time.sleep(0.3)
            t0 = time.monotonic()
            while time.monotonic() - t0 < 1.0:  # 100 Hz ticks for one second
                pub.on_tick(sample_record(12.5))
                time.sleep(0.01)
            reader.until(lambda: False, 0.3)
            assert 18 <= len(reader.samples["box/state"]) <= 22
            assert 4 <= len(reader.samples["tensions"]) <= 6
        finally:
            reader.close()


def test_monitor_waits_for_a_mission_then_prints_one_snapshot():
    port = free_tcp_port()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "gcs.cli",
            "monitor",
            "--connect",
            f"tcp/127.0.0.1:{port}",
            "--once",
            "--json",
            "--timeout",
            "30",
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        first = proc.stderr.readline()
        assert "no mission running" in first, first
        time.sleep(1.5)
        assert proc.poll() is None  # it waits
        with TelemetryPublisher(loopback_telemetry(port), sample_info("late")) as pub:
            pub.on_event(MissionEvent(3.0, "phase", "take_up_slack"))
            end = time.monotonic() + 20
            k = 0
            while proc.poll() is None and time.monotonic() < end:
                pub.on_tick(sample_record(12.5 + 0.01 * k))
                k += 1
                time.sleep(0.01)
        out, err = proc.communicate(timeout=10)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    snap = json.loads(out)
    assert snap["mission_id"] == "late" and snap["missing"] == [] and snap["invalid"] == {}
    assert set(snap["status"]["keys"]) <= set(snap["keys"])
    assert snap["keys"]["events"]["text"] == "take_up_slack"  # from the live event or the status history


def test_a_taken_port_leaves_the_mission_flying_without_telemetry(caplog):
    from gcs.config import load_config
    from gcs.telemetry import mission_telemetry

    tcfg = loopback_telemetry(free_tcp_port())
    cfg = load_config(ROOT / "configs/emulator.toml").model_copy(update={"telemetry": tcfg})
    with TelemetryPublisher(tcfg, sample_info("first")):
        with mission_telemetry(cfg, "emulator.toml", "second") as observers:
            assert observers == []
    assert "telemetry off for this mission" in caplog.text and "Address already in use" in caplog.text
    with mission_telemetry(cfg, "emulator.toml", "third") as observers:  # once free, it publishes
        assert len(observers) == 1
