"""``rdht hri`` and ``rdht bench hri-chirp``: the JSON contract, the port-chirp log and its units,
and the one-sentence refusals."""

import contextlib
import io
import json
import os

import numpy as np
import pytest
from conftest import tune_argv

from rdht.cli import main
from rdht.ident import excitation


@pytest.fixture(scope="module")
def ctl(tmp_path_factory):
    d = tmp_path_factory.mktemp("hri")
    path = str(d / "ctl.json")
    assert main([*tune_argv(), "--save", path]) == 0
    return path


@pytest.fixture(scope="module")
def chirp_log(ctl, tmp_path_factory):
    path = str(tmp_path_factory.mktemp("hri_log") / "hri.csv")
    assert main(["bench", "hri-chirp", ctl, "--duration", "6", "--out", path]) == 0
    return path


@pytest.fixture(scope="module")
def twin_report(ctl, tmp_path_factory):
    """``rdht hri CTL --json --grid 3 --plot hri.png``: the report on the twin's own output side
    (read by the tests that compare a file's output side with it) and its plot's path."""
    png = tmp_path_factory.mktemp("hri_plot") / "hri.png"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["hri", ctl, "--json", "--grid", "3", "--plot", str(png)]) == 0
    return json.loads(out.getvalue()), png


def _error(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rdht: error: ")
    return err[0]


def test_json_has_the_issue_keys(twin_report):
    # the fixture's report: a 3 x 3 grid (of stiffness and damping, at two inertias) is as
    # much a grid of the JSON as a larger one
    d, png = twin_report
    for key in ("passive", "min_real_part", "non_passive_band_hz", "stable_region", "zwidth"):
        assert key in d
    assert len(d["stable_region"]) == 3 * 3 * 2
    p = d["stable_region"][0]
    assert set(p) == {"stiffness_nm_per_rad", "damping_nms_per_rad", "inertia_kgm2", "stable"}
    assert {z["damping_nms_per_rad"] for z in d["zwidth"]} >= {0.0}
    assert set(d["zwidth"][0]) == {"damping_nms_per_rad", "max_stiffness_nm_per_rad"}
    assert png.stat().st_size > 1000


def test_port_chirp_log_and_its_analysis(ctl, chirp_log, capsys):
    with open(chirp_log) as fh:
        assert fh.readline().strip() == "t,setpoint,T_d,T_p,T_o,theta_o"
    with open(excitation.units_path(chirp_log)) as fh:
        units = json.load(fh)["units"]
    assert units["theta_o"] == "rad" and units["T_o"] == "Nm"
    capsys.readouterr()
    assert main(["hri", ctl, "--port-frf", chirp_log, "--json", "--grid", "4"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["fit_quality"] == "good" and d["source"] == "port FRF"
    assert d["passive"] is False  # the twin's measured port is not passive either
    assert d["zwidth"] == []


def test_a_port_frf_with_too_little_coherence_is_refused(ctl, tmp_path, capsys):
    f = np.linspace(1.0, 150.0, 100)
    path = tmp_path / "frf.csv"
    excitation.write_columns(
        path, {"freq_hz": f, "re": np.ones(f.size), "im": f, "coherence": np.where(f < 90.0, 0.4, 0.95)}
    )
    assert main(["hri", ctl, "--port-frf", str(path)]) == 2
    assert "coherence >= 0.9" in _error(capsys)
    assert main(["hri", ctl, "--port-frf", str(path), "--allow-poor-fit", "--json", "--grid", "3"]) == 0
    assert json.loads(capsys.readouterr().out)["fit_quality"] == "poor"


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (
            {"stiffness_nm_per_rad": [0.4, 500], "damping_nms_per_rad": [0.1, 1], "inertia_kgm2": [0.04, 0.1]},
            "outside the documented",
        ),
        ({"stiffness_nm_per_rad": [-1, 5], "damping_nms_per_rad": [0.1, 1], "inertia_kgm2": [0.04, 0.1]}, ">= 0"),
        ({"stiffness_nm_per_rad": [5, 1], "damping_nms_per_rad": [0.1, 1], "inertia_kgm2": [0.04, 0.1]}, "low <= high"),
        ({"stiffness_nm_per_rad": [1, 5], "inertia_kgm2": [0.04, 0.1]}, "'damping_nms_per_rad' must be a"),
    ],
)
def test_bad_human_files_are_refused_in_one_sentence(ctl, tmp_path, capsys, content, match):
    path = tmp_path / "human.json"
    path.write_text(json.dumps(content))
    assert main(["hri", ctl, "--human", str(path)]) == 2
    assert match in _error(capsys)


def test_a_non_finite_human_value_is_refused(ctl, tmp_path, capsys):
    path = tmp_path / "human.json"
    path.write_text('{"stiffness_nm_per_rad": [1, NaN], "damping_nms_per_rad": [0.1, 1], "inertia_kgm2": [0.04, 0.1]}')
    assert main(["hri", ctl, "--human", str(path)]) == 2
    assert "not a finite number" in _error(capsys)


def test_plant_and_port_frf_together_are_refused(ctl, chirp_log, capsys, tmp_path):
    assert main(["hri", ctl, "--plant", "p.json", "--port-frf", chirp_log]) == 2
    assert "not both" in _error(capsys)
    assert not os.path.exists(tmp_path / "x.png")


def test_plant_file_and_output_side_file(ctl, twin_report, tmp_path, capsys):
    from rdht.model.plant import PlantModel
    from rdht.model.plantfile import PlantFile

    plant = tmp_path / "plant.json"
    PlantFile(PlantModel(32.02, 0.0831, 0.00325), "sampled", 1e-3).save(plant)
    side = tmp_path / "side.json"
    d = {"stiffness_nm_per_rad": 769.0, "link_inertia_kgm2": 0.015, "damping_nms_per_rad": 0.5}
    side.write_text(json.dumps(d))
    assert main(["hri", ctl, "--plant", str(plant), "--output-side", str(side), "--json", "--grid", "3"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert "side.json" in out["source"] and "plant.json" in out["source"]
    # more damping at the output than the twin's viscous 0.02: the effective damping is higher
    assert out["min_real_part"] > twin_report[0]["min_real_part"]
    side.write_text(json.dumps({**d, "stiffnes": 1.0}))
    assert main(["hri", ctl, "--output-side", str(side)]) == 2
    assert "unknown key 'stiffnes'" in _error(capsys)
    side.write_text(json.dumps({**d, "damping_nms_per_rad": -1}))
    assert main(["hri", ctl, "--output-side", str(side)]) == 2
    assert "damping_nms_per_rad must be" in _error(capsys)


@pytest.mark.parametrize(
    ("flags", "match"),
    [
        (["--velocity-amplitude", "0"], "--velocity-amplitude must lie in (0, 10]"),
        (["--f0", "10", "--f1", "5"], "0 < f0 < f1 < Nyquist"),
        (["--setpoint", "30"], "exceeds the motor's 19.6 Nm"),
    ],
)
def test_hri_chirp_refuses_bad_flags(ctl, tmp_path, capsys, flags, match):
    out = tmp_path / "x.csv"
    assert main(["bench", "hri-chirp", ctl, "--out", str(out), *flags]) == 2
    assert match in _error(capsys)
    assert not out.exists()


def test_output_side_file_with_the_motor_side_is_the_twins(ctl, twin_report, tmp_path, capsys):
    # the twin's own output side written as a file (the motor side given, the transmission
    # solved) reproduces the default report exactly; without a stiffness or a motor side it is
    # refused in one sentence
    import dataclasses

    from rdht.twin.hri import output_side
    from rdht.twin.params import paper_bench

    side = tmp_path / "side.json"
    d = {k: v for k, v in dataclasses.asdict(output_side(paper_bench(1.5))).items() if v is not None}
    side.write_text(json.dumps(d))
    assert main(["hri", ctl, "--output-side", str(side), "--json", "--grid", "3"]) == 0
    from_file = json.loads(capsys.readouterr().out)
    assert from_file["min_real_part"] == twin_report[0]["min_real_part"]
    assert from_file["stable_region"] == twin_report[0]["stable_region"]
    del d["motor_inertia_kgm2"]
    side.write_text(json.dumps(d))
    assert main(["hri", ctl, "--output-side", str(side)]) == 2
    assert "'stiffness_nm_per_rad' is missing" in _error(capsys)
    side.write_text(json.dumps({**d, "stiffness_nm_per_rad": 769.0, "motor_inertia_kgm2": 0.0164}))
    assert main(["hri", ctl, "--output-side", str(side)]) == 2
    assert "not both" in _error(capsys)
