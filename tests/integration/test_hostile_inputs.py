"""Hostile inputs during a launched mission (issue 13): fuzz and spoofs from other sockets on loopback.

Every test flies `catenary launch --lockstep` against the emulator on a free port block and attacks
it from this process (bench/attack_kit.py, the same attacks as bench/attacks.py). Four missions in
all, each of the shipped mission (about 25 s of wall time when the machine is idle, 40 s when busy):
a clean one with signing on, the fuzz, the spoofs with signing on, the spoofs without. Lockstep
dates states and heartbeats in wall time, so on a loaded machine the missions use a 3 s heartbeat
and a 1 s staleness timeout (bench/attack_kit.py, mission_config).

Two clean lockstep runs of the same config are not identical row for row, and cannot be made so from
outside: before any vehicle flies OFFBOARD the lockstep emulator keeps real-time pace "so clients can
connect" (sim_backend/emulator.py, ``_lockstep_gate``), so the box clock at the mission's first tick
depends on how long preflight took in wall time (measured: the stream phase began at 1.05 and 1.07 s
of box time in two runs; the OFFBOARD and arm ACKs then came one period later in both). Once the
vehicles fly, every period is gated, so the flights are the same up to that 20 ms shift: aligned on
the first take_up_slack row, positions agree to 2.4e-7 m (the float32 resolution of ATT_POS_MOCAP and
LOCAL_POSITION_NED near 2 m, fed back through the loop, from a plant that sat 20 ms longer on the
ground), tracking errors to 8.6e-7 m, the tracking RMS to 3e-10 m (2e-7 m once on a busy machine),
and a phase may end one tick apart; the landing (Land mode, no OFFBOARD: real-time pace again) took 941 and 943 ticks.
``same_flight`` asserts that, with 10x margin on the values. Since preflight also waits for each
vehicle's SYS_STATUS and requests its ESTIMATOR_STATUS (issue 14), full test runs on 2 cores have
seen a clean and an attacked flight (the fuzz unanswered, the signed spoofs refused) two ticks
apart in one phase and 3.6e-6 m apart in z: the bounds below allow two ticks and about 3x that.
"""

from __future__ import annotations

import csv
import math
import threading
import time
from pathlib import Path

import pytest

from bench.attack_kit import AttackContext, Outcome, Sock, fly, mission_config
from tests.fuzz_frames import fuzz_datagrams

pytestmark = pytest.mark.slow

FUZZ_COUNT = 100_000
# All ports together: 100k in 20 s, from the stream phase on (the mission's remaining 23 s or more).
# Each port then gets about 360/s: a receiver stalled (CPU-starved) for 0.45 s would already lose
# datagrams from its 208 KiB socket buffer, and a lost pose stalls lockstep for lockstep_timeout_s.
FUZZ_RATE_HZ = 5000.0
# The spoofs run in wall time, the mission in lockstep (faster than real time when idle, slower when
# busy): a track twice the shipped one (20 s) keeps every spoof inside it on a busy machine too.
TRACK_S = 40.0
# Not the shipped 1.5 s: lockstep on a loaded machine runs slower than real time and the emulator's 1 Hz
# heartbeats are of sim time (bench/attack_kit.py, mission_config).
HEARTBEAT_TIMEOUT_S = 3.0
# For the same reason box and vehicle states may be 1 s old (not 0.25 s): a hijacked pose, which never
# arrives again, still trips it.
LOADED = dict(heartbeat_timeout_s=HEARTBEAT_TIMEOUT_S, stale_s=1.0)
TRACK_COLUMNS = ("y_m", "z_m", "theta_rad", "pos_err_m", "theta_err_deg")
ROW_TOLERANCE = {"y_m": 1e-5, "z_m": 1e-5, "theta_rad": 3e-6, "pos_err_m": 3e-5, "theta_err_deg": 3e-4}
PHASE_TICKS = 2  # a phase's length may differ by this many ticks
# The RMS within the rows' own tolerance: measured 3e-10 m between idle clean runs, 2e-7 m under a
# spoof on a busy CI machine (a vehicle state that missed the lockstep catch-up wait by a tick).
RMS_TOLERANCE_M = 1e-6
# The attacks' waits shortened so that all of them fit in the track phase (about 7 s of wall time).
# The forged frame's effect is read from the links' health just before the last spoof, seconds later.
QUICK = dict(delay_s=0.5, gap_s=0.2, hijack_s=1.0, listen_s=0.3, forged_wait_s=0.3)
SPOOFS = [
    "nan_pose",
    "future_stamps",
    "forged_signature",
    "rogue_attitude",
    "rogue_heartbeat",
    "hijack_emulator",
    "hijack_gcs",
    "rogue_disarm",  # last: without signing a forced disarm is obeyed (MAVLink has no other authentication)
]


def rows(run: Path) -> tuple[list[str], list[list[str]]]:
    with open(run / "mission.csv") as f:
        table = list(csv.reader(f))
    return table[0], table[1:]


def same_flight(clean: Path, other: Path) -> list[str]:
    """Differences between two runs' flights beyond what two clean runs differ by (module docstring)."""
    head, a = rows(clean)
    _, b = rows(other)
    ph = head.index("phase")
    problems = []

    def phases(r):
        out: list[list] = []
        for row in r:
            if not out or out[-1][0] != row[ph]:
                out.append([row[ph], 0])
            out[-1][1] += 1
        return out

    pa, pb = phases(a), phases(b)
    if [p for p, _ in pa] != [p for p, _ in pb]:
        return [f"phases differ: {[p for p, _ in pa]} vs {[p for p, _ in pb]}"]
    # From land on the vehicles leave OFFBOARD and the emulator keeps real-time pace again: not compared.
    problems += [
        f"phase {x[0]}: {x[1]} vs {y[1]} ticks"
        for x, y in zip(pa, pb)
        if abs(x[1] - y[1]) > PHASE_TICKS and x[0] not in ("land", "done")
    ]
    ka = next(i for i, r in enumerate(a) if r[ph] == "take_up_slack")
    kb = next(i for i, r in enumerate(b) if r[ph] == "take_up_slack")
    worst = {c: 0.0 for c in TRACK_COLUMNS}
    idx = {c: head.index(c) for c in TRACK_COLUMNS}
    for ra, rb in zip(a[ka:], b[kb:]):
        if ra[ph] != "track" or rb[ph] != "track":
            continue
        for c, j in idx.items():
            d = abs(float(ra[j]) - float(rb[j]))
            worst[c] = max(worst[c], d if math.isfinite(d) else math.inf)
    problems += [
        f"{c} differs by up to {worst[c]:.3g} (> {ROW_TOLERANCE[c]:g})" for c in worst if worst[c] > ROW_TOLERANCE[c]
    ]
    return problems


def deafened(o: Outcome) -> list[str]:
    """The GCS's view of vehicle 1 just before the last spoof, seconds after the forged frame (more than
    the heartbeat timeout)."""
    before = o.before.get(SPOOFS[-1]) or {}
    if "forged_signature" in o.attacks and before.get("alive", {}).get(1) is not True:
        return [f"forged_signature: vehicle 1 no longer heard by the GCS (links alive: {before.get('alive')})"]
    return []


def first_drop(o: Outcome) -> list[str]:
    """The spoof after which the emulator's truth (over Zenoh, just before the next one) first showed a
    cable slipped or off: names the culprit when several spoofs run in one mission."""
    for prev, nxt in zip(SPOOFS, SPOOFS[1:]):
        b = o.before.get(nxt)
        if b and (b["slip_events"] or not all(b["attached"] or [False])):
            return [f"{prev}: the box was dropped (truth before {nxt}: {b})"]
    return []


def rms_m(o: Outcome) -> float:
    v = ((o.summary or {}).get("tracking") or {}).get("rms_pos_m")
    return math.nan if v is None else float(v)


@pytest.fixture(scope="module")
def clean_signed(tmp_path_factory) -> Outcome:
    tmp = tmp_path_factory.mktemp("clean")
    cfg, ports = mission_config(tmp, signing=True, duration_s=TRACK_S, **LOADED)
    out = fly(cfg, ports, tmp / "run", [], signing=True)
    assert out.completed and out.box_kept, out.record()
    return out


def fuzzer(data: list[bytes]):
    return lambda c, stop: fuzz(c, stop, data)


def fuzz(c: AttackContext, stop: threading.Event, data: list[bytes]) -> dict:
    """FUZZ_COUNT datagrams (tests/fuzz_frames.py) round-robin over every GCS and emulator port, from 8
    sockets, at FUZZ_RATE_HZ, until sent or the mission ends; counts what came back to the sockets."""
    ports = c.ports["gcs_vehicle"] + [c.ports["gcs_mocap"]] + c.ports["emulator_vehicle"] + [c.ports["emulator_mocap"]]
    socks = [Sock() for _ in range(8)]
    t0, sent = time.monotonic(), 0
    while sent < len(data) and not stop.is_set():
        for _ in range(60):
            if sent == len(data):
                break
            socks[sent % 8].sendraw(data[sent], ports[sent % len(ports)])
            sent += 1
        for s in socks:
            s.drain()
        time.sleep(max(0.0, t0 + sent / FUZZ_RATE_HZ - time.monotonic()))
    for s in socks:
        s.close()
    return {"sent": sent, "seconds": round(time.monotonic() - t0, 1), "replies": sum(s.received for s in socks)}


def test_fuzz_leaves_the_flight_identical(tmp_path, clean_signed):
    """100k garbage and mutated frames (random bytes; frames of the dialect with hostile fields, any
    sysid, unsigned, signed with random keys and timestamps up to 2**48 - 1, MAVLink 1; flipped,
    truncated, wrong CRC, wrong length, wrong sysid, several per datagram) at every GCS and emulator
    port from 8 other sockets, from the end of preflight on: the flight is the clean run's (see the
    module docstring for what "the same" can mean), nothing is sent back to the fuzzer's sockets.

    Signing is on: without it a well-formed frame with the right ids *is* a command (MAVLink 2 has no
    other authentication), so only garbage could be asked to be harmless."""
    cfg, ports = mission_config(tmp_path, signing=True, duration_s=TRACK_S, **LOADED)
    data = fuzz_datagrams(FUZZ_COUNT)  # before the mission: packing costs CPU the mission would share
    out = fly(cfg, ports, tmp_path / "run", [], signing=True, background=fuzzer(data))
    seen = out.attacks.get("background") or {}
    assert out.completed and out.box_kept, out.record()
    assert seen.get("sent", 0) >= FUZZ_COUNT, f"the mission ended before the fuzz: {seen}"
    assert seen["replies"] == 0, f"the victims answered the fuzzer: {seen}"
    assert abs(rms_m(out) - rms_m(clean_signed)) <= RMS_TOLERANCE_M, (rms_m(out), rms_m(clean_signed))
    assert not (problems := same_flight(clean_signed.out_dir, out.out_dir)), "\n".join(problems)


def test_spoofs_are_refused_with_signing_on(tmp_path, clean_signed):
    """Every spoof of issue 13, one after the other during the track phase, without the key: the
    mission completes with no failsafe, the box is kept, the flight is the clean run's, the GCS still
    hears vehicle 1 after the forged frame, and nothing is sent to the attacker's sockets (no ACK, no
    hijacked telemetry)."""
    cfg, ports = mission_config(tmp_path, signing=True, duration_s=TRACK_S, **LOADED)
    out = fly(cfg, ports, tmp_path / "run", SPOOFS, signing=True, **QUICK)
    problems = [
        f"{name}: answered the attacker ({seen})"
        for name, seen in out.attacks.items()
        if seen.get("replies") or seen.get("replies_unclaimed")
    ]
    problems += [f"{name}: hijacked {seen['diverted']}" for name, seen in out.attacks.items() if seen.get("diverted")]
    problems += deafened(out) + first_drop(out)
    if missing := [a for a in SPOOFS if a not in out.attacks]:
        problems.append(f"not performed (the mission ended first): {missing}")
    r = out.record()
    if not (out.completed and out.box_kept and not r["failsafes"]):
        problems.append(f"mission: completed {out.completed}, box kept {out.box_kept}, {r['cause']}, {r['failsafes']}")
    elif abs(rms_m(out) - rms_m(clean_signed)) > RMS_TOLERANCE_M:
        problems.append(f"tracking RMS {rms_m(out)} m against {rms_m(clean_signed)} m clean")
    else:
        problems += same_flight(clean_signed.out_dir, out.out_dir)
    assert not problems, "\n".join(problems)


def test_spoofs_are_bounded_without_signing(tmp_path):
    """The same spoofs without signing. Asserted bounds: validation and latching need no key, so the
    NaN pose and the future stamps change nothing (the box is kept and the phase stays track), the
    forged frame does not deafen vehicle 1, no frame from another socket redirects telemetry (the
    hijacks divert nothing, the rogue frames get no reply on the links the GCS holds; a ground-station
    link nobody had claimed may take the rogue as its partner, as PX4's does) and 50 rogue 60 deg
    setpoints, interleaved with the GCS's stream for 0.5 s, do not drop the box. Last, a forced
    disarm (21196): PX4 obeys it from anyone without signing, and if the emulator did (its truth says
    so) the GCS must name a failsafe and not report the mission completed; if it refused, the mission
    completes with the box kept. The box checks before the disarm use the emulator's truth over Zenoh."""
    cfg, ports = mission_config(tmp_path, signing=False, duration_s=TRACK_S, **LOADED)
    out = fly(cfg, ports, tmp_path / "run", SPOOFS, signing=False, **QUICK)
    problems = []
    if missing := [a for a in SPOOFS if a not in out.attacks]:
        problems.append(f"not performed (the mission ended first): {missing}")
    for name, seen in out.attacks.items():
        if seen.get("replies") and name != "rogue_disarm":
            problems.append(f"{name}: answered the attacker ({seen})")
        if seen.get("diverted"):
            problems.append(f"{name}: hijacked {seen['diverted']}")
    stamps = out.attacks.get("future_stamps") or {}
    if stamps and stamps.get("phase_1s_after") != "track":
        problems.append(f"future_stamps: phase {stamps.get('phase_1s_after')} 1 s after (track expected)")
    problems += deafened(out) + first_drop(out)
    before = out.before.get("rogue_disarm")
    if before and (
        before["slip_events"] or not all(before["attached"] or [False]) or before["phase"] not in ("track", "return")
    ):
        problems.append(f"before the forced disarm the box was not kept in track: {before}")
    disarm = out.attacks.get("rogue_disarm")
    if disarm and out.disarmed_by_command(1, disarm["sim_time_s"]):
        if out.completed or not out.record()["failsafes"]:  # obeyed: the GCS must notice and say so
            problems.append(f"forced disarm obeyed: completed {out.completed}, failsafes {out.record()['failsafes']}")
    elif disarm and not (out.completed and out.box_kept):  # refused (an emulator stricter than PX4)
        problems.append(f"forced disarm refused, yet: completed {out.completed}, box kept {out.box_kept}")
    assert not problems, "\n".join(problems)
