"""The emulator's PX4 model against real PX4: one scripted scenario, run against a PX4 v1.16 SITL
instance (SIH quadrotor, ../shared/px4-sitl) and against the emulator, judged row by row.

Each row is one behaviour (a command's answer, a heartbeat's base_mode / mode / system_status, a
STATUSTEXT, a timing); a row matches when both give the same value (or both satisfy the row's bounds,
for timings and speeds). The table is printed (``-s`` shows it) and every row must match. PX4 runs as
instance 5-7 (whichever is free: 0-3 belong to other users of this machine) in its own working folder
and is stopped (SIGTERM, then SIGKILL) whatever happens. Skipped if the SITL folder is missing.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import struct
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from tests.integration.emulator_fixtures import MavClient, _free, emulator_config, running_emulator

pytestmark = pytest.mark.slow

SITL = Path(os.environ.get("PX4_SITL_DIR", "/work/shared/px4-sitl"))
INSTANCES = (5, 6, 7)
READY_TEXT = "Ready for takeoff!"
BOOT_TIMEOUT_S = 40.0
POSITION_ONLY = 0b110111111000  # SET_POSITION_TARGET_LOCAL_NED: x, y, z used
CLIMB_M = 2.5
CLIMB_AT_LAND_MPS = 0.5  # the climb speed at which the scenario commands Land
PARAMS = ("COM_OBL_RC_ACT", "COM_OF_LOSS_T", "COM_DISARM_PRFLT", "COM_DISARM_LAND", "MIS_TAKEOFF_ALT")
PARAMS += ("MPC_Z_VEL_MAX_DN", "MPC_LAND_SPEED", "MPC_LAND_CRWL", "MPC_THR_HOVER")
HOLD, OFFBOARD, LAND, POSCTL = (4 << 16) | (3 << 24), 6 << 16, (4 << 16) | (6 << 24), 3 << 16
MODE_NAMES = {HOLD: "HOLD", OFFBOARD: "OFFBOARD", LAND: "LAND", POSCTL: "POSCTL"}
RC = mavlink2.MAV_SYS_STATUS_SENSOR_RC_RECEIVER


# -- a PX4 SITL instance ---------------------------------------------------------------------------
def _free_instance() -> int | None:
    for i in INSTANCES:
        if not Path(f"/tmp/px4_lock-{i}").exists() and _free(14540 + i) and _free(14580 + i) and _free(18570 + i):
            return i
    return None


@contextlib.contextmanager
def px4_sitl(work: Path):
    """One SIH instance in ``work``; yields its instance number once it says it is ready for takeoff."""
    if not (SITL / "bin/px4").exists():
        pytest.skip(f"PX4 SITL not found at {SITL} (set PX4_SITL_DIR)")
    instance = _free_instance()
    if instance is None:
        pytest.skip(f"PX4 instances {INSTANCES} all busy (/tmp/px4_lock-N or their ports)")
    bin_dir, run_dir = work / "bin", work / f"px4-{instance}"
    run_dir.mkdir(parents=True)
    # PX4 finds its px4-<module> commands beside the binary it was started as: links in a writable folder.
    subprocess.run(["sh", str(SITL / "links.sh"), str(bin_dir)], check=True, capture_output=True)
    env = dict(os.environ, PX4_SYS_AUTOSTART="10040", PX4_SIMULATOR="sihsim", PX4_SIM_MODEL="sihsim_quadx")
    log_path = run_dir / "px4.log"
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(
            [str(bin_dir / "px4"), "-i", str(instance), "-d", str(SITL / "etc")],
            cwd=run_dir,
            env=env,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    try:
        deadline = time.monotonic() + BOOT_TIMEOUT_S
        while READY_TEXT not in log_path.read_text(errors="replace"):
            if proc.poll() is not None or time.monotonic() > deadline:
                tail = log_path.read_text(errors="replace").strip().splitlines()[-5:]
                pytest.fail(f"PX4 instance {instance} did not get ready: {tail}")
            time.sleep(0.2)
        yield instance
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5)


# -- one peer's view of a vehicle ------------------------------------------------------------------
@dataclass
class Session:
    """A MAVLink peer of one vehicle that records what it hears: heartbeats, texts, landed states, heights."""

    client: MavClient
    sysid: int
    t0: float = field(default_factory=time.monotonic)
    streaming: bool = False
    target_NED: tuple[float, float, float] = (0.0, 0.0, 0.0)
    heartbeats: list[tuple[float, int, int, int]] = field(default_factory=list)
    current_modes: list[tuple[float, int, int, int]] = field(default_factory=list)  # t, standard, custom, intended
    texts: list[tuple[float, int, str]] = field(default_factory=list)
    landed_states: list[int] = field(default_factory=list)
    heights: list[tuple[float, float, float]] = field(default_factory=list)  # t, height, descent speed
    acks: list[tuple[float, int, int]] = field(default_factory=list)
    ftp: list[bytes] = field(default_factory=list)
    params: dict[str, float] = field(default_factory=dict)
    sys_status: tuple[int, int, int] | None = None
    ned: tuple[float, float, float] | None = None
    ground_down_m: float = 0.0
    last_setpoint_s: float = -math.inf
    _chunks: dict[int, list[str]] = field(default_factory=dict)
    _next_hb: float = 0.0
    _next_sp: float = 0.0

    def now(self) -> float:
        return time.monotonic() - self.t0

    def height_m(self) -> float:
        return self.ground_down_m - self.ned[2] if self.ned else math.nan

    def pump(self, seconds: float, until=None) -> bool:
        """Listen (and send heartbeats and, while streaming, setpoints at 20 Hz) for ``seconds`` or until
        ``until()`` holds; True if it did."""
        end = self.now() + seconds
        while self.now() < end:
            now, mav = self.now(), self.client.mav
            if now >= self._next_hb:
                self._next_hb = now + 1.0
                self.client.send(mav.heartbeat_encode(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 4))
            if self.streaming and now >= self._next_sp:
                self._next_sp, self.last_setpoint_s = now + 0.05, now
                x, y, z = self.target_NED
                self.client.send(
                    mav.set_position_target_local_ned_encode(
                        0, self.sysid, 1, mavlink2.MAV_FRAME_LOCAL_NED, POSITION_ONLY, x, y, z, 0, 0, 0, 0, 0, 0, 0, 0
                    )
                )
            for msg in self.client.recv(0.01):
                self._record(msg)
            if until is not None and until():
                return True
        return False

    def _record(self, m) -> None:
        kind, t = m.get_type(), self.now()
        if m.get_srcSystem() != self.sysid or m.get_srcComponent() != 1:
            return
        if kind == "HEARTBEAT":
            self.heartbeats.append((t, m.base_mode, m.custom_mode, m.system_status))
        elif kind == "CURRENT_MODE":
            self.current_modes.append((t, m.standard_mode, m.custom_mode, m.intended_custom_mode))
        elif kind == "STATUSTEXT":
            text = m.text if isinstance(m.text, str) else m.text.decode(errors="replace")
            if m.id == 0:
                self.texts.append((t, m.severity, text.strip()))
            else:  # chunked: the last chunk is the one shorter than the field
                self._chunks.setdefault(m.id, []).append(text)
                if len(m.text) < 50:
                    self.texts.append((t, m.severity, "".join(self._chunks.pop(m.id)).strip()))
        elif kind == "COMMAND_ACK":
            self.acks.append((t, m.command, m.result))
        elif kind == "LOCAL_POSITION_NED":
            self.ned = (m.x, m.y, m.z)
            self.heights.append((t, self.height_m(), m.vz))
        elif kind == "EXTENDED_SYS_STATE":
            if not self.landed_states or self.landed_states[-1] != m.landed_state:
                self.landed_states.append(m.landed_state)
        elif kind == "SYS_STATUS":
            present, enabled = m.onboard_control_sensors_present, m.onboard_control_sensors_enabled
            self.sys_status = (present, enabled, m.onboard_control_sensors_health)
        elif kind == "PARAM_VALUE":
            name = m.param_id if isinstance(m.param_id, str) else m.param_id.decode()
            value = m.param_value
            if m.param_type == mavlink2.MAV_PARAM_TYPE_INT32:
                value = struct.unpack("<i", struct.pack("<f", value))[0]
            self.params[name] = value
        elif kind == "FILE_TRANSFER_PROTOCOL":
            self.ftp.append(bytes(m.payload))

    def command(self, cmd: int, *params: float) -> int | None:
        """COMMAND_LONG; the last COMMAND_ACK within 0.2 s of the first (PX4 v1.16 may ACK a DO_SET_MODE
        twice: ACCEPTED, then its real answer)."""
        start = self.now()
        p = list(params) + [math.nan] * (7 - len(params))
        self.client.send(self.client.mav.command_long_encode(self.sysid, 1, cmd, 0, *p))
        mine = lambda: [r for t, c, r in self.acks if c == cmd and t >= start]  # noqa: E731
        if not self.pump(2.0, lambda: mine()):
            return None
        self.pump(0.2)
        return mine()[-1]

    def text_since(self, start: float, prefix: str) -> tuple[float, int, str] | None:
        return next((x for x in self.texts if x[0] >= start and x[2].startswith(prefix)), None)

    def wait_text(self, start: float, prefix: str, seconds: float) -> tuple[float, int, str] | None:
        self.pump(seconds, lambda: self.text_since(start, prefix) is not None)
        return self.text_since(start, prefix)

    def heartbeat_after(self, start: float, seconds: float = 2.5) -> tuple[int, str, int] | None:
        """The first heartbeat heard after ``start``, as (base_mode, mode name, system_status)."""
        after = lambda: [h for h in self.heartbeats if h[0] > start]  # noqa: E731
        self.pump(seconds, lambda: after())
        hb = after()
        if not hb:
            return None
        _, base, mode, status = hb[0]
        return base, MODE_NAMES.get(mode, hex(mode)), status

    def heartbeat_until(self, cond, seconds: float) -> float | None:
        """Time of the first heartbeat from now on whose (base_mode, mode, status) satisfies ``cond``."""
        start = self.now()
        found = lambda: next((h[0] for h in self.heartbeats if h[0] >= start and cond(h)), None)  # noqa: E731
        self.pump(seconds, lambda: found() is not None)
        return found()

    def current_mode_after(self, start: float, seconds: float = 1.0) -> tuple[int, str, str] | None:
        """The first CURRENT_MODE heard after ``start``: (standard_mode, mode name, intended mode name)."""
        after = lambda: [c for c in self.current_modes if c[0] > start]  # noqa: E731
        self.pump(seconds, lambda: after())
        cm = after()
        if not cm:
            return None
        _, standard, mode, intended = cm[0]
        return standard, MODE_NAMES.get(mode, hex(mode)), MODE_NAMES.get(intended, hex(intended))

    def current_mode_rate(self, seconds: float) -> float:
        start = self.now()
        self.pump(seconds)
        return len([c for c in self.current_modes if c[0] > start]) / seconds

    def param(self, name: str) -> float | None:
        self.params.pop(name, None)
        self.client.send(self.client.mav.param_request_read_encode(self.sysid, 1, name.encode(), -1))
        self.pump(1.0, lambda: name in self.params)
        return self.params.get(name)

    def ftp_open(self, path: bytes) -> tuple[int, int, int]:
        """MAVLink FTP OpenFileRO: the reply's (opcode, request opcode, first data byte = error code)."""
        payload = bytearray(251)
        payload[0:2], payload[3], payload[4] = (7).to_bytes(2, "little"), 4, len(path)
        payload[12 : 12 + len(path)] = path
        self.ftp.clear()
        self.client.send(self.client.mav.file_transfer_protocol_encode(0, self.sysid, 1, list(payload)))
        self.pump(2.0, lambda: bool(self.ftp))
        return (self.ftp[0][3], self.ftp[0][5], self.ftp[0][12]) if self.ftp else (-1, -1, -1)


def speed_between(s: Session, start: float, low_m: float, high_m: float) -> float:
    """Mean descent speed while the height went from ``high_m`` to ``low_m`` (after ``start``)."""
    pts = [(t, h) for t, h, _ in s.heights if t >= start]
    t_high = next((t for t, h in pts if h <= high_m), None)
    t_low = next((t for t, h in pts if h <= low_m), None)
    if t_high is None or t_low is None or t_low <= t_high:
        return math.nan
    return (high_m - low_m) / (t_low - t_high)


def crawl_speed(s: Session, start: float) -> float:
    """Mean descent speed (LOCAL_POSITION_NED vz) 1.5-0.3 s before touchdown, the first time after
    ``start`` (and after the fast part) that it drops below 0.08 m/s. Heights are not used: PX4's
    estimated ground is 0.2-0.55 m off, its range finder is not."""
    pts = [(t, vz) for t, _, vz in s.heights if t >= start]
    fast = next((t for t, vz in pts if vz > 0.45), None)
    touchdown = next((t for t, vz in pts if fast is not None and t > fast and vz < 0.08), None)
    if touchdown is None:
        return math.nan
    window = [vz for t, vz in pts if touchdown - 1.5 <= t <= touchdown - 0.3]
    return sum(window) / len(window) if window else math.nan


# -- the scenario ----------------------------------------------------------------------------------
def scenario(s: Session) -> dict[str, object]:
    """What one vehicle does; the same script for PX4 and the emulator. Returns one value per row."""
    out: dict[str, object] = {}
    s.pump(10.0, lambda: s.ned is not None and s.sys_status is not None and len(s.heartbeats) >= 2)
    s.pump(0.5)
    s.ground_down_m = s.ned[2]
    s.target_NED = (s.ned[0], s.ned[1], s.ned[2] - CLIMB_M)
    out["heartbeat at boot (base_mode, mode, system_status)"] = s.heartbeat_after(s.now())
    present, enabled, health = s.sys_status
    out["SYS_STATUS RC receiver bit (enabled, present, healthy)"] = (
        bool(enabled & RC),
        bool(present & RC),
        bool(health & RC),
    )
    out["SET_MESSAGE_INTERVAL HEARTBEAT 10 Hz"] = s.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 100000)
    out["SET_MESSAGE_INTERVAL HEARTBEAT default"] = s.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 0)
    out["SET_MESSAGE_INTERVAL CURRENT_MODE 10 Hz"] = s.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 436, 100000)
    out["CURRENT_MODE per s at 10 Hz requested, steady"] = s.current_mode_rate(2.0)
    out["CURRENT_MODE at boot (standard, mode, intended)"] = s.current_mode_after(s.now())
    out["SET_MESSAGE_INTERVAL LOCAL_POSITION_NED 50 Hz"] = s.command(
        mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20000
    )
    out["SET_MESSAGE_INTERVAL unknown message id"] = s.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 12345, 20000)
    out["REQUEST_MESSAGE AUTOPILOT_VERSION"] = s.command(
        mavlink2.MAV_CMD_REQUEST_MESSAGE, mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION
    )
    out["REQUEST_MESSAGE unknown message id"] = s.command(mavlink2.MAV_CMD_REQUEST_MESSAGE, 12345)
    out["unknown command"] = s.command(31337)
    out["FTP open @PARAM/param.pck (opcode, req, error)"] = s.ftp_open(b"@PARAM/param.pck?withdefaults=1")
    out["parameter defaults " + ", ".join(PARAMS)] = tuple(
        round(v, 3) if v is not None else None for v in map(s.param, PARAMS)
    )
    out["unknown parameter: no answer"] = s.param("NOT_A_PARAM")

    out["OFFBOARD while disarmed, no stream"] = s.command(mavlink2.MAV_CMD_DO_SET_MODE, 1, 6, 0)
    out["heartbeat: OFFBOARD disarmed, no setpoint ever"] = s.heartbeat_after(s.now())
    t = s.now()
    out["ARM in OFFBOARD without a stream"] = s.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    out["ARM refused: STATUSTEXT"] = _text(s.wait_text(t, "Arming denied", 1.0))
    s.streaming = True
    s.pump(1.5)
    out["heartbeat: OFFBOARD disarmed, streaming"] = s.heartbeat_after(s.now())
    t = s.now()
    out["ARM after 1.5 s of stream"] = s.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    out["ARM accepted: STATUSTEXT"] = _text(s.wait_text(t, "Armed", 1.0))
    out["heartbeat: armed OFFBOARD"] = s.heartbeat_after(s.now())
    out["CURRENT_MODE armed OFFBOARD"] = s.current_mode_after(s.now())
    out["climb: STATUSTEXT"] = _text(s.wait_text(t, "Takeoff detected", 4.0))
    climbed = s.pump(10.0, lambda: s.height_m() > CLIMB_M - 0.3)
    s.pump(1.5)
    out["climb on position setpoints to 2.5 m"] = climbed
    t = s.now()
    out["DISARM in the air"] = s.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    out["DISARM refused: STATUSTEXT"] = _text(s.wait_text(t, "Disarming denied", 1.0))

    s.streaming = False
    s.pump(0.1)
    last = s.last_setpoint_s
    failsafe = s.wait_text(last, "Failsafe activated", 3.0)
    out["stream stopped: STATUSTEXT"] = _text(failsafe)
    delay = failsafe[0] - last if failsafe else math.nan
    out["failover delay after the last setpoint (s)"] = round(delay, 2)
    out["heartbeat in the failover (COM_OBL_RC_ACT 0)"] = s.heartbeat_after(failsafe[0] if failsafe else s.now())
    seen = next((c[0] for c in s.current_modes if c[2] == POSCTL and c[0] > last), None)
    out["failover: CURRENT_MODE after the STATUSTEXT (s)"] = round(seen - failsafe[0], 2) if seen and failsafe else None
    out["CURRENT_MODE in the failover"] = s.current_mode_after(seen if seen is not None else s.now())
    s.pump(1.0)
    s.streaming = True
    t = s.now()
    back = s.heartbeat_until(lambda h: h[2] == OFFBOARD, 3.0)
    out["stream resumed: back to OFFBOARD within (s)"] = round(back - t, 2) if back is not None else None
    out["heartbeat back in OFFBOARD"] = s.heartbeat_after(back - 0.01) if back is not None else None
    s.pump(2.0)

    # Land while climbing, as a vehicle that lost its link mid-climb: how far up it goes on braking
    # (the team descent flies in formation with it: gcs.core.mission.LandBraking).
    s.target_NED = (s.target_NED[0], s.target_NED[1], s.target_NED[2] - 1.0)
    climbing = s.pump(4.0, lambda: bool(s.heights) and s.heights[-1][2] < -CLIMB_AT_LAND_MPS)
    t_land = s.now()
    h_land = s.height_m()
    out["Land"] = s.command(mavlink2.MAV_CMD_NAV_LAND)
    s.streaming = False  # as the GCS: no setpoints once landing
    out["Land: STATUSTEXT"] = _text(s.wait_text(t_land, "Landing at", 1.0))
    out["heartbeat in Land"] = s.heartbeat_after(s.now())
    out["CURRENT_MODE in Land"] = s.current_mode_after(s.now())
    detected = s.wait_text(t_land, "Landing detected", 19.0)
    rise = max((h for t, h, _ in s.heights if t_land <= t <= t_land + 3.0), default=math.nan) - h_land
    out[f"Land while climbing at {CLIMB_AT_LAND_MPS} m/s: height gained (m)"] = round(rise, 2) if climbing else None
    disarmed = s.wait_text(t_land, "Disarmed by landing", 4.0)
    out["descent speed from 2.0 to 1.2 m (m/s)"] = round(speed_between(s, t_land, 1.2, 2.0), 2)
    out["descent speed 1.5-0.3 s before touchdown (m/s)"] = round(crawl_speed(s, t_land), 2)
    out["Landing detected after the Land (s)"] = round(detected[0] - t_land, 1) if detected else None
    out["Disarmed by landing after Landing detected (s)"] = (
        round(disarmed[0] - detected[0], 1) if detected and disarmed else None
    )
    out["heartbeat after the disarm"] = s.heartbeat_after(disarmed[0] if disarmed else s.now())
    out["CURRENT_MODE after the disarm"] = s.current_mode_after(s.now())
    out["landed_state sequence"] = tuple(s.landed_states)
    return out


def _text(x) -> str | None:
    return None if x is None else f"{x[1]}: {x[2]}"


# How rows are judged: equal values, unless a row has bounds (both sides within them).
BOUNDS = {
    "Land while climbing at 0.5 m/s: height gained (m)": (0.2, 0.45),  # PX4 SITL 0.32 m: its smoother brakes
    "failover delay after the last setpoint (s)": (0.9, 1.6),  # COM_OF_LOSS_T 1 s (+ 20 Hz stream gap)
    "stream resumed: back to OFFBOARD within (s)": (0.0, 1.5),  # seen at the next 1 Hz heartbeat
    "CURRENT_MODE per s at 10 Hz requested, steady": (1.5, 2.5),  # PX4: vehicle_status's 2 Hz, not 10
    "failover: CURRENT_MODE after the STATUSTEXT (s)": (-0.15, 0.15),  # sent on the change, not at 2 Hz
    # PX4 SITL itself measured 0.42 in a CI run: with SIH's EKF ground 0.2-0.55 m below the true one,
    # 1.2 m by the estimate can already lie in the slow last 0.7 m of the descent.
    "descent speed from 2.0 to 1.2 m (m/s)": (0.35, 0.8),
    "descent speed 1.5-0.3 s before touchdown (m/s)": (0.15, 0.45),
    # PX4 SITL itself has measured 11 s (../shared/px4-sitl/README.md) and 14.4 s (a CI run) here.
    "Landing detected after the Land (s)": (7.0, 18.0),  # from about 0.8 m higher since the climb
    "Disarmed by landing after Landing detected (s)": (1.5, 2.6),
}


def judge(name: str, px4, emu) -> bool:
    if name in BOUNDS:
        lo, hi = BOUNDS[name]
        return all(v is not None and lo <= v <= hi for v in (px4, emu))
    return px4 == emu


def test_emulator_behaves_like_px4_sitl(tmp_path):
    started = time.monotonic()
    with px4_sitl(tmp_path) as i:
        client = MavClient(14540 + i, 14580 + i)
        try:
            px4 = scenario(Session(client, i + 1))
        finally:
            client.close()
    config, ports = emulator_config(tmp_path)
    with running_emulator(config):
        client = MavClient(ports["api_send"], ports["api_bind"])
        try:
            emu = scenario(Session(client, 1))
        finally:
            client.close()
    rows = [(name, px4[name], emu.get(name), judge(name, px4[name], emu.get(name))) for name in px4]
    width = max(len(r[0]) for r in rows)
    lines = [f"{'row':{width}}  {'PX4 v1.16 SITL':38}  {'emulator':38}  match"]
    lines += [f"{n:{width}}  {str(a):38}  {str(b):38}  {'yes' if ok else 'NO'}" for n, a, b, ok in rows]
    matched = sum(ok for *_, ok in rows)
    lines.append(f"conformance: {matched} / {len(rows)} rows matched in {time.monotonic() - started:.0f} s")
    print("\n" + "\n".join(lines))
    assert matched == len(rows), "\n".join(lines)
