"""Logs with lost samples (an rdht run log over a lossy link): refused by default, filled on request."""

import numpy as np
import pytest

from rdht.cli import main
from rdht.ident import excitation
from rdht.ident.identify import identify_log
from rdht.ident.io import LogError, read_log
from rdht.model.plant import PlantModel

PLANT = PlantModel(32.02, 0.0831, 3.25e-3)


def _log(path, lost_rows):
    ex = excitation.chirp(0, 100, 10, 0.5)
    y = PLANT.discretize(1e-3).simulate(ex.value)
    u = ex.value.copy()
    u[lost_rows] = np.nan  # a lost sample: neither the measurement nor the command is known
    y[lost_rows] = np.nan
    # written as a device or rdht run writes it (the tool's own writer refuses non-finite values)
    np.savetxt(path, np.column_stack([ex.t_s, u, y]), delimiter=",", header="t,command,T_p", comments="")
    return path


def test_lost_samples_are_refused_then_filled_on_request(tmp_path, capsys):
    rng = np.random.default_rng(0)
    lost = np.sort(rng.choice(np.arange(10, 9990), size=300, replace=False))  # 3 %, isolated or short runs
    path = _log(tmp_path / "run.csv", lost)
    assert main(["identify", str(path), "--input", "command", "--output", "T_p"]) == 2
    assert "--fill-gaps" in capsys.readouterr().err
    res = identify_log(path, "command", "T_p", fill_gaps=True)
    assert res.log.filled == {"command": 300, "T_p": 300}
    # 3 % of the samples replaced by interpolation: the fit stays within 1 % / 10 % / 0.1 ms
    assert abs(res.fit.plant.freq_hz / PLANT.freq_hz - 1) < 0.01
    assert abs(res.fit.plant.zeta / PLANT.zeta - 1) < 0.1
    assert abs(res.fit.plant.delay_s - PLANT.delay_s) < 1e-4
    assert main(["identify", str(path), "--input", "command", "--output", "T_p", "--fill-gaps"]) == 0
    assert "lost samples filled by interpolation (300 in 'command', 300 in 'T_p')" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("rows", "match"),
    [
        (np.arange(100, 120), "longest run 20"),  # 20 in a row: too long to interpolate
        (np.arange(0, 3), "start or end"),
        (np.arange(0, 10000, 5)[1:], "1999 non-finite samples"),  # 20 % of the rows
    ],
)
def test_gaps_that_cannot_be_filled_honestly_are_refused(tmp_path, rows, match):
    path = _log(tmp_path / "bad.csv", rows)
    with pytest.raises(LogError, match=match):
        read_log(path, ["command", "T_p"], fill_gaps=True)
