"""rdht tune with the filtered Smith structure: both sections printed, and the smith design never
blocked by a plant filtered_smith cannot serve."""

import json

import pytest

from rdht.cli import main
from rdht.control import structures
from rdht.control.controller import TorqueController
from rdht.control.tuning import tune_discrete
from rdht.model.plant import PlantModel


def test_tune_cli_filtered_smith_prints_both_sections(capsys):
    argv = ["tune", "--freq-hz", "32.02", "--zeta", "0.0831", "--delay-ms", "3.75"]
    argv += ["--target-freq-hz", "25", "--target-zeta", "0.7071", "--structure", "filtered_smith", "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["structure"] == "filtered_smith"
    f = structures.design_filter(
        PlantModel(32.02, 0.0831, 3.25e-3), tune_discrete(PlantModel(32.02, 0.0831, 3.25e-3), 25, 0.7071, 1e-3)
    )
    assert out["filter"] == pytest.approx(f.first.to_dict(), rel=1e-12)
    assert out["filter_2"] == pytest.approx(f.second.to_dict(), rel=1e-12)


def test_tune_smith_on_an_overdamped_plant_is_not_blocked_by_filtered_smith(capsys):
    """Was a bug (src/rdht/cli/tune.py:82, pre-existing, a traceback before the change, a one-line
    error now): 'rdht tune --structure smith' designs every structure for the side-by-side
    table, and filtered_smith has no design for a plant with real sampled poles, so the
    smith design the user asked for (which exists) is refused with exit 2."""
    TorqueController.design(PlantModel(32.0, 1.2, 3.25e-3), 25.0, 0.7071)  # the smith design exists
    argv = ["tune", "--freq-hz", "32", "--zeta", "1.2", "--delay-ms", "3.75"]
    argv += ["--target-freq-hz", "25", "--target-zeta", "0.7071", "--structure", "smith"]
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 0, err
