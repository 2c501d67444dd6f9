"""Columnar run logs as CSV (one row per control tick; columns documented in docs/run-log.md)."""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path

import numpy as np


def write_csv(path: Path, columns: dict[str, np.ndarray]) -> None:
    """Write columns of equal length; NaN is written as an empty cell. The file appears whole (written
    beside it, then renamed over it): a crash leaves the previous file, never half of this one."""
    names = list(columns)
    n = len(columns[names[0]])
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(names)
        cols = [columns[k] for k in names]
        for i in range(n):
            w.writerow([cell(c[i]) for c in cols])
    os.replace(tmp, path)


def cell(v) -> str:
    """One CSV cell: text as is, a number as its repr, NaN empty."""
    if isinstance(v, str):
        return v
    v = float(v)
    return "" if math.isnan(v) else repr(v)


def read_csv(path: Path) -> dict[str, np.ndarray]:
    """Read a log written by ``write_csv``; numeric columns come back as float arrays."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    names, body = rows[0], rows[1:]
    out = {}
    for j, name in enumerate(names):
        raw = [r[j] for r in body]
        try:
            out[name] = np.array([float(x) if x else math.nan for x in raw])
        except ValueError:
            out[name] = np.array(raw, dtype=object)
    return out
