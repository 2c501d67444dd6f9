"""Real PX4 SITL instances on this machine (`catenary px4`), and a static box pose for them.

A process adapter, nothing of the pure core: it starts N PX4 v1.16 SITL processes with SIH physics
(the quadrotor simulated inside PX4, airframe 10040_sihsim_quadx), each in its own working folder
``<out>/px4-<i>/`` with its log ``px4.log``, waits for "Ready for takeoff!" in every log, and stops
them (SIGTERM, SIGKILL after a timeout). PX4's ports for instance i (etc/init.d-posix/px4-rc.mavlink):
sysid i + 1, API link binds UDP 14580 + i and sends to 14540 + i, GCS link binds 18570 + i and sends
to 14550. Instance numbers are machine-wide (/tmp/px4_lock-<i>): one group at a time.

``BoxPosePublisher`` sends a fixed box pose as ATT_POS_MOCAP (pymavlink's generated codec on an
asyncio UDP socket), as a motion-capture bridge would, so that `catenary connect` has a box.
"""

from __future__ import annotations

import asyncio
import math
import os
import re
import signal
import socket
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

from gcs.core.frames import planar_angle_to_q_ned_frd
from vehicle_bridge.codec import pack

READY_TEXT = "Ready for takeoff!"
SIH_ENV = {"PX4_SYS_AUTOSTART": "10040", "PX4_SIMULATOR": "sihsim", "PX4_SIM_MODEL": "sihsim_quadx"}
# Airframe 10016_none_iris without PX4_SIMULATOR: simulator_mavlink, a TCP client of 4560 + i (HIL).
HIL_ENV = {"PX4_SYS_AUTOSTART": "10016"}
SIM_VARIABLES = ("PX4_SIMULATOR", "PX4_SIM_MODEL", "PX4_SYS_AUTOSTART", "PX4_SIM_HOSTNAME", "PX4_SIM_HOST_ADDR")
API_BIND_BASE, API_SEND_BASE, GCS_BIND_BASE, GCS_SEND_PORT = 14580, 14540, 18570, 14550
REPO = Path(__file__).resolve().parents[2]


def hil_mission(cfg, first: int):
    """``cfg`` as flown by PX4 instances ``first``..``first + 3`` on the plant (`--vehicles px4`): the
    GCS listens where PX4's API links send (14540 + i), expects sysid i + 1; with GPS positions it places
    each vehicle by its EKF origin relative to the plant's home ([emulator] home: where the world's GPS is)."""
    from gcs.config import EmulatorConfig

    e = cfg.emulator or EmulatorConfig()
    links = cfg.links.model_copy(
        update={
            "vehicle_urls": [f"udpin:{e.host}:{API_SEND_BASE + first + j}" for j in range(4)],
            "sysids": [first + j + 1 for j in range(4)],
            # By mocap, EKF2's frame is the mocap's (the world's NED); by GPS, each EKF origin places its vehicle.
            "world_origin_lla": (e.home_lat_deg, e.home_lon_deg, e.home_alt_m)
            if cfg.px4_hil.position_source == "gps"
            else None,
            "vehicle_ground_z_m": None,
            "signing_key_hex": None,  # PX4 v1.16 never signs
        }
    )
    return cfg.model_copy(update={"links": links})


def hil_binds(cfg, first: int) -> list:
    """What `catenary px4 --physics catenary` binds: one TCP port per PX4 and the mocap link."""
    from gcs.config import EmulatorConfig
    from gcs.ports import Bind

    e, h = cfg.emulator or EmulatorConfig(), cfg.px4_hil
    tcp = [Bind(f"px4_hil.tcp_port_base + {first + j}", "tcp", e.host, h.tcp_port_base + first + j) for j in range(4)]
    return tcp + [Bind("emulator.mocap_bind_port", "udp", e.host, e.mocap_bind_port)]


class SitlError(Exception):
    """Something about the SITL tree or an instance, as one line for the user."""


def resolve_sitl_dir(arg: str | None, environ=os.environ, repo: Path = REPO) -> Path:
    """``--sitl DIR``, else $PX4_SITL_DIR, else ../shared/px4-sitl beside the repo; checked."""
    if arg:
        where, path = "--sitl", Path(arg)
    elif environ.get("PX4_SITL_DIR"):
        where, path = "PX4_SITL_DIR", Path(environ["PX4_SITL_DIR"])
    else:
        where, path = "default", repo.parent / "shared" / "px4-sitl"
        if not path.exists():
            raise SitlError(f"no PX4 SITL tree: pass --sitl DIR or set PX4_SITL_DIR ({path} does not exist)")
    path = path.resolve()
    binary = path / "bin" / "px4"
    if not (binary.is_file() and os.access(binary, os.X_OK)):
        raise SitlError(f"{where} {path} is not a PX4 SITL tree: no executable bin/px4")
    if not (path / "etc" / "init.d-posix").is_dir():
        raise SitlError(f"{where} {path} is not a PX4 SITL tree: no etc/init.d-posix (the ROMFS)")
    return path


def _links_intact(sitl: Path) -> bool:
    probe = sitl / "bin" / "px4-param"
    return probe.is_symlink() or (probe.is_file() and os.access(probe, os.X_OK) and probe.stat().st_size > 1000)


def px4_binary(sitl: Path, out: Path) -> Path:
    """The px4 to run: ``bin/px4`` if its ``bin/px4-<module>`` links are intact, else a folder of links
    made in ``out/bin`` as the tree's links.sh does (PX4 finds its module commands beside argv[0];
    a copy of the tree that lost its symlinks fails with "px4-param: Permission denied")."""
    if _links_intact(sitl):
        return sitl / "bin" / "px4"
    alias = sitl / "bin" / "px4-alias.sh"
    if not alias.is_file():
        raise SitlError(f"{sitl}/bin has neither px4-<module> links nor px4-alias.sh to recreate them")
    dest = out / "bin"
    dest.mkdir(parents=True, exist_ok=True)

    def link(name: str) -> None:
        target = dest / name
        if target.is_symlink() or target.exists():
            target.unlink()
        target.symlink_to(sitl / "bin" / "px4")

    link("px4")
    text = alias.read_text()
    (dest / "px4-alias.sh").write_text(text)
    for m in re.findall(r"^alias ([A-Za-z0-9_]+)=", text, flags=re.MULTILINE):
        if m != "set":
            link(f"px4-{m}")
    return dest / "px4"


def ports(i: int) -> dict[str, int]:
    return {
        "sysid": i + 1,
        "api_bind": API_BIND_BASE + i,
        "api_send": API_SEND_BASE + i,
        "gcs_bind": GCS_BIND_BASE + i,
    }


def _port_in_use(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("0.0.0.0", port))
        except OSError:
            return True
    return False


def last_line(path: Path) -> str:
    try:
        lines = [ln.strip() for ln in path.read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return "(no log)"
    return lines[-1] if lines else "(empty log)"


@dataclass
class Instance:
    index: int
    workdir: Path
    proc: subprocess.Popen
    started_mono_s: float
    ready_mono_s: float | None = None

    @property
    def log_path(self) -> Path:
        return self.workdir / "px4.log"

    def ready(self) -> bool:
        if self.ready_mono_s is None:
            try:
                if READY_TEXT in self.log_path.read_text(errors="replace"):
                    self.ready_mono_s = time.monotonic()
            except OSError:
                pass
        return self.ready_mono_s is not None


@dataclass
class Px4Group:
    """N PX4 SITL instances, 0 .. N-1 (or from ``first``); start, wait for ready, stop."""

    sitl: Path
    out: Path
    count: int
    first: int = 0
    env: dict[str, str] = field(default_factory=lambda: dict(SIH_ENV))  # which simulator: SIH_ENV or HIL_ENV
    instances: list[Instance] = field(default_factory=list)
    binary: Path | None = None  # the px4 started (beside it: its px4-<module> clients)

    def check_free(self) -> None:
        for i in range(self.first, self.first + self.count):
            p = ports(i)
            for what in ("api_bind", "gcs_bind"):
                if _port_in_use(p[what]):
                    raise SitlError(
                        f"PX4 instance {i}: UDP port {p[what]} is taken (another PX4 group or the emulator?)"
                        " - stop it first (pgrep -af px4)"
                    )

    def start(self) -> None:
        self.check_free()
        inherited = {k: v for k, v in os.environ.items() if k not in SIM_VARIABLES}
        env = {**inherited, **self.env}
        self.binary = binary = px4_binary(self.sitl, self.out)
        for i in range(self.first, self.first + self.count):
            work = self.out / f"px4-{i}"
            work.mkdir(parents=True, exist_ok=True)
            with open(work / "px4.log", "wb") as logf:
                proc = subprocess.Popen(
                    [str(binary), "-i", str(i), "-d", str(self.sitl / "etc")],
                    cwd=work,
                    env=env,
                    stdin=subprocess.DEVNULL,
                    stdout=logf,
                    stderr=subprocess.STDOUT,
                    start_new_session=True,  # our Ctrl-C is ours to handle: PX4 is stopped by stop()
                )
            self.instances.append(Instance(i, work, proc, time.monotonic()))

    def wait_ready(self, timeout_s: float, poll_s: float = 0.1) -> float:
        """Seconds until every instance logged "Ready for takeoff!"; SitlError naming the first one
        that exited or timed out, with its log's last line."""
        t0 = time.monotonic()
        while True:
            for inst in self.instances:
                if inst.ready():
                    continue
                if inst.proc.poll() is not None:
                    raise SitlError(
                        f"PX4 instance {inst.index} exited ({inst.proc.returncode}) before ready; "
                        f"{inst.log_path}: {last_line(inst.log_path)}"
                    )
            if all(inst.ready() for inst in self.instances):
                return time.monotonic() - t0
            if time.monotonic() - t0 > timeout_s:
                late = next(inst for inst in self.instances if not inst.ready())
                raise SitlError(
                    f"PX4 instance {late.index} not ready after {timeout_s:g} s; "
                    f"{late.log_path}: {last_line(late.log_path)}"
                )
            time.sleep(poll_s)

    def dead(self) -> list[Instance]:
        return [inst for inst in self.instances if inst.proc.poll() is not None]

    def stop(self, timeout_s: float = 5.0) -> None:
        """SIGTERM each instance's process group, SIGKILL what is left after ``timeout_s``."""
        alive = [inst for inst in self.instances if inst.proc.poll() is None]
        for inst in alive:
            _signal_group(inst.proc, signal.SIGTERM)
        end = time.monotonic() + timeout_s
        for inst in alive:
            try:
                inst.proc.wait(max(0.0, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                _signal_group(inst.proc, signal.SIGKILL)
                inst.proc.wait(5.0)
        for inst in self.instances:  # the short-lived px4-* clients of the startup script, if any remain
            _signal_group(inst.proc, signal.SIGKILL)

    def ready_line(self, elapsed_s: float) -> str:
        idx = [inst.index for inst in self.instances]
        lo, hi = idx[0], idx[-1]
        span = lambda base: f"{base + lo}" if lo == hi else f"{base + lo}-{base + hi}"  # noqa: E731
        return (
            f"PX4 SITL ready: {len(idx)} instance(s) {lo}-{hi} (sysid {lo + 1}-{hi + 1}) in {elapsed_s:.1f} s; "
            f"API links bind {span(API_BIND_BASE)} -> send to {span(API_SEND_BASE)}, "
            f"GCS links bind {span(GCS_BIND_BASE)} -> {GCS_SEND_PORT}; logs {self.out}/px4-<i>/px4.log. Ctrl-C stops."
        )


def _signal_group(proc: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(proc.pid, sig)  # its own session (start_new_session): the group id is its pid
    except (ProcessLookupError, PermissionError):
        pass


class BoxPosePublisher(asyncio.DatagramProtocol):
    """A static box pose (y east, z up, theta) as ATT_POS_MOCAP from ``sysid`` to ``host:port`` at ``rate_hz``."""

    def __init__(
        self,
        y_m: float,
        z_m: float,
        theta_rad: float = 0.0,
        host: str = "127.0.0.1",
        port: int = 14570,
        sysid: int = 200,
        rate_hz: float = 50.0,
    ):
        self.pose, self.addr, self.period_s = (y_m, z_m, theta_rad), (host, port), 1.0 / rate_hz
        self.mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=mavlink2.MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY)
        self.sent = 0
        self._transport: asyncio.DatagramTransport | None = None

    def error_received(self, exc) -> None:  # nobody listening yet (ICMP port unreachable): keep sending
        pass

    def frame(self, t_s: float) -> bytes:
        y, z, th = self.pose
        q = list(planar_angle_to_q_ned_frd(th))
        return pack(self.mav, self.mav.att_pos_mocap_encode(int(t_s * 1e6), q, 0.0, y, -z))

    async def run(self, stop: asyncio.Event) -> None:
        loop = asyncio.get_running_loop()
        self._transport, _ = await loop.create_datagram_endpoint(lambda: self, family=socket.AF_INET)
        t0, k = loop.time(), 0
        try:
            while not stop.is_set():
                self._transport.sendto(self.frame(time.monotonic()), self.addr)
                self.sent += 1
                k += 1
                try:
                    await asyncio.wait_for(stop.wait(), max(0.0, t0 + k * self.period_s - loop.time()))
                except asyncio.TimeoutError:
                    pass
        finally:
            self._transport.close()


def parse_box_pose(text: str) -> tuple[float, float]:
    """``"y,z"`` in metres (the box's reference point in the world plane: y east, z up)."""
    try:
        y, z = (float(v) for v in text.split(","))
    except ValueError:
        raise SitlError(f"--box-pose takes y,z in metres (e.g. 0,0.75), got {text!r}") from None
    if not (math.isfinite(y) and math.isfinite(z)):
        raise SitlError(f"--box-pose must be finite, got {text!r}")
    return y, z
