"""Connection URLs in mavutil's style: ``udpin:HOST:PORT``, ``udpout:HOST:PORT``, ``tcp:HOST:PORT``,
and serial devices ``/dev/ttyUSB0:57600`` (also ``/dev/ttyUSB0,57600`` or ``serial:/dev/ttyUSB0:57600``)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class LinkUrl:
    kind: str  # "udpin" (listen, reply to the last sender), "udpout" (send to), "tcp" (connect to), "serial"
    host: str  # for serial: the device path
    port: int  # for serial: the baud rate


DEFAULT_BAUD = 57600


def parse_url(url: str) -> LinkUrl:
    """Parse a connection URL; raises ValueError with a message naming what is accepted."""
    device = url.removeprefix("serial:")
    if device.startswith("/dev/"):
        path, _, baud = device.replace(",", ":").partition(":")
        if baud and not baud.isdigit():
            raise ValueError(f"{url!r}: expected a serial device as /dev/NAME:BAUD, e.g. /dev/ttyUSB0:57600")
        return LinkUrl("serial", path, int(baud or DEFAULT_BAUD))
    if url.upper().startswith("COM"):
        raise ValueError(f"{url!r}: Windows serial ports are not supported; use a /dev/ device or udpin:/udpout:/tcp:")
    kind, sep, rest = url.partition(":")
    kind = {"udp": "udpin"}.get(kind, kind)
    host, _, port = rest.rpartition(":")
    if not sep or kind not in ("udpin", "udpout", "tcp") or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"{url!r}: expected udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or /dev/DEVICE:BAUD")
    return LinkUrl(kind, host or ("0.0.0.0" if kind == "udpin" else "127.0.0.1"), int(port))


def mavsdk_url(url: LinkUrl) -> str:
    """The same endpoint in MAVSDK's syntax (``udpin://HOST:PORT``, ``udpout://``, ``tcpout://``, ``serial://``)."""
    return f"{'tcpout' if url.kind == 'tcp' else url.kind}://{url.host}:{url.port}"
