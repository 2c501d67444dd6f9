"""Payload encoding: compact JSON (RFC 8259), with Zenoh encoding "application/json".

Documents are JSON-like (dict with str keys, list, str, int, finite float, bool, None); a non-finite
number is a bug in the payload builder and raises instead of sending NaN, which is not JSON.
``decode`` reads untrusted bytes: it refuses what ``encode`` never writes (NaN, Infinity, numbers
that overflow to infinity, payloads over MAX_PAYLOAD_BYTES, nesting deep enough to exhaust the
stack) with ValueError, so a reader has one exception to catch.
"""

from __future__ import annotations

import json
import math

MIME = "application/json"


def encode(doc) -> bytes:
    return json.dumps(doc, separators=(",", ":"), allow_nan=False).encode()


MAX_PAYLOAD_BYTES = 65536  # the largest document the GCS sends (status) is a few kB


def _no_constant(name: str):
    raise ValueError(f"{name} is not JSON")


def _finite(text: str) -> float:
    x = float(text)
    if not math.isfinite(x):
        raise ValueError(f"{text[:20]} overflows")
    return x


def decode(data: bytes):
    if len(data) > MAX_PAYLOAD_BYTES:
        raise ValueError(f"payload of {len(data)} bytes (at most {MAX_PAYLOAD_BYTES})")
    try:
        return json.loads(data, parse_constant=_no_constant, parse_float=_finite)
    except RecursionError:
        raise ValueError("payload nested too deep") from None
