"""The workflow is library calls: what ``rdht identify``, ``rdht tune``, ``rdht robust`` and ``rdht
export`` print and write is what :mod:`rdht.workflow` returns, so a script gets the same numbers,
text and files as the command line; and ``rdht`` exposes the whole workflow, lazily."""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys

import pytest

import rdht
from rdht import workflow
from rdht._validate import InputError
from rdht.cli import main
from rdht.model.plantfile import load_plant
from rdht.twin import Bench, paper_bench

TARGET = ["--target-freq-hz", "25", "--target-zeta", "0.7071"]
SUBPACKAGES = ("cli", "control", "export", "ident", "model", "paper", "run", "studio", "twin", "workflow")


@pytest.fixture(scope="module")
def measured(tmp_path_factory):
    """A twin chirp of the 150 cm bench and its plant.json (``rdht identify --save``), in a folder
    of their own."""
    d = tmp_path_factory.mktemp("workflow_calls")
    Bench(paper_bench(1.5), seed=2).chirp(0.0, 100.0, 8.0, 0.5).to_csv(d / "chirp.csv")
    here = os.getcwd()
    os.chdir(d)
    try:
        assert main(["identify", "chirp.csv", "--save", "plant.json"]) == 0
    finally:
        os.chdir(here)
    return d


def _cli(capsys, argv, cwd) -> tuple[str, str]:
    """(stdout, stderr) of ``rdht ARGV`` run in ``cwd``, which must succeed."""
    here = os.getcwd()
    os.chdir(cwd)
    try:
        capsys.readouterr()
        assert main(argv) == 0
        cap = capsys.readouterr()
    finally:
        os.chdir(here)
    return cap.out, cap.err


#: the reports already computed, by (folder, structure, target): a report is a frozen result of
#: pure design math, so the tests that read the same one share it
_REPORTS: dict = {}


def _report(cwd, structure: str, target_hz: float = 25.0) -> workflow.TuneReport:
    key = (str(cwd), structure, target_hz)
    if key not in _REPORTS:
        _REPORTS[key] = _fresh_report(cwd, structure, target_hz)
    return _REPORTS[key]


def _fresh_report(cwd, structure: str, target_hz: float) -> workflow.TuneReport:
    here = os.getcwd()
    os.chdir(cwd)
    try:
        pf = load_plant("plant.json")
        return workflow.tune_report(
            pf.sampled_plant(1e-3), target_hz, 0.7071, 1e-3, structure=structure, convention=pf.convention,
            delay_given_s=pf.plant.delay_s, plant_file=pf, plant_path="plant.json",
        )  # fmt: skip
    finally:
        os.chdir(here)


@pytest.mark.parametrize(("structure", "target_hz"), [("smith", 25.0), ("auto", 25.0), ("filtered_smith", 45.0)])
def test_the_tune_report_is_what_rdht_tune_prints(measured, capsys, structure, target_hz):
    argv = ["tune", "--plant", "plant.json", "--target-freq-hz", f"{target_hz:g}", "--target-zeta", "0.7071"]
    argv += ["--structure", structure]
    rep = _report(measured, structure, target_hz)
    out, err = _cli(capsys, [*argv, "--json"], measured)
    assert json.loads(out) == json.loads(json.dumps(rep.to_dict(), allow_nan=False))
    assert err == "".join(f"rdht: warning: {w}\n" for w in rep.messages())
    text, _ = _cli(capsys, argv, measured)
    assert text == rep.to_text() + "\n"
    # the refusal is the rule of save_refusal: a target past the certified set (55 Hz for
    # smith here) is refused, one inside it is not
    if structure == "smith":
        assert rep.refusal is None
    assert rep.robust["source"] == "plant.json (its stored FRF)"


def test_a_refused_design_is_saved_only_when_forced(measured, capsys):
    rep = _report(measured, "smith", 55.0)
    assert rep.refusal is not None and "outside the targets plant.json (its stored FRF) certifies" in rep.refusal
    here = os.getcwd()
    os.chdir(measured)
    try:
        assert main(["tune", "--plant", "plant.json", "--target-freq-hz", "55", *TARGET[2:], "--save", "x.json"]) == 2
        assert not os.path.exists("x.json")
        assert f"rdht: error: not saved: {rep.refusal}; --force saves it anyway" in capsys.readouterr().err
    finally:
        os.chdir(here)


def test_identification_and_certificate_texts_are_the_commands(measured, capsys):
    here = os.getcwd()
    os.chdir(measured)
    try:
        found = workflow.identify_plant("chirp.csv")
        cert = workflow.certify_plant(load_plant("plant.json"), 0.7071, 1e-3, target_freq_hz=25.0)
    finally:
        os.chdir(here)
    out, _ = _cli(capsys, ["identify", "chirp.csv"], measured)
    assert out == workflow.identification_text(found, "chirp.csv") + "\n"
    out, _ = _cli(capsys, ["robust", "plant.json", "--target-zeta", "0.7071"], measured)
    assert out == workflow.certificate_text(cert, "plant.json") + "\n"
    # the identified plant file is the one rdht identify --save wrote
    assert found.plant_file.plant == load_plant(measured / "plant.json").plant


@pytest.mark.parametrize("target", ["c", "st"])
def test_export_files_are_what_rdht_export_writes(measured, capsys, tmp_path, target):
    ctl = _report(measured, "filtered_smith").controller
    ctl.save(tmp_path / "ctl.json")
    files = workflow.export_files(rdht.load_controller(tmp_path / "ctl.json", design_only=True), target)
    _cli(capsys, ["export", "ctl.json", "--target", target, "--out", "out"], tmp_path)
    assert sorted(os.listdir(tmp_path / "out")) == sorted(files)
    for name, text in files.items():
        assert (tmp_path / "out" / name).read_text() == text
    written = workflow.export_controller(ctl, tmp_path, target)
    assert sorted(os.path.basename(p) for p in written) == sorted(files)


def test_an_unknown_export_target_is_refused(measured):
    with pytest.raises(InputError, match=r"target must be one of c, st, fmu, got 'vhdl'"):
        workflow.export_files(_report(measured, "smith").controller, "vhdl")


def test_rdht_exposes_the_whole_workflow():
    want = {
        "identify_log", "identify_plant", "fit_sopdt", "estimate_frf", "read_log", "plant_file", "load_plant",
        "PlantFile", "tune", "tune_report", "TorqueController", "load_controller", "save_controller",
        "certify_design", "certify_plant", "certify_log", "save_refusal", "export_controller", "export_files",
    }  # fmt: skip
    assert want <= set(rdht.__all__)
    for name in rdht.__all__:
        value = getattr(rdht, name)
        assert value.__doc__, name
    assert rdht.tune_report is workflow.tune_report and rdht.load_plant is load_plant
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        rdht.nothing  # noqa: B018


@pytest.mark.parametrize("package", SUBPACKAGES)
def test_every_subpackage_declares_what_it_exports(package):
    mod = importlib.import_module(f"rdht.{package}")
    assert mod.__all__, package
    names: dict = {}
    exec(f"from rdht.{package} import *", names)  # what __all__ promises (submodules included)
    for name in mod.__all__:
        assert names.get(name) is not None, f"rdht.{package}.{name}"


def test_import_rdht_loads_nothing_of_the_workflow():
    """The names are loaded on first use: ``import rdht`` imports neither numpy nor a subpackage."""
    code = "import sys, rdht; print(sorted(m for m in sys.modules if m.startswith(('rdht.', 'numpy'))))"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    assert json.loads(out.stdout.replace("'", '"')) == ["rdht._version"]
