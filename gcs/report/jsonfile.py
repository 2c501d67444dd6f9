"""Strict JSON files (RFC 8259: no NaN or infinity), written so a reader never sees half of one."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np


def finite(v):
    """``v`` with every non-finite float as None (JSON has no NaN or infinity) and numpy scalars as Python's."""
    if isinstance(v, dict):
        return {k: finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [finite(x) for x in v]
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def dumps(doc, indent: int | None = 2) -> str:
    """Strict JSON text of ``doc`` (non-finite floats as null); raises on anything else not JSON."""
    return json.dumps(finite(doc), indent=indent, allow_nan=False)


def write_json(path: Path, doc) -> None:
    """Write ``doc`` as strict JSON: to a temporary file beside ``path``, then renamed over it, so a
    crash leaves the old file or the new one, never a truncated one."""
    write_text_atomic(path, dumps(doc) + "\n")


def write_text_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
