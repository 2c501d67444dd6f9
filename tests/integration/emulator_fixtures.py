"""Helpers for tests that run `catenary emulate` as its own process on loopback, on free ports."""

from __future__ import annotations

import contextlib
import random
import socket
import time
from pathlib import Path

# The development dialect (common plus CURRENT_MODE, which PX4 v1.16 streams): peers decode it too.
from pymavlink.dialects.v20 import development as mavlink2

from sim_backend.emulator_process import emulator_process
from tests.conftest import ROOT
from vehicle_bridge.codec import pack


def _free(port: int) -> bool:
    with contextlib.closing(socket.socket(socket.AF_INET, socket.SOCK_DGRAM)) as s:
        try:
            s.bind(("127.0.0.1", port))
            return True
        except OSError:
            return False


def free_port_base(span: int = 40) -> int:
    """A base port such that base .. base + span are all free for UDP on 127.0.0.1."""
    for _ in range(200):
        base = random.randrange(20000, 60000 - span)
        if all(_free(base + k) for k in range(span)):
            return base
    raise RuntimeError("no free UDP port block found")


def free_tcp_port() -> int:
    """A TCP port free on 127.0.0.1 (for Zenoh: tests never use the default 7447)."""
    with contextlib.closing(socket.socket(socket.AF_INET, socket.SOCK_STREAM)) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def emulator_config(tmp_path: Path, extra: str = "", telemetry: str = "", **emulator) -> tuple[Path, dict]:
    """configs/emulator.toml with its ports moved to a free block (and [emulator] keys overridden);
    telemetry listens on a free TCP port (``telemetry``: more [telemetry] lines)."""
    base = free_port_base()
    zenoh_port = free_tcp_port()
    ports = {
        "api_bind_base": base,
        "api_send_base": base + 10,
        "gcs_bind_base": base + 20,
        "gcs_send_port": base + 30,
        "mocap_bind_port": base + 31,
        "mocap_send_port": base + 32,
    }
    ports.update(emulator)
    text = (ROOT / "configs/emulator.toml").read_text()
    lines = []
    for line in text.splitlines():
        key = line.split("=", 1)[0].strip()
        if key in ports and line.split("=", 1)[0] == key + " ":
            value = ports.pop(key)
            line = f"{key} = {value!r}" if not isinstance(value, str) else f'{key} = "{value}"'
        lines.append(line)
    text = "\n".join(lines) + "\n"
    if ports:  # keys not in the file: append them to [emulator]
        text = text.replace(
            "[emulator]",
            "[emulator]\n"
            + "\n".join(f'{k} = "{v}"' if isinstance(v, str) else f"{k} = {v!r}" for k, v in ports.items()),
            1,
        )
    text += extra + f'\n[telemetry]\nlisten = ["tcp/127.0.0.1:{zenoh_port}"]\n' + telemetry
    path = tmp_path / "emulator.toml"
    path.write_text(text)
    return path, {
        "base": base,
        "api_bind": base,
        "api_send": base + 10,
        "gcs_bind": base + 20,
        "gcs_send": base + 30,
        "mocap_send": base + 32,
        "zenoh": f"tcp/127.0.0.1:{zenoh_port}",
    }


def running_emulator(config: Path, *args: str):
    return emulator_process("emulate", "--config", str(config), *args, cwd=ROOT)


class MavClient:
    """A minimal MAVLink 2 peer on its own UDP socket (pymavlink's codec, no mavutil)."""

    def __init__(self, listen_port: int, target_port: int, sysid: int = 255, key: bytes | None = None):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", listen_port))
        self.sock.settimeout(0.05)
        self.target = ("127.0.0.1", target_port)
        self.mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=190)
        self.mav.robust_parsing = True
        if key:
            s = self.mav.signing
            s.secret_key, s.sign_outgoing, s.link_id = key, True, 2
            s.timestamp = int((time.time() - 1420070400) * 1e5)

    def close(self):
        self.sock.close()

    def send(self, msg) -> None:
        self.sock.sendto(pack(self.mav, msg), self.target)

    def send_raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.target)

    def recv(self, timeout: float):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                data = self.sock.recv(65535)
            except socket.timeout:
                continue
            for m in self.mav.parse_buffer(data) or []:
                if m.get_type() != "BAD_DATA":
                    yield m

    def drain(self) -> None:
        """Forget what is queued on the socket, so the next wait() sees fresh telemetry."""
        self.sock.setblocking(False)
        try:
            while True:
                self.mav.parse_buffer(self.sock.recv(65535))
        except (BlockingIOError, OSError):
            pass
        finally:
            self.sock.settimeout(0.05)

    def wait(self, kind: str, timeout: float = 5.0, cond=lambda m: True):
        for m in self.recv(timeout):
            if m.get_type() == kind and cond(m):
                return m
        return None

    def command(self, sysid: int, cmd: int, *params: float, timeout: float = 3.0):
        self.drain()
        p = list(params) + [float("nan")] * (7 - len(params))
        self.send(self.mav.command_long_encode(sysid, 1, cmd, 0, *p))
        return self.wait("COMMAND_ACK", timeout, lambda m: m.command == cmd)

    def attitude(self, sysid: int, q, thrust: float) -> None:
        self.send(self.mav.set_attitude_target_encode(0, sysid, 1, 0x07, list(q), 0.0, 0.0, 0.0, thrust))
