"""Telemetry under attack, over real Zenoh on loopback TCP: a query flood from another process gets
bounded replies and costs the publisher nothing it counts; fake samples are flagged suspect by
`catenary monitor` and never shown as the mission's alerts."""

import json
import subprocess
import sys
import threading
import time

import pytest

from gcs.core.records import MissionEvent
from gcs.telemetry.publisher import TelemetryPublisher
from gcs.telemetry.queries import BURST, REPLIES_HZ
from tests.conftest import ROOT
from tests.integration.emulator_fixtures import free_tcp_port
from tests.integration.test_telemetry_zenoh import Reader
from tests.telemetry_fixtures import loopback_telemetry, sample_info, sample_record

pytestmark = pytest.mark.slow  # ~20 s: floods run for seconds

# Another process: a Zenoh client that, once the mission's token is there, runs ``body`` for a few
# seconds and prints its counts as JSON.
ROGUE = """
import json, sys, time, zenoh
ep, mission, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
c = zenoh.Config()
c.insert_json5("mode", '"client"'); c.insert_json5("connect/endpoints", json.dumps([ep]))
c.insert_json5("scouting/multicast/enabled", "false")
s = zenoh.open(c)
p = f"catenary/{mission}"
end = time.monotonic() + 20
while not any(r.ok for r in s.liveliness().get(p + "/alive/gcs", timeout=0.5)) and time.monotonic() < end:
    time.sleep(0.1)
n = {"sent": 0, "replies": 0}
t0 = time.monotonic()
"""
QUERIES = """
def on_reply(r):
    if r.ok is not None:
        n["replies"] += 1
while time.monotonic() - t0 < seconds:
    s.get(p + "/status", on_reply, timeout=1.0)
    n["sent"] += 1
time.sleep(1.5)
n["flood_s"] = seconds
print(json.dumps(n), flush=True)
s.close()
"""


def rogue(body: str, endpoint: str, mission: str, seconds: float) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-c", ROGUE + body, endpoint, mission, str(seconds)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def fly(pub: TelemetryPublisher, seconds: float, late_s: float = 0.005) -> tuple[int, int]:
    """A 100 Hz loop with absolute deadlines calling on_tick, as the runtime does: (ticks, overruns)."""
    ticks = overruns = 0
    t0 = next_t = time.monotonic()
    while next_t - t0 < seconds:
        pub.on_tick(sample_record(12.5 + 0.01 * ticks))
        ticks += 1
        next_t += 0.01
        wait = next_t - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        elif -wait > late_s:
            overruns += 1
    return ticks, overruns


def test_a_query_flood_gets_bounded_replies_and_the_publisher_loses_nothing():
    port, flood_s = free_tcp_port(), 4.0
    tcfg = loopback_telemetry(port)
    with TelemetryPublisher(tcfg, sample_info("flood")) as pub:
        reader = Reader(tcfg, "flood")
        try:
            assert reader.until(lambda: reader.alive.get("alive/gcs"))
            proc = rogue(QUERIES, f"tcp/127.0.0.1:{port}", "flood", flood_s)
            time.sleep(1.0)  # the rogue's session is up and flooding
            ticks, overruns = fly(pub, flood_s - 1.0)
            out, err = proc.communicate(timeout=30)
            counts = json.loads(out)
            reader.until(lambda: False, 0.5)
        finally:
            reader.close()
        summary = pub.summary()["telemetry"]
    answered, refused = summary["status_queries"]["answered"], summary["status_queries"]["refused"]
    # Bounded: at most the burst plus the rate over the flood (and the 1.5 s the rogue waits after).
    assert counts["replies"] <= answered <= BURST + REPLIES_HZ * (flood_s + 2.5), (counts, summary)
    assert counts["replies"] >= 10  # the status still answers, at its rate
    assert counts["sent"] >= 20 * answered, counts  # the rest dropped, most on Zenoh's side
    assert refused > 0  # what reached Python beyond the rate was counted, not answered
    # The publisher kept up with every tick: nothing dropped, no error, every box/state in order.
    assert summary["ticks"] == ticks and summary["queue_dropped"] == 0 and summary["errors"] == 0
    seqs = [d["seq"] for d in reader.samples["box/state"]]
    assert seqs == list(range(1, len(seqs) + 1)) and len(seqs) >= ticks // 2 - 5  # 50 Hz of 100 Hz ticks
    assert overruns <= 0.05 * ticks, (overruns, ticks)


FAKES = """
env = {"schema": 1, "t_s": 1.0, "wall_s": time.time()}
fail = {"kind": "failsafe", "text": "FAKE vehicle 1 battery critical", "vehicle": 1}
box = {"t_mission_s": 5.0, "phase": "failsafe", "p_W_m": [0.0, 0.1], "theta_rad": 1.0, "v_W_mps": [0.0, -3.0],
       "omega_radps": 0.0, "pos_err_m": 2.0, "theta_err_rad": 1.0, "out_of_plane_m": 0.0}
fakes = [
    ("events", {**env, "seq": 1000, "mission_id": "rogue-mission", **fail}),
    ("events", {**env, "seq": 1, "mission_id": mission, **fail}),
    ("box/state", {**env, "seq": 1, "mission_id": mission, **box}),
]
while time.monotonic() - t0 < seconds:
    for key, doc in fakes:
        s.put(f"{p}/{key}", json.dumps(doc))
        n["sent"] += 1
    s.put(p + "/tensions", b'{"schema": 1, "seq": 5, "t_s": NaN, "wall_s": 1}')
    n["sent"] += 1
    time.sleep(0.01)
print(json.dumps(n), flush=True)
s.close()
"""


def test_fake_samples_are_suspect_in_the_monitor_never_mission_alerts(tmp_path):
    port = free_tcp_port()
    ep, rec = f"tcp/127.0.0.1:{port}", tmp_path / "mission.jsonl"
    tcfg = loopback_telemetry(port)
    monitor = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", "monitor", "--connect", ep, "--mission", "real", "--record", str(rec)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        with TelemetryPublisher(tcfg, sample_info("real")) as pub:
            end = time.monotonic() + 30
            while time.monotonic() < end and not (rec.exists() and '"events"' in rec.read_text()):
                pub.on_event(MissionEvent(1.0, "phase", "take_up_slack"))  # the real stream starts
                time.sleep(0.3)
            proc = rogue(FAKES, ep, "real", 2.0)
            loop = threading.Thread(
                target=lambda: [pub.on_tick(sample_record()) or time.sleep(0.01) for _ in range(300)]
            )
            loop.start()
            pub.on_event(MissionEvent(2.0, "failsafe", "vehicle 2: battery low", 2))
            counts = json.loads(proc.communicate(timeout=30)[0])
            loop.join()
            time.sleep(1.5)  # the monitor works through what it received
    finally:
        monitor.terminate()  # SIGTERM: as Ctrl-C, the record closed whole
        out, err = monitor.communicate(timeout=20)
    assert counts["sent"] > 100
    lines = [json.loads(x) for x in rec.read_text().splitlines()]
    taken = [x for x in lines if "payload" in x and "suspect" not in x]
    suspect = [x for x in lines if x.get("suspect")]
    assert not any("FAKE" in str(x["payload"].get("text")) for x in taken)  # no fake became the mission's
    assert {x["suspect"] for x in suspect} >= {"foreign_mission", "seq_back"}, {x["suspect"] for x in suspect}
    assert sum(1 for x in lines if "undecodable" in x) > 10  # the NaN payloads
    assert [x["payload"]["text"] for x in taken if x["key"] == "events"][-1] == "vehicle 2: battery low"
    # On the pipe: the mission's own alert as ALERT, the fakes only as SUSPECT lines, never as ALERT.
    alerts = [line for line in out.splitlines() if line.startswith("ALERT")]
    assert alerts and all("FAKE" not in line for line in alerts), out[-3000:]
    assert "SUSPECT" in out and "foreign_mission" in out, out[-3000:]
