"""The ports a command binds: shifted per instance (``--instance N``), checked free before anything
starts, and a taken one named with its usual owner.

PX4 SITL gives instance i sysid i + 1 and ports 14540 + i, 14580 + i and 18570 + i: one vehicle per
instance. Our team is four vehicles plus the box pose (14570, 14590), QGroundControl's 14550 and
Zenoh's 7447, which a shift of 4 per team would run into. So instance N shifts every port by
``INSTANCE_STEP * N`` (100 N): N = 1 is 14640-14643, 14680-14683, 18670-18673, ..., 7547, clear of
PX4 SITL instances 0-59 and of every other team up to ``MAX_INSTANCE`` (tests/unit/test_ports.py).
"""

from __future__ import annotations

import errno
import re
import socket
from dataclasses import dataclass

from pydantic import ValidationError

from gcs.config import ConfigError, EmulatorConfig, ExperimentConfig, _describe, endpoint_port
from vehicle_bridge.urls import parse_url

INSTANCE_STEP = 100
MAX_INSTANCE = 39  # 18573 + 100 N stays clear of 14540 + 100 (N + k) for every other team up to here


@dataclass(frozen=True)
class Bind:
    """One port a command will bind: the config key it comes from, the protocol and the address."""

    key: str
    proto: str  # "udp" or "tcp"
    host: str
    port: int


def owner(port: int) -> str:
    """Who usually holds ``port`` on a ground-station machine."""
    if port == 14540:
        return "PX4 SITL instance 0's API link, or a MAVSDK script (its default port)"
    if 14541 <= port <= 14543 or 14580 <= port <= 14583 or 18570 <= port <= 18573:
        return f"PX4 SITL instance {port % 10}"
    if port == 14550:
        return "QGroundControl"
    if port == 7447:
        return "a Zenoh router (zenohd) or another mission's telemetry"
    return "another program, perhaps another mission"


def taken(port: int, key: str = "", proto: str = "UDP") -> str:
    """The one line for a port someone else holds."""
    where = f"{key}: " if key else ""
    return (
        f"{where}{proto} port {port} is already in use (usually {owner(port)}); stop it, or run on other ports "
        "with --instance N"
    )


def at_instance(cfg: ExperimentConfig, n: int) -> ExperimentConfig:
    """``cfg`` with every port it configures (or defaults) shifted by ``INSTANCE_STEP * n``."""
    if n == 0:
        return cfg
    shift = INSTANCE_STEP * n
    d = cfg.model_dump()
    # The GCS's default URLs come from [emulator], so shifting it (its defaults, if absent: the same
    # config everywhere) moves them too; configured URLs are shifted one by one.
    d["emulator"] = d["emulator"] or EmulatorConfig().model_dump()
    for key in ("api_bind_base", "api_send_base", "gcs_bind_base", "gcs_send_port", "mocap_bind_port"):
        d["emulator"][key] += shift
    d["emulator"]["mocap_send_port"] += shift
    links = d["links"]
    if links["vehicle_urls"] is not None:
        links["vehicle_urls"] = [_shift_url(u, shift) for u in links["vehicle_urls"]]
    if links["mocap_url"] is not None:
        links["mocap_url"] = _shift_url(links["mocap_url"], shift)
    # Where monitors reach this GCS moves with it; a router (connect) is shared and stays.
    d["telemetry"]["listen"] = [_shift_endpoint(ep, shift) for ep in d["telemetry"]["listen"]]
    try:
        return ExperimentConfig.model_validate(d)
    except ValidationError as exc:
        raise ConfigError(f"--instance {n}: {_describe(exc)}") from None


def _shift_url(url: str, shift: int) -> str:
    u = parse_url(url)
    return url if u.kind == "serial" else f"{u.kind}:{u.host}:{u.port + shift}"


def _shift_endpoint(endpoint: str, shift: int) -> str:
    port = endpoint_port(endpoint)
    head, _, tail = endpoint.rpartition(f":{port}")
    return f"{head}:{port + shift}{tail}"


def gcs_binds(cfg: ExperimentConfig, telemetry: bool = True) -> list[Bind]:
    """What the GCS binds: its udpin vehicle links and box pose (UDP), its Zenoh listen endpoints (TCP)."""
    e, lk = cfg.emulator or EmulatorConfig(), cfg.links
    urls = lk.vehicle_urls or [f"udpin:{e.host}:{e.api_send_base + i}" for i in range(4)]
    hosts = {u.port: u.host for u in map(parse_url, [*urls, lk.mocap_url or f"udpin:{e.host}:{e.mocap_send_port}"])}
    out = [Bind(key, "udp", hosts[port], port) for key, port in lk.gcs_bind_ports(cfg.emulator).items()]
    t = cfg.telemetry
    if telemetry and t.enabled and t.mode == "peer":
        for ep in t.listen:
            m = re.fullmatch(r"tcp/(.+):(\d+)", ep)
            if m:
                out.append(Bind("telemetry.listen", "tcp", m[1].strip("[]"), int(m[2])))
    return out


def emulator_binds(cfg: ExperimentConfig) -> list[Bind]:
    e = cfg.emulator or EmulatorConfig()
    return [Bind(key, "udp", e.host, port) for key, port in e.bind_ports().items()]


class PortError(Exception):
    """A port cannot be bound: one line naming the key, the port and its usual owner."""


def check_free(binds: list[Bind]) -> None:
    """Bind each port for a moment; PortError for the first one taken or whose host does not resolve."""
    for b in binds:
        kind = socket.SOCK_DGRAM if b.proto == "udp" else socket.SOCK_STREAM
        try:
            infos = socket.getaddrinfo(b.host, b.port, type=kind)
        except socket.gaierror:
            raise PortError(f"{b.key}: cannot resolve host {b.host!r}") from None
        family, _, _, _, addr = infos[0]
        with socket.socket(family, kind) as s:
            if kind == socket.SOCK_STREAM:  # as a listener would: a TIME_WAIT socket is no owner
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind(addr)
            except OSError as exc:
                if exc.errno == errno.EADDRINUSE:
                    raise PortError(taken(b.port, b.key, b.proto.upper())) from None
                raise PortError(f"{b.key}: cannot bind {b.host}:{b.port}: {exc.strerror or exc}") from None


def check_hosts(cfg: ExperimentConfig) -> None:
    """Every vehicle URL's host resolves (udpout and tcp ones too, which bind nothing); PortError naming it."""
    for n, url in enumerate(cfg.links.vehicle_urls or [], start=1):
        u = parse_url(url)
        if u.kind == "serial":
            continue
        try:
            socket.getaddrinfo(u.host, u.port, type=socket.SOCK_DGRAM)
        except socket.gaierror:
            raise PortError(f"links.vehicle_urls vehicle {n}: cannot resolve host {u.host!r}") from None


def port_of_error(exc: OSError) -> int | None:
    """The port named in an EADDRINUSE error raised while binding (asyncio names the address)."""
    m = re.search(r"\(\s*'[^']*',\s*(\d+)", str(exc))
    return int(m[1]) if m else None
