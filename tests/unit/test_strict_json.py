"""The JSON files the CLI writes besides the mission's summary (simulate's summary.json, the
emulator's report) are strict: NaN and infinities become null, numpy scalars plain numbers."""

import json
import math

import numpy as np

from gcs.report.jsonfile import dumps


def test_non_finite_numbers_are_written_as_null():
    text = dumps(
        {
            "rms": float("nan"),
            "max": np.float64("inf"),
            "runs": [{"n": np.int64(3), "t": (1.5, -math.inf)}],
            "v": np.array([1.0, np.nan]),
        }
    )
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text, parse_constant=lambda c: 1 / 0) == {
        "rms": None,
        "max": None,
        "runs": [{"n": 3, "t": [1.5, None]}],
        "v": [1.0, None],
    }
