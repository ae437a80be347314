"""ctl.json with the two-section F: round trips, version 1 files, and every bad filter_2 entry
refused in one line."""

import json

import numpy as np
import pytest
from conftest import ctl_as_version_1
from two_section_filter import PLANT
from two_section_filter import filtered as _filtered
from two_section_filter import pid as _pid
from two_section_filter import stream as _stream

from rdht._validate import InputError
from rdht.cli import main
from rdht.control import ctlfile
from rdht.control import equations as eq
from rdht.control.controller import TorqueController

#: the single biquad of the version-1 'filtered_smith' design on the 150 cm plant (rdht before
#: the two-section change, ctl.json version 1)
V1_FILTER = eq.Biquad(
    0.20340770136646394, -0.6691149559850326, 0.4877874236911093, -1.7787214601133063, 0.800801629185847
)


def _ctl_dict():
    return json.loads(json.dumps(ctlfile.controller_to_dict(_filtered())))


def test_filtered_smith_ctl_json_round_trip_runs_the_same_numbers(tmp_path):
    ctl = _filtered()
    p = tmp_path / "ctl.json"
    ctl.save(p)
    d = json.loads(p.read_text())
    assert d["version"] == 2 and d["filter_2"] == ctl.config.error_filter.second.to_dict()
    back = TorqueController.load(p)
    assert back.config.error_filter == ctl.config.error_filter and back.coefficients == ctl.coefficients
    assert np.array_equal(_stream(back), _stream(ctl))


def test_version_1_filtered_smith_file_loads_with_an_identity_second_section(tmp_path):
    old = TorqueController(_pid(), model=PLANT, structure="filtered_smith", error_filter=V1_FILTER)
    old._target = (25.0, 0.7071)
    v1 = ctl_as_version_1(ctlfile.controller_to_dict(old))
    p = tmp_path / "v1.json"
    p.write_text(json.dumps(v1))
    back = TorqueController.load(p)
    assert back.config.error_filter == eq.ErrorFilter(first=V1_FILTER)
    assert back.structure == "filtered_smith"
    assert np.array_equal(_stream(back), _stream(old))
    # and it is re-saved as version 2 with the identity section written out
    q = tmp_path / "v2.json"
    back.save(q)
    d = json.loads(q.read_text())
    assert d["version"] == 2 and d["filter_2"] == eq.Biquad().to_dict()


@pytest.mark.parametrize(
    "mutate, needle",
    [
        (lambda d: d["coefficients"].__setitem__("f2b0", d["coefficients"]["f2b0"] * (1 + 1e-6)), "coefficients.f2b0"),
        (lambda d: d["coefficients"].__setitem__("f2a2", d["coefficients"]["f2a2"] + 1e-6), "coefficients.f2a2"),
        (lambda d: d["filter_2"].__setitem__("a1", d["filter_2"]["a1"] + 1e-4), '"filter_2.a1" = '),
        (lambda d: d["filter_2"].__setitem__("b1", True), '"filter_2.b1" must be a number, got True'),
        (lambda d: d["filter_2"].__setitem__("b2", "0.0"), '"filter_2.b2" must be a number'),
        (lambda d: d["filter_2"].__setitem__("b0", None), '"filter_2.b0" must be a number'),
        (lambda d: d["filter_2"].pop("a2"), '"filter_2.a2" is missing'),
        (lambda d: d.pop("filter_2"), '"filter_2" is missing'),
        (lambda d: d.__setitem__("filter_2", [1, 0, 0, 0, 0]), '"filter_2" must be an object'),
        (lambda d: d["coefficients"].__setitem__("f2b1", False), '"coefficients.f2b1" must be a number'),
        (lambda d: d["coefficients"].pop("f2z1", None) or d["coefficients"].__setitem__("f2z1", 0.0), "unknown"),
        (lambda d: d.__setitem__("version", 1), '"filter_2" is not part of version 1'),
        (lambda d: d.__setitem__("version", True), '"version" True is not supported'),
        (
            lambda d: (d["filter_2"].__setitem__("a2", 1.0), d["coefficients"].__setitem__("f2a2", 1.0)),
            "outside the unit circle",
        ),
    ],
)
@pytest.mark.parametrize("command", ["export", "run"])
def test_bad_filter_2_is_a_one_line_cli_error(tmp_path, capsys, mutate, needle, command):
    d = _ctl_dict()
    mutate(d)
    p = tmp_path / "ctl.json"
    p.write_text(json.dumps(d))
    if command == "export":
        argv = ["export", str(p), "--target", "c", "--out", str(tmp_path / "out")]
    else:
        argv = ["run", str(p), "--io", "twin", "--setpoint", "step:1", "--duration", "0.05"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err and "Traceback" not in err, err
    assert not (tmp_path / "out").exists()


def test_version_1_file_with_f2_coefficients_is_refused(tmp_path):
    v1 = ctl_as_version_1(_ctl_dict())
    v1["coefficients"]["f2b0"] = 1.0
    p = tmp_path / "v1.json"
    p.write_text(json.dumps(v1))
    with pytest.raises(InputError, match="version 1 have no entries"):
        TorqueController.load(p)


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity"])
def test_non_finite_json_literal_in_filter_2_is_refused(tmp_path, capsys, literal):
    text = json.dumps(_ctl_dict(), indent=1)
    text = text.replace('"filter_2": {\n  "b0": 1.0', f'"filter_2": {{\n  "b0": {literal}', 1)
    assert literal in text
    p = tmp_path / "ctl.json"
    p.write_text(text)
    assert main(["export", str(p), "--target", "st", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "not a finite number" in err and "\n" not in err


def test_structure_options_survive_ctl_json_so_retune_keeps_them(tmp_path):
    """Was a bug (src/rdht/control/ctlfile.py controller_to_dict / controller_from_dict; pre-existing
    with the old 'ratio', now two options): ctl.json does not carry structure_options, so a
    loaded filtered_smith controller designed with freq_ratio=1.5, zeta=0.4 is retuned with the
    defaults 1.2 / 0.5: retune after load silently changes F's poles."""
    opts = {"freq_ratio": 1.5, "zeta": 0.4}
    ctl = _filtered(**opts)
    p = tmp_path / "ctl.json"
    ctl.save(p)
    back = TorqueController.load(p)
    back.retune(20.0, 0.8)
    ref = TorqueController.design(PLANT, 20.0, 0.8, structure="filtered_smith", structure_options=opts)
    assert back.config.error_filter == ref.config.error_filter
