"""Garbage and mutated MAVLink datagrams for fuzzing a GCS or emulator port (deterministic from a seed).

Kinds (``KINDS``): random bytes; valid frames of the development dialect (any message, random fields
with huge, NaN and infinite floats, any sysid) unsigned, signed with a random key and timestamp (the
maximum 2**48 - 1 among them) or as MAVLink 1; and such frames with a byte flipped, truncated, with a
wrong CRC, a wrong length byte, a wrong sysid (CRC kept), or several in one datagram.
"""

from __future__ import annotations

import math
import random
import struct

from pymavlink.dialects.v10 import common as mavlink1
from pymavlink.dialects.v20 import development as mavlink2

from vehicle_bridge.codec import pack

HOSTILE_FLOATS = (math.nan, math.inf, -math.inf, 3.4e38, -3.4e38, 1e-45, 0.0, -0.0, 1e9)
INT_RANGES = {
    "int8_t": (-(2**7), 2**7 - 1),
    "uint8_t": (0, 2**8 - 1),
    "int16_t": (-(2**15), 2**15 - 1),
    "uint16_t": (0, 2**16 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint32_t": (0, 2**32 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
    "uint64_t": (0, 2**64 - 1),
}
KINDS = ("garbage", "valid", "flipped", "truncated", "bad_crc", "bad_length", "wrong_sysid", "several")


def _value(rng: random.Random, ftype: str):
    if ftype in ("float", "double"):
        return rng.choice(HOSTILE_FLOATS) if rng.random() < 0.5 else rng.uniform(-1e4, 1e4)
    if ftype == "char":
        return bytes(rng.randrange(256) for _ in range(rng.randrange(1, 8)))
    lo, hi = INT_RANGES.get(ftype, (0, 255))
    return rng.choice((lo, hi, 0, 1)) if rng.random() < 0.5 else rng.randint(lo, hi)


def random_message(rng: random.Random, dialect=mavlink2):
    """Any message of ``dialect`` with random (often hostile) field values."""
    cls = rng.choice(list(dialect.mavlink_map.values()))
    args = []
    for name, ftype, length in zip(cls.fieldnames, cls.fieldtypes, cls.array_lengths or [0] * len(cls.fieldnames)):
        if ftype == "char" or not length:
            v = _value(rng, ftype)
            if ftype == "char" and length:
                v = v[:length]
            args.append(v)
        else:
            args.append([_value(rng, ftype) for _ in range(length)])
    return cls(*args)


class FrameMaker:
    """Frames from many senders: each (sysid, compid, signing) has its own codec and sequence."""

    def __init__(self, rng: random.Random, sysids: tuple[int, ...]):
        self.rng, self.sysids = rng, sysids
        self._codecs: dict[tuple, object] = {}

    def codec(self, v1: bool = False):
        rng = self.rng
        sysid = rng.choice(self.sysids) if rng.random() < 0.7 else rng.randrange(256)
        signed = not v1 and rng.random() < 0.4
        k = (v1, sysid, signed, rng.randrange(4))
        if k not in self._codecs:
            # Often the ids of a real stream (the vehicles' autopilot 1, a GCS's 190; signing link ids 1 and
            # 3, the emulator's and the GCS's): pymavlink keeps a signing timestamp per (link id, sysid, compid).
            compid = rng.choice((1, 190, rng.randrange(256)))
            mav = (mavlink1 if v1 else mavlink2).MAVLink(None, srcSystem=sysid, srcComponent=compid)
            if signed:
                sg = mav.signing
                sg.secret_key = rng.randbytes(32)
                sg.sign_outgoing, sg.link_id = True, rng.choice((1, 3, rng.randrange(256)))
                sg.timestamp = rng.choice((2**48 - 1, 0, rng.randrange(2**48)))
            self._codecs[k] = mav
        return self._codecs[k]

    def valid(self) -> bytes:
        v1 = self.rng.random() < 0.1
        for _ in range(20):  # a few messages cannot be packed with hostile values (e.g. v1 limits): retry
            mav = self.codec(v1)
            try:
                return pack(mav, random_message(self.rng, mavlink1 if v1 else mavlink2))
            except (struct.error, TypeError, ValueError, OverflowError, AttributeError):
                continue
        return bytes([mavlink2.PROTOCOL_MARKER_V2]) + self.rng.randbytes(20)


def mutate(rng: random.Random, frame: bytes, kind: str) -> bytes:
    b = bytearray(frame)
    v2 = b[0] == mavlink2.PROTOCOL_MARKER_V2
    signed = v2 and len(b) > 2 and b[2] & 0x01
    end = len(b) - (13 if signed else 0)  # the CRC is the two bytes before the signature
    if kind == "flipped":
        for _ in range(rng.randrange(1, 4)):
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
    elif kind == "truncated":
        b = b[: rng.randrange(1, len(b))]
    elif kind == "bad_crc" and end >= 2:
        b[end - 1] ^= rng.randrange(1, 256)
    elif kind == "bad_length":
        b[1] = (b[1] + rng.choice((-3, -1, 1, 2, 100, 255))) % 256
    elif kind == "wrong_sysid" and len(b) > 5:
        b[5 if v2 else 3] = rng.randrange(256)  # the CRC no longer matches the header
    return bytes(b)


def fuzz_datagrams(n: int, seed: int = 13, sysids: tuple[int, ...] = (1, 2, 3, 4, 200, 255)) -> list[bytes]:
    """``n`` datagrams, an even mix of ``KINDS`` (deterministic for a seed)."""
    rng = random.Random(seed)
    maker = FrameMaker(rng, sysids)
    pool = [maker.valid() for _ in range(min(n, 4000))]  # packing is the slow part: mutate a pool
    out = []
    for i in range(n):
        kind = KINDS[i % len(KINDS)]
        if kind == "garbage":
            out.append(rng.randbytes(rng.randrange(1, 300)))
        elif kind == "valid":
            out.append(rng.choice(pool))
        elif kind == "several":
            out.append(b"".join(mutate(rng, rng.choice(pool), rng.choice(KINDS[2:7])) for _ in range(3)))
        else:
            out.append(mutate(rng, rng.choice(pool), kind))
    return out
