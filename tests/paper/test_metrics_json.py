"""metrics.json holds plain JSON: numpy scalars as numbers, non-finite values as null, keys as
strings."""

from __future__ import annotations

import json
import math

import numpy as np

from rdht.paper import metrics


def test_numpy_and_non_finite_values_become_plain_json(tmp_path):
    data = {
        1: np.float64(0.5),
        "n": np.int64(3),
        "ok": np.bool_(True),
        "bad": [math.nan, np.float32(np.inf), -math.inf],
        "t": (1, 2.5),
        "s": "text",
        "none": None,
    }
    path = tmp_path / "m.json"
    metrics.write(str(path), data)
    back = json.loads(path.read_text())
    assert back == {"1": 0.5, "n": 3, "ok": True, "bad": [None, None, None], "t": [1, 2.5], "s": "text", "none": None}
    assert isinstance(back["n"], int) and isinstance(back["ok"], bool)
    assert "NaN" not in path.read_text() and "Infinity" not in path.read_text()  # strict JSON
