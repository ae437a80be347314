"""The run log (rdht.run.log): spilled in chunks, read back whole with its units."""

import json
import math

import numpy as np
import pytest

from rdht.ident.io import read_log
from rdht.run.log import COLUMNS, RunLog


def test_log_spills_chunks_and_reads_back(tmp_path):
    path = tmp_path / "log.csv"
    log = RunLog(path, chunk_rows=7)
    for k in range(23):
        log.row(k * 1e-3, k, 1.0, 0.5 * k, math.nan, -0.25 * k, k % 3, 10.0 + k)
    assert log.data().shape == (23, len(COLUMNS))
    assert log.close() == 23
    r = read_log(path, ["command", "T_p", "seq", "latency_us"])
    np.testing.assert_allclose(r["T_p"], 0.5 * np.arange(23))
    np.testing.assert_allclose(r["command"], -0.25 * np.arange(23))
    assert r.fs_hz == pytest.approx(1000.0)
    assert path.read_text().splitlines()[0] == ",".join(COLUMNS)
    units = json.loads((tmp_path / "log.csv.units.json").read_text())
    assert units["units"] == {
        "t": "s",
        "seq": "1",
        "setpoint": "Nm",
        "T_p": "Nm",
        "T_o": "Nm",
        "command": "Nm",
        "fault": "1",
        "latency_us": "us",
    }
