import math

import pytest
from hypothesis import settings

from rdht.model.plant import PlantModel

settings.register_profile("ci", max_examples=60, deadline=None, derandomize=True)
settings.load_profile("ci")

ZETA_T = math.sqrt(2.0) / 2.0


@pytest.fixture(scope="session")
def plant150():
    return PlantModel.from_table1(150)


def tune_argv(freq_hz="32.02", zeta="0.0831", delay_ms="3.75", target_freq_hz="25", target_zeta="0.7071") -> list:
    """``rdht tune`` with the model given as flags; by default Table I's 150 cm plant and the
    paper's target (25 Hz, 0.7071)."""
    return [
        "tune",
        "--freq-hz",
        str(freq_hz),
        "--zeta",
        str(zeta),
        "--delay-ms",
        str(delay_ms),
        "--target-freq-hz",
        str(target_freq_hz),
        "--target-zeta",
        str(target_zeta),
    ]


def ctl_as_version_1(d: dict) -> dict:
    """A version 2 ctl.json dict written as rdht 0.2 wrote it (version 1: no ``filter_2``, no
    ``structure_options``, no f2* coefficients)."""
    import copy

    v1 = copy.deepcopy(d)
    v1["version"] = 1
    del v1["filter_2"], v1["structure_options"]
    v1.pop("filter_source", None)  # version 2's mark of an F given explicitly: 0.2 wrote none
    for k in ("f2b0", "f2b1", "f2b2", "f2a1", "f2a2"):
        del v1["coefficients"][k]
    return v1


def one_line_error(capsys, needle: str) -> str:
    """The captured stderr, asserted to be one ``rdht: error:`` line holding ``needle`` and no
    traceback (how the CLI reports a user error)."""
    err = capsys.readouterr().err
    assert err.startswith("rdht: error:") and needle in err, err
    assert err.count("\n") == 1 and "Traceback" not in err
    return err
