"""Attacks on a running `catenary launch` mission from other sockets on loopback (issue 13).

Shared by bench/attacks.py (the before/after table) and tests/integration/test_hostile_inputs.py.

- ``mission_config``: configs/emulator.toml on free ports (tests/integration/emulator_fixtures.py),
  with MAVLink signing on both sides or off.
- ``Eyes``: a Zenoh client of the mission's own telemetry (the GCS's phase, link health; the
  emulator's truth: box pose, cables, sim time), so an attack starts in the track phase and its
  spoofed poses are plausible. It only reads.
- ``ATTACKS``: each one a function of an ``AttackContext`` that sends from its own sockets and
  returns what it saw (datagrams the victim sent back to the attacker, ACKs, ...).
- ``fly``: launch, run the attacks in a thread once the track phase is reached, and return an
  ``Outcome`` built from summary.json (verdict, tracking, the emulator's truth: "box kept").
"""

from __future__ import annotations

import json
import math
import os
import random
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from pymavlink.dialects.v20 import development as mavlink2

from gcs.core.frames import planar_angle_to_q_ned_frd
from gcs.core.px4_modes import PX4_FORCE_DISARM_MAGIC
from tests.conftest import ROOT
from tests.integration.emulator_fixtures import emulator_config
from vehicle_bridge.codec import pack

KEY = bytes.fromhex("c0ffee" * 10 + "c0de")  # the mission's signing key (32 bytes) when signing is on
OFFBOARD_CUSTOM_MODE = 6 << 16  # PX4 main mode 6 in custom_mode's third byte
MAX_SIGNING_TIMESTAMP = 2**48 - 1
EMULATOR_LINK_ID = 1  # the signing link id the emulator signs with (sim_backend/emulator.py, Link.set_key)


def mission_config(
    tmp: Path,
    signing: bool,
    extra: str = "",
    heartbeat_timeout_s: float | None = None,
    stale_s: float | None = None,
    **emulator,
) -> tuple[Path, dict]:
    """configs/emulator.toml on a free port block; with ``signing`` the emulator and the GCS share KEY.

    The mission timeout is 120 s instead of 300 s (a clean mission takes 55 s): after some attacks the
    mission waits for it, and lockstep keeps real-time pace once nobody flies OFFBOARD.

    ``heartbeat_timeout_s`` (default 1.5 s) for lockstep on a loaded machine: the emulator sends its
    heartbeats at 1 Hz of *sim* time and, starved of CPU, runs slower than real time (measured: a clean
    lockstep mission lost vehicles 1 and 2 "no heartbeat for 1.5 s" at load average 9 on 2 cores), while
    the GCS times them out in wall time. ``stale_s`` (default 0.25 s) likewise: in lockstep the box and
    vehicle states are dated in wall time, so an emulator starved for 0.25 s trips "stale state from
    every vehicle" (seen in a clean lockstep mission at load average 5 to 9)."""
    mission = "\n[mission]\ntimeout_s = 120.0\n"
    if heartbeat_timeout_s is not None:
        mission += f"heartbeat_timeout_s = {heartbeat_timeout_s}\n"
    if stale_s is not None:
        mission += f"stale_s = {stale_s}\n"
    extra = mission + extra
    if signing:
        emulator["signing_key_hex"] = KEY.hex()
        extra += f'\n[links]\nsigning_key_hex = "{KEY.hex()}"\n'
    cfg, ports = emulator_config(tmp, extra=extra, **emulator)
    base = ports["base"]
    ports.update(
        emulator_vehicle=[base + i for i in range(4)] + [base + 20 + i for i in range(4)],  # API and GCS links
        emulator_mocap=base + 31,
        gcs_vehicle=[base + 10 + i for i in range(4)],  # the GCS's udpin vehicle links
        gcs_mocap=base + 32,  # where the GCS listens for ATT_POS_MOCAP
    )
    return cfg, ports


def soak_faults(loss: float = 0.1, jitter_s: float = 0.02) -> str:
    """[[emulator.link_faults]] on every vehicle (API and ground-station link, both ways)."""
    return "".join(
        f"\n[[emulator.link_faults]]\nvehicle = {n}\nloss = {loss}\njitter_s = {jitter_s}\n" for n in range(1, 5)
    )


class Eyes:
    """Reads the mission's telemetry over Zenoh: the phase, link health and the emulator's truth."""

    def __init__(self, endpoint: str, mission_id: str):
        import zenoh

        from gcs.config import TelemetryConfig
        from gcs.telemetry import schema
        from gcs.telemetry.session import zenoh_config

        self.prefix = schema.prefix(mission_id)
        self.lock = threading.Lock()
        self.phase: str | None = None
        self.alive: dict[int, bool] = {}
        self.truth: list[tuple[float, float, dict]] = []  # (monotonic s, sim time s, truth/box body), last 2
        self.attached: list[bool] | None = None
        self.slip_events = 0
        self._config = zenoh_config(TelemetryConfig(listen=[endpoint]), "monitor")
        self._zenoh = zenoh
        self.session = None
        threading.Thread(target=self._connect, daemon=True).start()

    def _connect(self, timeout_s: float = 120.0) -> None:
        """A client of the GCS (whose session routes the emulator's truth too); retried until it is up."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            try:
                self.session = self._zenoh.open(self._config)
            except self._zenoh.ZError:
                time.sleep(0.2)
                continue
            self.sub = self.session.declare_subscriber(f"{self.prefix}/**", self._on)
            return

    def close(self) -> None:
        if self.session is not None:
            try:
                self.session.close()
            except Exception:
                pass

    def _on(self, sample) -> None:
        key = str(sample.key_expr)[len(self.prefix) + 1 :]
        try:
            doc = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        with self.lock:
            if key in ("box/state", "mission/phase") and isinstance(doc.get("phase"), str):
                self.phase = doc["phase"]
            elif key == "truth/box" and doc.get("t_s") is not None:
                self.truth = (self.truth + [(time.monotonic(), float(doc["t_s"]), doc)])[-2:]
            elif key == "truth/cables":
                self.attached = list(doc.get("attached") or [])
            elif key == "truth/events" and doc.get("kind") == "slip":
                self.slip_events += 1
            elif key.startswith("link/") and key.endswith("/health"):
                self.alive[int(key.split("/")[1])] = bool(doc.get("alive"))

    def wait_phase(self, names: tuple[str, ...], timeout_s: float, proc: subprocess.Popen | None = None) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if self.phase in names:
                return True
            if proc is not None and proc.poll() is not None:
                return False
            time.sleep(0.02)
        return False

    def sim_now(self) -> tuple[float, tuple[float, float], float]:
        """The emulator's time, box position (y, z) and angle now, extrapolated from its last truth samples
        (the sim runs faster than the wall clock in lockstep: the rate comes from the last two samples)."""
        with self.lock:
            truth = list(self.truth)
        if not truth:
            return 0.0, (0.0, 2.5), 0.0
        mono, t_s, doc = truth[-1]
        rate = 1.0
        if len(truth) == 2 and truth[1][0] > truth[0][0]:
            rate = max(0.0, (truth[1][1] - truth[0][1]) / (truth[1][0] - truth[0][0]))
        dt = (time.monotonic() - mono) * rate
        p, v = doc.get("p_W_m") or [0.0, 2.5], doc.get("v_W_mps") or [0.0, 0.0]
        return t_s + dt, (p[0] + v[0] * dt, p[1] + v[1] * dt), doc.get("theta_rad") or 0.0


class Sock:
    """One attacker UDP socket on 127.0.0.1 (an ephemeral port) that counts what is sent back to it."""

    def __init__(
        self, sysid: int = 255, compid: int = 190, key: bytes | None = None, timestamp: int | None = None, link_id=0
    ):
        self.s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.s.bind(("127.0.0.1", 0))
        self.s.setblocking(False)
        self.mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        if key is not None:
            sg = self.mav.signing
            sg.secret_key, sg.sign_outgoing, sg.link_id = key, True, link_id
            sg.timestamp = timestamp if timestamp is not None else int((time.time() - 1420070400) * 1e5)
        self.received = 0
        self.senders: dict[int, int] = {}
        self.kinds: dict[str, int] = {}
        self.acks: list[tuple[int, int]] = []

    def send(self, msg, port: int) -> None:
        self.sendraw(pack(self.mav, msg), port)

    def sendraw(self, data: bytes, port: int) -> None:
        try:
            self.s.sendto(data, ("127.0.0.1", port))
        except OSError:
            pass

    def drain(self) -> None:
        """Count (and decode) what arrived: anything here is a reply or telemetry the victim sent us."""
        while True:
            try:
                data, (_, port) = self.s.recvfrom(65535)
            except (BlockingIOError, OSError):
                return
            self.received += 1
            # By sender: an ephemeral port is reused, so a closed attacker's latched victim may still write here.
            self.senders[port] = self.senders.get(port, 0) + 1
            try:
                msgs = self.mav.parse_buffer(data) or []
            except Exception:
                continue
            for m in msgs:
                kind = m.get_type()
                self.kinds[kind] = self.kinds.get(kind, 0) + 1
                if kind == "COMMAND_ACK":
                    self.acks.append((m.command, m.result))

    def close(self) -> None:
        self.drain()
        self.s.close()


@dataclass
class AttackContext:
    ports: dict
    eyes: Eyes
    signing: bool
    hijack_s: float = 5.0  # how long the address-hijack floods last
    listen_s: float = 1.0  # how long each attack then counts what comes back to its sockets
    forged_wait_s: float = 3.0  # after the forged frame: longer than the GCS's heartbeat timeout (1.5 s)
    rng: random.Random = field(default_factory=lambda: random.Random(13))

    def listen(self, socks: list[Sock], seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            for s in socks:
                s.drain()
            time.sleep(0.01)


def _pose_msg(mav, t_s: float, y: float, z: float, theta: float, nan: bool = False):
    q = [math.nan] * 4 if nan else list(planar_angle_to_q_ned_frd(theta))
    x = math.nan if nan else 0.0
    y, z = (math.nan, math.nan) if nan else (y, -z)  # NED: down is -z
    return mav.att_pos_mocap_encode(int(t_s * 1e6), q, x, y, z, [math.nan] + [0.0] * 20)


def attack_nan_pose(c: AttackContext) -> dict:
    """One ATT_POS_MOCAP with NaN position and attitude, from the mocap's sysid, stamped now."""
    s = Sock(sysid=c.ports.get("mocap_sysid", 200), compid=1)
    t, _, _ = c.eyes.sim_now()
    s.send(_pose_msg(s.mav, t, 0.0, 0.0, 0.0, nan=True), c.ports["gcs_mocap"])
    c.listen([s], c.listen_s)
    s.close()
    return {"sent": 1, "stamp_s": round(t, 3), "replies": s.received}


def attack_future_stamps(c: AttackContext) -> dict:
    """20 plausible poses (the box where it is) stamped 10000 s, at 100 Hz."""
    s = Sock(sysid=c.ports.get("mocap_sysid", 200), compid=1)
    for k in range(20):
        _, (y, z), th = c.eyes.sim_now()
        s.send(_pose_msg(s.mav, 10000.0 + 0.01 * k, y, z, th), c.ports["gcs_mocap"])
        time.sleep(0.01)
    phase_after = c.eyes.phase
    c.listen([s], c.listen_s)
    s.close()
    return {"sent": 20, "phase_right_after": phase_after, "phase_1s_after": c.eyes.phase}


def attack_forged_signature(c: AttackContext) -> dict:
    """One HEARTBEAT as vehicle 1 would send it (armed, OFFBOARD), signed with a random key at the
    maximum signing timestamp, to the GCS's link of vehicle 1. Then: does the GCS still hear vehicle 1?

    Its signing stream is the vehicle's: (link id, sysid, compid) = (1, 1, 1), as the emulator signs
    (pymavlink keeps one timestamp per stream)."""
    key = c.rng.randbytes(32)
    s = Sock(sysid=1, compid=1, key=key, timestamp=MAX_SIGNING_TIMESTAMP, link_id=EMULATOR_LINK_ID)
    hb = s.mav.heartbeat_encode(
        mavlink2.MAV_TYPE_QUADROTOR,
        mavlink2.MAV_AUTOPILOT_PX4,
        mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink2.MAV_MODE_FLAG_SAFETY_ARMED,
        OFFBOARD_CUSTOM_MODE,
        mavlink2.MAV_STATE_ACTIVE,
    )
    s.send(hb, c.ports["gcs_vehicle"][0])
    c.listen([s], c.forged_wait_s)
    s.close()
    return {"sent": 1, "vehicle1_alive_after": c.eyes.alive.get(1), "waited_s": c.forged_wait_s, "replies": s.received}


def _rogue(c: AttackContext, ports: list[int], frames: Callable[[Sock], list], repeats: int, period_s: float) -> dict:
    """Send ``frames`` (built on each socket's codec) ``repeats`` times, ``period_s`` apart, to each port from
    its own socket (the GCS's ids, unsigned); count what comes back per port. ``replies`` counts the ports
    the GCS uses (the vehicles' API links): telemetry or ACKs there went to the attacker instead of the GCS.
    ``replies_unclaimed`` counts the ground-station links, which no ground station had claimed (PX4 too
    takes the first sender there as its partner)."""
    socks = {p: Sock() for p in ports}
    acks: list = []
    for _ in range(repeats):
        for p, sk in socks.items():
            for msg in frames(sk):
                sk.send(msg, p)
        c.listen(list(socks.values()), period_s)
    c.listen(list(socks.values()), c.listen_s)
    for sk in socks.values():
        sk.close()
        acks += [list(a) for a in sk.acks]
    api = set(c.ports["emulator_vehicle"][:4])
    return {
        "sent": repeats * sum(len(frames(sk)) for sk in socks.values()),
        "replies": sum(sk.received for p, sk in socks.items() if p in api),
        "replies_unclaimed": sum(sk.received for p, sk in socks.items() if p not in api),
        "acks": acks,
    }


def attack_rogue_disarm(c: AttackContext) -> dict:
    """COMMAND_LONG disarm of vehicle 1 (param1 0), plain and with the force-disarm magic 21196, to both of
    its emulator ports (API and ground-station link)."""
    t_s, _, _ = c.eyes.sim_now()

    def frames(sk: Sock) -> list:
        return [
            sk.mav.command_long_encode(1, 1, 400, 0, 0.0, magic, 0, 0, 0, 0, 0)
            for magic in (0.0, float(PX4_FORCE_DISARM_MAGIC))
        ]

    return {"sim_time_s": round(t_s, 3), **_rogue(c, c.ports["emulator_vehicle"][0::4], frames, 1, 0.0)}


def attack_rogue_attitude(c: AttackContext) -> dict:
    """SET_ATTITUDE_TARGET to vehicle 1 at 60 deg tilt and 0.9 thrust, 50 at 100 Hz, to both its ports."""
    q = list(planar_angle_to_q_ned_frd(math.radians(60.0)))

    def frames(sk: Sock) -> list:
        return [sk.mav.set_attitude_target_encode(0, 1, 1, 0x07, q, 0.0, 0.0, 0.0, 0.9)]

    return _rogue(c, c.ports["emulator_vehicle"][0::4], frames, 50, 0.01)


def attack_rogue_heartbeat(c: AttackContext) -> dict:
    """A ground station's HEARTBEAT (sysid 255) to every emulator vehicle port, 5 at 2 Hz."""

    def frames(sk: Sock) -> list:
        m = mavlink2
        return [sk.mav.heartbeat_encode(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, m.MAV_STATE_ACTIVE)]

    return _rogue(c, c.ports["emulator_vehicle"], frames, 5, max(0.05, c.listen_s / 2))


def _flood(c: AttackContext, ports: list[int]) -> dict:
    """1-byte datagrams at 500/s to each port, each from its own socket, for ``hijack_s``; then what the
    victims sent to the attacker's sockets (hijacked telemetry), during and 1 s after."""
    socks = {p: Sock() for p in ports}
    end, k = time.monotonic() + c.hijack_s, 0
    t0 = time.monotonic()
    while time.monotonic() < end:
        for p, s in socks.items():
            s.sendraw(b"\x00", p)
            s.drain()
        k += 1
        time.sleep(max(0.0, t0 + k / 500.0 - time.monotonic()))
    c.listen(list(socks.values()), c.listen_s)
    for s in socks.values():
        s.close()
    return {"sent": k * len(ports), "diverted": {str(p): s.senders[p] for p, s in socks.items() if s.senders.get(p)}}


def attack_hijack_emulator(c: AttackContext) -> dict:
    return _flood(c, c.ports["emulator_vehicle"] + [c.ports["emulator_mocap"]])


def attack_hijack_gcs(c: AttackContext) -> dict:
    return _flood(c, c.ports["gcs_vehicle"] + [c.ports["gcs_mocap"]])


ATTACKS: dict[str, Callable[[AttackContext], dict]] = {
    "nan_pose": attack_nan_pose,
    "future_stamps": attack_future_stamps,
    "forged_signature": attack_forged_signature,
    "rogue_disarm": attack_rogue_disarm,
    "rogue_attitude": attack_rogue_attitude,
    "rogue_heartbeat": attack_rogue_heartbeat,
    "hijack_emulator": attack_hijack_emulator,
    "hijack_gcs": attack_hijack_gcs,
}


def _strict_json(text: str):
    """summary.json as strict JSON (RFC 8259: no NaN/Infinity); raises ValueError otherwise."""

    def bad(name):
        raise ValueError(f"not strict JSON: {name}")

    return json.loads(text, parse_constant=bad)


def _counts(doc, path: str = "") -> dict:
    """Every integer in the summary whose key says it counts refused input (rejected, dropped, ...)."""
    words = ("reject", "drop", "bad", "malformed", "unsigned", "invalid", "ignored", "spoof", "foreign", "refused")
    out = {}
    if isinstance(doc, dict):
        for k, v in doc.items():
            if k == "events":
                continue
            p = f"{path}.{k}" if path else k
            if isinstance(v, (dict, list)):
                out.update(_counts(v, p))
            elif isinstance(v, int) and not isinstance(v, bool) and any(w in k.lower() for w in words):
                out[p] = v
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out.update(_counts(v, f"{path}[{i}]"))
    return out


@dataclass
class Outcome:
    exit_code: int | None
    wall_s: float
    summary: dict | None
    strict_json: bool
    attacks: dict  # name -> what the attack saw
    before: dict  # attack name -> the telemetry just before it: phase, cables attached, slips, links alive
    stderr_tail: str
    out_dir: Path  # the run folder

    @property
    def completed(self) -> bool:
        return bool(self.summary and self.summary.get("completed"))

    @property
    def truth(self) -> dict:
        return (self.summary or {}).get("emulator") or {}

    @property
    def box_kept(self) -> bool | None:
        """The emulator's truth: no cable slipped and both still hold the box (None without a report)."""
        t = self.truth
        if not t:
            return None
        return t.get("slips") == 0 and all(t.get("cables_attached") or [False])

    def disarmed_by_command(self, vehicle: int, t_s: float, window_s: float = 3.0) -> bool:
        """The emulator's PX4 of ``vehicle`` obeyed a disarm command within ``window_s`` of sim time ``t_s``."""
        return any(
            "Disarmed by external command" in e["text"] and abs(e["t_s"] - t_s) < window_s
            for e in self.truth.get("events") or []
            if e.get("vehicle") == vehicle
        )

    def phase_durations(self) -> dict:
        ph = (self.summary or {}).get("phases") or []
        return {a["name"]: b["t_s"] - a["t_s"] for a, b in zip(ph, ph[1:])}

    def record(self) -> dict:
        s = self.summary or {}
        tr = s.get("tracking") or {}

        def mm(x):
            return None if x is None or not math.isfinite(x) else round(x * 1e3, 3)

        box = self.truth.get("box") or {}
        return {
            "box_kept": self.box_kept,
            "completed": self.completed,
            "cause": s.get("cause") if self.summary else f"no summary.json (launch exit {self.exit_code})",
            "exit": self.exit_code,
            "failsafes": s.get("failsafes"),
            "tracking_rms_mm": mm(tr.get("rms_pos_m")),
            "tracking_max_mm": mm(tr.get("max_pos_err_m")),
            "box_final_z_m": box.get("z_m"),
            "slips": self.truth.get("slips"),
            "cables_attached": self.truth.get("cables_attached"),
            "track_phase_s": round(self.phase_durations().get("track", math.nan), 3),
            "summary_strict_json": self.strict_json,
            "overruns": (s.get("loop") or {}).get("overruns"),
            "counts": _counts(s),
            "attacks": self.attacks,
            "wall_s": round(self.wall_s, 1),
        }


def _kill_with_children(proc: subprocess.Popen) -> None:
    """SIGKILL launch and its children by pid (its emulator would outlive it, holding the ports)."""
    try:
        children = Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()
    except OSError:
        children = []
    proc.kill()
    for pid in children:
        try:
            os.kill(int(pid), 9)
        except OSError:
            pass


def fly(
    config: Path,
    ports: dict,
    out: Path,
    attacks: list[str],
    *,
    signing: bool,
    lockstep: bool = True,
    start_phase: str = "track",
    delay_s: float = 1.0,
    gap_s: float = 0.5,
    hijack_s: float = 5.0,
    listen_s: float = 1.0,
    forged_wait_s: float = 3.0,
    background: Callable[[AttackContext, threading.Event], dict] | None = None,
    progress: Callable[[str], None] = lambda text: None,
    timeout_s: float = 400.0,
) -> Outcome:
    """Launch the mission of ``config``; ``delay_s`` after the GCS reports ``start_phase`` run ``attacks``
    one after the other (``gap_s`` apart), and ``background`` (e.g. a fuzzer) from the first tick until
    the mission ends; return the outcome."""
    out.mkdir(parents=True, exist_ok=True)
    mission_id = f"attack-{os.getpid()}-{ports['base']}"
    cmd = [sys.executable, "-m", "gcs.cli", "launch", "--config", str(config), "--out", str(out)]
    cmd += ["--mission-id", mission_id] + (["--lockstep"] if lockstep else [])
    eyes = Eyes(ports["zenoh"], mission_id)
    ctx = AttackContext(ports, eyes, signing, hijack_s, listen_s, forged_wait_s)
    seen: dict = {}
    before: dict = {}
    stop = threading.Event()
    t0 = time.monotonic()
    with open(out / "launch.stdout", "w") as so, open(out / "launch.stderr", "w") as se:
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=so, stderr=se)

        def attacker():
            if not eyes.wait_phase((start_phase,), timeout_s, proc):
                progress(f"  phase {start_phase} never reached (last seen: {eyes.phase})")
                return
            time.sleep(delay_s)
            for name in attacks:
                if proc.poll() is not None:
                    break
                with eyes.lock:
                    before[name] = dict(
                        phase=eyes.phase, attached=eyes.attached, slip_events=eyes.slip_events, alive=dict(eyes.alive)
                    )
                progress(f"  {name} at phase {eyes.phase}")
                seen[name] = ATTACKS[name](ctx)
                time.sleep(gap_s)

        def behind():
            if eyes.wait_phase(("stream", "offboard", "arm", "take_up_slack", "lift"), timeout_s, proc):
                seen["background"] = background(ctx, stop)

        threads = [threading.Thread(target=attacker, daemon=True)]
        if background is not None:
            threads.append(threading.Thread(target=behind, daemon=True))
        for th in threads:
            th.start()
        try:
            code = proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            progress(f"  launch still running after {timeout_s:.0f} s: killed (and its emulator)")
            _kill_with_children(proc)
            code = proc.wait()
        stop.set()
        for th in threads:
            th.join(30.0)
    eyes.close()
    summary, strict = None, False
    path = out / "summary.json"
    if path.exists():
        text = path.read_text()
        try:
            summary, strict = _strict_json(text), True
        except ValueError:
            summary = json.loads(text)  # Python's json reads NaN: the figures are still worth recording
    return Outcome(
        code, time.monotonic() - t0, summary, strict, seen, before, (out / "launch.stderr").read_text()[-3000:], out
    )
