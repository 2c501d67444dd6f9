"""A serial device opened raw, non-blocking, at a baud rate (POSIX termios; no extra dependency)."""

from __future__ import annotations

import os
import termios
import tty

_BAUDS = {
    b: getattr(termios, f"B{b}")
    for b in (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 921600, 1000000, 1500000, 2000000, 3000000)
    if hasattr(termios, f"B{b}")
}


def open_serial(path: str, baud: int) -> int:
    """The device's file descriptor, 8N1, raw, no flow control; raises OSError/ValueError with the reason."""
    if baud not in _BAUDS:
        raise ValueError(f"{path}: baud {baud} not supported here (one of {', '.join(map(str, _BAUDS))})")
    fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    try:
        tty.setraw(fd)
        attrs = termios.tcgetattr(fd)
        attrs[2] = (attrs[2] | termios.CLOCAL | termios.CREAD) & ~termios.CRTSCTS  # cflag: local line, no RTS/CTS
        attrs[4] = attrs[5] = _BAUDS[baud]  # ispeed, ospeed
        termios.tcsetattr(fd, termios.TCSANOW, attrs)
    except Exception:
        os.close(fd)
        raise
    return fd
