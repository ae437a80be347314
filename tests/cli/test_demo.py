"""``rdht demo``: numbers formatted for people, an honest open-loop settling time."""

import math
import re

import numpy as np
import pytest

from rdht.cli import main
from rdht.cli.demo import demo_rows, record_length_s
from rdht.model.plant import PlantModel


def _true_settling_s(plant: PlantModel, band: float = 0.02) -> float:
    """Last exit of the 2 % band of the continuous open-loop step, on a 10 us grid over 2 s."""
    t = np.arange(0.0, 2.0, 1e-5)
    y = plant.step_response(t)
    return float(t[np.nonzero(np.abs(y - 1.0) > band)[0][-1]])


def test_demo_prints_people_numbers_and_the_true_open_loop_settling(capsys):
    assert main(["demo"]) == 0
    out = capsys.readouterr().out
    assert "xi_t = 0.7071" in out and "0.70710678" not in out
    # no number printed with more digits than a person reads
    assert not re.search(r"\d\.\d{7,}", out), out
    row = next(line for line in out.splitlines() if line.startswith("open loop"))
    settle_ms = float(row.split()[-2])
    true_ms = _true_settling_s(PlantModel.from_table1(150)) * 1e3
    assert true_ms == pytest.approx(227.0, abs=1.0)  # the open-loop settling time of the 150 cm plant, to 1 ms
    # the demo samples at 1 ms: its settling is the first sample after the last exit
    assert true_ms <= settle_ms <= true_ms + 1.0


@pytest.mark.parametrize("cm", [100, 150, 200])
def test_record_is_long_enough_for_every_loop_to_settle(cm):
    rows, record_s = demo_rows(cm, 25.0, math.sqrt(0.5))
    assert record_s == record_length_s(PlantModel.from_table1(cm))
    for row in rows:
        assert math.isfinite(row.settling_time_s), row
        assert row.settling_time_s < 0.75 * record_s, row  # settled well inside the record


def test_a_record_too_short_says_not_settled(capsys, monkeypatch):
    rows, _ = demo_rows(150, 25.0, math.sqrt(0.5), record_s=0.1)
    open_loop = next(r for r in rows if r.name.startswith("open loop"))
    assert math.isnan(open_loop.settling_time_s)  # never the record length
    from rdht.cli import demo

    monkeypatch.setattr(demo, "record_length_s", lambda plant: 0.1)
    assert main(["demo"]) == 0
    row = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("open loop"))
    assert "not settled" in row
