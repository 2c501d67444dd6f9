"""pymavlink's generated codec without mavutil: packing that numbers the frames."""

from __future__ import annotations


def pack(mav, msg) -> bytes:
    """Pack ``msg`` for sending on ``mav``'s link and advance its sequence number.

    pymavlink's ``msg.pack(mav)`` stamps ``mav.seq`` but only ``MAVLink.send`` (which needs a file
    object) advances it; without this every frame would carry sequence number 0, and the peer
    could not count lost packets.
    """
    buf = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    mav.total_packets_sent += 1
    mav.total_bytes_sent += len(buf)
    return buf
