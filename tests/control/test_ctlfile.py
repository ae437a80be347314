"""ctl.json (rdht.control.ctlfile): round trips that run the same numbers, version 1 files, explicit
gains, and every validator firing."""

import json
import math
import os

import numpy as np
import pytest
from conftest import ctl_as_version_1

from rdht.control import equations
from rdht.control.controller import TorqueController
from rdht.control.tuning import DiscretePid
from rdht.model.plant import PlantModel


def _stream(ctl, n=300):
    rng = np.random.default_rng(5)
    return np.array([ctl.step(r, y) for r, y in zip(np.sin(np.arange(n) * 0.05) * 5, rng.normal(size=n), strict=True)])


def test_controller_file_round_trip_runs_the_same_numbers(tmp_path):
    ctl = TorqueController.design(PlantModel.from_table1(150), 25.0, 0.7071, safe_output=0.5)
    path = tmp_path / "ctl.json"
    ctl.save(path)
    d = json.loads(path.read_text())
    assert d["format"] == "rdht-controller" and d["version"] == 2 and d["structure"] == "smith"
    assert d["plant"]["convention"] == "sampled" and d["target"] == {"freq_hz": 25.0, "zeta": 0.7071}
    assert set(d["coefficients"]) == set(equations.PARAMS)
    assert d["gains"]["kb"]["kb_p"] == pytest.approx(0.0918, abs=1e-4)  # (7), Table II
    assert d["fault_policy"]["bits"]["4"].startswith("internal state")
    back = TorqueController.load(path)
    assert back.coefficients == ctl.coefficients and back.target == ctl.target
    assert np.array_equal(_stream(back), _stream(ctl))
    assert os.listdir(tmp_path) == ["ctl.json"]


def test_controller_file_version_1_still_loads(tmp_path):
    """A ctl.json of rdht 0.2 (version 1: one filter section, no f2* coefficients) loads with an
    identity second section and runs what it ran then: the one-section F of the file, exactly."""
    from rdht.control import structures

    plant = PlantModel.from_table1(150)
    old_f = structures.Biquad(0.23, -0.73, 0.5256, -1.7787, 0.8008)  # a one-section F as v1 stored
    ctl = TorqueController.design(plant, 25.0, 0.7071, structure="filtered_smith")
    ctl = TorqueController(ctl.pid, model=plant, structure="filtered_smith", error_filter=old_f)
    ctl.save(tmp_path / "v2.json")
    d = ctl_as_version_1(json.loads((tmp_path / "v2.json").read_text()))
    (tmp_path / "v1.json").write_text(json.dumps(d))
    back = TorqueController.load(tmp_path / "v1.json")
    assert back.config.error_filter == structures.ErrorFilter(first=old_f)
    assert back.coefficients == ctl.coefficients
    assert np.array_equal(_stream(back), _stream(ctl))
    d["filter_2"] = {"b0": 1.0, "b1": 0.0, "b2": 0.0, "a1": 0.0, "a2": 0.0}
    (tmp_path / "bad.json").write_text(json.dumps(d))
    with pytest.raises(ValueError, match='"filter_2" is not part of version 1'):
        TorqueController.load(tmp_path / "bad.json")


def test_controller_file_explicit_gains(tmp_path):
    ctl = TorqueController(DiscretePid(c0=0.5, r_i=0.1, r_f=-0.2, a=0.8, dt_s=1e-3), smith=False)
    ctl.save(tmp_path / "c.json")
    d = json.loads((tmp_path / "c.json").read_text())
    assert d["plant"] is None and d["target"] is None and d["gains"]["kb"] is None
    back = TorqueController.load(tmp_path / "c.json")
    assert np.array_equal(_stream(back), _stream(ctl))


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda d: d.update(version=3), '"version" 3 is not supported'),
        (lambda d: d.update(version=True), '"version" True is not supported'),
        (lambda d: d.pop("filter_2"), '"filter_2" is missing'),
        (lambda d: d.update(version=2.0), '"version" 2.0 is not supported'),
        (lambda d: d["filter_2"].update(b3=0.0), '"filter_2" has unknown entries'),
        (lambda d: d.update(structure_options={"zeta": 0.5}), '"structure_options" must be empty'),
        (lambda d: d.update(structure_options={"zeta": "x"}), '"structure_options.zeta" must be a finite number'),
        (lambda d: d.update(format="rdht-plant"), '"format" must be "rdht-controller"'),
        (lambda d: d.update(structure="nope"), "\"structure\" 'nope' is not known"),
        (lambda d: d.update(smith="yes"), '"smith" must be true or false'),
        (lambda d: d.pop("dt_s"), '"dt_s" is missing'),
        (lambda d: d["gains"]["discrete"].pop("c0"), '"gains.discrete.c0" is missing'),
        (lambda d: d["plant"].update(zeta="0.1"), '"plant.zeta" must be a number'),
        (lambda d: d["plant"].update(convention="continuous"), '"plant.convention" must be "sampled"'),
        (lambda d: d["coefficients"].update(c0=d["coefficients"]["c0"] * 1.01), "does not match the design"),
        (lambda d: d["coefficients"].update(d=7), '"coefficients.d" must be the integer 3'),
        (lambda d: d["coefficients"].update(extra=1.0), "unknown entries"),
        (lambda d: d.update(torque_limit_nm=-1.0), "torque_limit"),
        (lambda d: d["filter"].update(a2=1.5), "poles on or outside the unit circle"),
    ],
)
def test_controller_file_validation(tmp_path, mutate, match):
    ctl = TorqueController.design(PlantModel.from_table1(150), 25.0, 0.7071)
    d = json.loads(json.dumps(__import__("rdht.control.ctlfile", fromlist=["x"]).controller_to_dict(ctl)))
    mutate(d)
    p = tmp_path / "ctl.json"
    p.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=match):
        TorqueController.load(p)


def test_controller_file_non_finite_and_missing(tmp_path):
    with pytest.raises(ValueError, match=r"controller file .* does not exist"):
        TorqueController.load(tmp_path / "none.json")
    p = tmp_path / "inf.json"
    TorqueController.design(PlantModel.from_table1(150), 25.0, 0.7071).save(p)
    p.write_text(p.read_text().replace('"dt_s": 0.001', '"dt_s": Infinity'))
    with pytest.raises(ValueError, match="not valid JSON"):
        TorqueController.load(p)


def test_design_only_controller_saves_the_same_file_and_loads_as_one_that_runs(tmp_path):
    # `rdht tune --save` writes ctl.json from a design-only controller
    for structure in ("smith", "filtered_smith"):
        plant = PlantModel.from_table1(150)
        TorqueController.design(plant, 25.0, 0.7071, structure=structure).save(tmp_path / "run.json")
        TorqueController.design(plant, 25.0, 0.7071, structure=structure, design_only=True).save(tmp_path / "des.json")
        assert (tmp_path / "des.json").read_bytes() == (tmp_path / "run.json").read_bytes()
        back = TorqueController.load(tmp_path / "des.json")
        assert not back.design_only and math.isfinite(back.step(1.0, 0.0))
