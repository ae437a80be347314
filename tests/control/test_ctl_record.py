"""ctl.json through its record: the file is read into a ControllerRecord without building a
controller, TorqueController.from_record runs the record's stored numbers exactly, and a
record written and read again is the same record."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rdht._validate import InputError
from rdht.control import ctlfile, equations
from rdht.control.controller import TorqueController
from rdht.control.tuning import KbPid
from rdht.model.plant import PlantModel

PLANT = PlantModel(32.02, 0.0831, 3.25e-3)


@pytest.mark.parametrize("structure", ["smith", "filtered_smith"])
def test_a_record_written_and_read_is_the_same_record(structure):
    ctl = TorqueController.design(PLANT, 25.0, 0.7071, structure=structure, design_only=True)
    rec = ctl.record()
    back = ctlfile.record_from_dict(json.loads(json.dumps(ctlfile.record_to_dict(rec))))
    assert back.config == rec.config
    assert back.target == rec.target == ctl.target
    assert back.structure_options == rec.structure_options
    # the stored numbers survive JSON exactly (repr of a float round-trips)
    assert back.coefficients == rec.coefficients


def test_the_loaded_controller_runs_the_stored_numbers_not_recomputed_ones(tmp_path):
    ctl = TorqueController.design(PLANT, 25.0, 0.7071)
    ctl.save(tmp_path / "ctl.json")
    d = json.loads((tmp_path / "ctl.json").read_text())
    # within the file's tolerance (1e-9 relative) the stored c0 differs from the design's: the
    # controller must run the stored one, bit for bit
    stored = d["coefficients"]["c0"] * (1.0 + 1e-12)
    assert stored != d["coefficients"]["c0"]
    d["coefficients"]["c0"] = stored
    rec = ctlfile.record_from_dict(d)
    loaded = TorqueController.from_record(rec, design_only=True)
    assert loaded.coefficients["c0"] == stored
    assert loaded.config.coefficients()["c0"] != stored  # the design's own value, not what runs
    # and it steps like the original up to that difference (the same kernel, the same state)
    a, b = ctl.copy(), TorqueController.from_record(rec)
    ya = [a.step(1.0, 0.1 * k) for k in range(50)]
    yb = [b.step(1.0, 0.1 * k) for k in range(50)]
    # a relative change of 1e-12 in c0 moves the commands by far less than 1e-9 of their size
    np.testing.assert_allclose(yb, ya, rtol=1e-9, atol=0)


def test_a_record_of_continuous_gains_states_them_and_loads_with_the_discrete_ones(tmp_path):
    kb = KbPid(kb_p=0.5, kb_i=40.0, kb_d=0.002, tf_s=0.001)
    ctl = TorqueController(kb, model=PLANT)
    ctl.save(tmp_path / "ctl.json")
    d = json.loads((tmp_path / "ctl.json").read_text())
    assert d["gains"]["kb"] == {"kb_p": 0.5, "kb_i": 40.0, "kb_d": 0.002, "tf_s": 0.001}
    loaded = TorqueController.load(tmp_path / "ctl.json", design_only=True)
    assert loaded.pid == ctl.pid
    assert loaded.given_gains == ctl.pid  # a file holds the discrete gains that run
    assert loaded.coefficients == ctl.coefficients


def test_the_constructor_takes_the_design_record_and_checks_it():
    ctl = TorqueController(
        TorqueController.design(PLANT, 25.0, 0.7071).pid,
        model=PLANT,
        target=(25.0, 0.7071),
        structure_options={},
        design_only=True,
    )
    assert ctl.target == (25.0, 0.7071)
    with pytest.raises(InputError, match=r"target_freq_hz must be a finite number > 0, got -1.0"):
        TorqueController(ctl.pid, model=PLANT, target=(-1.0, 0.7), design_only=True)
    with pytest.raises(InputError, match=r"target must be \(target_freq_hz, target_zeta\) or None"):
        TorqueController(ctl.pid, model=PLANT, target=25.0, design_only=True)
    with pytest.raises(TypeError, match="structure_options must be a dict"):
        TorqueController(ctl.pid, model=PLANT, structure_options=[("zeta", 0.5)], design_only=True)


def test_a_bad_file_names_the_file_and_builds_nothing(tmp_path):
    path = tmp_path / "ctl.json"
    TorqueController.design(PLANT, 25.0, 0.7071, design_only=True).save(path)
    d = json.loads(path.read_text())
    d["torque_limit_nm"] = -1.0
    path.write_text(json.dumps(d))
    with pytest.raises(
        InputError, match=r"controller file .*ctl.json: torque_limit must be a finite number > 0, got -1.0"
    ):
        ctlfile.read_record(path)


def test_coefficients_take_keywords_only():
    cfg = TorqueController.design(PLANT, 25.0, 0.7071, design_only=True).config
    with pytest.raises(TypeError):
        equations.coefficients(1.0, 0.1, 0.0, 0.0, 0.1, 0.0, 19.6, 0.0, 196.0)  # positional: refused
    got = cfg.coefficients()
    assert set(got) == set(equations.PARAMS)
    assert got["nb"] == got["d"] + 2
    assert all(math.isfinite(v) for v in got.values())
