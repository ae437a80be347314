"""A ctl.json whose parts disagree (fault policy, target against gains) is refused on load."""

import pytest

from rdht.control.controller import TorqueController
from rdht.model.plant import PlantModel


@pytest.fixture
def ctl_json(tmp_path):
    path = tmp_path / "ctl.json"
    TorqueController.design(PlantModel.from_table1(150), 25.0, 0.7071, dt=1e-3).save(path)
    return path


def _edited(tmp_path, ctl_json, edit, name="edited.json"):
    import json

    d = json.loads(ctl_json.read_text())
    edit(d)
    p = tmp_path / name
    p.write_text(json.dumps(d))
    return p


def test_ctl_file_whose_parts_disagree_is_refused(tmp_path, ctl_json):
    """A ctl.json with fault_policy.safe_output_nm 5 (top level 0) or a target edited from 25 to
    40 Hz with the 25 Hz gains loaded without a word: the file said one thing and ran another."""
    from rdht._validate import InputError

    p = _edited(tmp_path, ctl_json, lambda d: d["fault_policy"].update(safe_output_nm=5.0))
    with pytest.raises(InputError, match=r'"fault_policy.safe_output_nm" = 5.0 differs from "safe_output_nm"'):
        TorqueController.load(p)
    p = _edited(tmp_path, ctl_json, lambda d: d["target"].update(freq_hz=40.0))
    with pytest.raises(InputError, match=r'"gains.discrete.c0" = .* is not the design for the "target"'):
        TorqueController.load(p)
    assert TorqueController.load(ctl_json).target == (25.0, 0.7071)  # the file as written loads
