"""plant.json stands on its own: ``rdht tune --plant`` and ``rdht robust`` certify from the FRF it
stores, whatever became of the log, and a version 1 file uses its log only when the sha256
matches (else one line saying why)."""

from __future__ import annotations

import functools
import json
import os
import pathlib
import shutil
import tempfile

import numpy as np
import pytest

from rdht import workflow
from rdht.cli import main
from rdht.ident.excitation import units_path
from rdht.ident.identify import file_sha256
from rdht.model.plantfile import MeasuredFRF, PlantFile, load_plant
from rdht.twin import Bench, paper_bench

TARGET = ["--target-freq-hz", "25", "--target-zeta", "0.7071"]


@functools.cache
def _bench_chirp(hose_m, seed):
    return Bench(paper_bench(hose_m), seed=seed).chirp(0.0, 100.0, 8.0, 0.5)


@functools.cache
def _chirp_files(hose_m, seed):
    """The text of a twin chirp log and of its units sidecar (the ``file`` they name left out),
    simulated and written once per bench and seed: the module's tests write the same few."""
    with tempfile.TemporaryDirectory() as d:
        path = pathlib.Path(d) / "log.csv"
        _bench_chirp(hose_m, seed).to_csv(path)
        units = json.loads(pathlib.Path(units_path(path)).read_text())
        return path.read_bytes(), units


def _chirp(path, hose_m=1.5, seed=2, rename=None, lose=()):
    """A twin chirp log; ``rename`` maps column names, ``lose`` row indices whose T_p is lost."""
    text, units = _chirp_files(hose_m, seed)
    pathlib.Path(units_path(path)).write_text(json.dumps({**units, "file": path.name}, indent=2) + "\n")
    path.write_bytes(text)
    if rename or lose:
        lines = path.read_text().splitlines()
        header = lines[0].split(",")
        i = header.index("T_p")
        for k in lose:
            cells = lines[k + 1].split(",")
            cells[i] = "nan"
            lines[k + 1] = ",".join(cells)
        lines[0] = ",".join((rename or {}).get(h, h) for h in header)
        path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def renamed(tmp_path_factory):
    """A log whose columns are time / cmd / press, identified with --time-column time."""
    d = tmp_path_factory.mktemp("renamed")
    log = _chirp(d / "mylog.csv", rename={"t": "time", "T_d": "cmd", "T_p": "press"})
    plant = d / "plant.json"
    argv = ["identify", str(log), "--input", "cmd", "--output", "press", "--time-column", "time"]
    assert main([*argv, "--save", str(plant)]) == 0
    return log, plant


def _tune_json(capsys, plant, *extra):
    assert main(["tune", "--plant", str(plant), *TARGET, "--json", *extra]) == 0
    cap = capsys.readouterr()
    return json.loads(cap.out), cap.err


#: ``rdht tune --plant P --json`` of the module's unchanged plant files, by path: the output of
#: pure design math on a file no test modifies, so the tests that read the same one share it
_TUNED: dict = {}


def _tuned_json(capsys, plant):
    """:func:`_tune_json` of ``plant`` as it is now, computed once per plant file of the module."""
    if str(plant) not in _TUNED:
        _TUNED[str(plant)] = _tune_json(capsys, plant)
    return _TUNED[str(plant)]


def test_a_log_read_with_a_named_time_column_is_certified_from_the_stored_frf(renamed, capsys):
    log, plant = renamed
    capsys.readouterr()
    out, err = _tuned_json(capsys, plant)
    robust = out["robust"]
    assert robust is not None and robust["source"] == f"{plant} (its stored FRF)"
    assert "skipped" not in err
    # the same certificate as identifying and certifying the log directly, read as it was
    cert = workflow.certify_log(log, "cmd", "press", 0.7071, 1e-3, target_freq_hz=25.0, time_column="time")
    d = cert.design("smith")
    assert robust["max_target_freq_hz"] == d.max_target.max_target_freq_hz
    assert robust["index"] == d.at_target.index
    pf = load_plant(plant)
    assert pf.version == 2 and pf.frf is not None
    assert pf.source["time_column"] == "time" and pf.source["input"] == "cmd" and pf.source["output"] == "press"
    assert pf.source["fs_hz"] is None and pf.source["fill_gaps"] is False
    assert pf.source["sha256"] == file_sha256(str(log))


def test_a_log_read_with_fill_gaps_is_certified_from_the_stored_frf(tmp_path, capsys):
    log = _chirp(tmp_path / "lossy.csv", lose=(1500, 1501, 4000))
    plant = tmp_path / "plant.json"
    assert main(["identify", str(log), "--fill-gaps", "--save", str(plant)]) == 0
    capsys.readouterr()
    out, err = _tune_json(capsys, plant)
    assert out["robust"] is not None and "skipped" not in err
    pf = load_plant(plant)
    assert pf.source["fill_gaps"] is True


def test_moving_the_log_or_working_from_another_folder_changes_nothing(renamed, tmp_path, capsys, monkeypatch):
    log, plant = renamed
    capsys.readouterr()
    before, _ = _tuned_json(capsys, plant)
    moved = tmp_path / "elsewhere"
    moved.mkdir()
    shutil.copy(plant, moved / "plant.json")
    monkeypatch.chdir(moved)
    log_moved = tmp_path / "moved.csv"
    os.rename(log, log_moved)
    try:
        after, err = _tune_json(capsys, "plant.json")
    finally:
        os.rename(log_moved, log)
    assert after["robust"]["max_target_freq_hz"] == before["robust"]["max_target_freq_hz"]
    assert after["robust"]["index"] == before["robust"]["index"]
    assert "skipped" not in err


def test_replacing_the_log_by_another_benchs_changes_nothing(tmp_path, capsys):
    log = _chirp(tmp_path / "log.csv")
    plant = tmp_path / "plant.json"
    assert main(["identify", str(log), "--save", str(plant)]) == 0
    capsys.readouterr()
    before, _ = _tune_json(capsys, plant)
    _chirp(log, hose_m=2.0, seed=5)  # another bench's chirp under the same name
    after, _ = _tune_json(capsys, plant)
    assert after["robust"] == before["robust"]
    # and it is a different bench: certifying that log gives another maximum
    other = workflow.certify_log(log, "T_d", "T_p", 0.7071, 1e-3, target_freq_hz=25.0)
    assert other.design("smith").max_target.max_target_freq_hz != before["robust"]["max_target_freq_hz"]


def test_rdht_robust_on_the_plant_file_matches_rdht_robust_on_its_log(renamed, capsys):
    log, plant = renamed
    capsys.readouterr()
    cols = ["--input", "cmd", "--output", "press", "--time-column", "time"]
    assert main(["robust", str(log), *cols, "--target-zeta", "0.7071", "--json"]) == 0
    from_log = json.loads(capsys.readouterr().out)
    assert main(["robust", str(plant), "--target-zeta", "0.7071", "--json"]) == 0
    from_file = json.loads(capsys.readouterr().out)
    from_log.pop("source"), from_file.pop("source")
    assert from_file == from_log


# -- version 1 files -------------------------------------------------------------------------------


def _version_1(plant_v2, path, log_path):
    """``plant_v2`` rewritten as rdht 0.3 wrote it: version 1, no FRF, source path ``log_path``."""
    d = json.loads(plant_v2.read_text())
    d["version"] = 1
    del d["frf"]
    d["source"] = {k: d["source"][k] for k in ("path", "input", "output", "sha256")}
    d["source"]["path"] = str(log_path)
    path.write_text(json.dumps(d))
    return path


@pytest.fixture(scope="module")
def plain(tmp_path_factory):
    d = tmp_path_factory.mktemp("plain")
    log = _chirp(d / "log.csv")
    plant = d / "plant.json"
    assert main(["identify", str(log), "--save", str(plant)]) == 0
    return log, plant


def _skip_lines(err):
    return [ln for ln in err.splitlines() if "certification was skipped" in ln]


def _not_certified(capsys, plant) -> list[str]:
    """The skip notes of ``rdht tune --plant PLANT --json``, asserted to have certified nothing."""
    capsys.readouterr()
    out, err = _tune_json(capsys, plant)
    assert out["robust"] is None
    return _skip_lines(err)


def test_a_version_1_file_certifies_from_its_log_found_beside_it_from_another_folder(
    plain, tmp_path, capsys, monkeypatch
):
    log, plant = plain
    v1 = _version_1(plant, log.parent / "plant_v1.json", "log.csv")  # relative, as identify stored it
    monkeypatch.chdir(tmp_path)  # no log.csv here: found beside the plant file
    capsys.readouterr()
    out, err = _tune_json(capsys, v1)
    assert out["robust"]["source"] == str(log.parent / "log.csv") and not _skip_lines(err)
    v2, _ = _tune_json(capsys, plant)
    assert out["robust"]["max_target_freq_hz"] == v2["robust"]["max_target_freq_hz"]


def test_a_version_1_file_whose_log_was_replaced_is_not_certified_and_says_why(plain, tmp_path, capsys):
    _, plant = plain
    other = _chirp(tmp_path / "log.csv", hose_m=2.0, seed=5)
    v1 = _version_1(plant, tmp_path / "plant_v1.json", other)  # the stored sha256 is the original log's
    assert _not_certified(capsys, v1) == [
        f"rdht: note: {v1}: the robustness certification was skipped: {other} is not the log it was "
        "identified from (its sha256 differs from the stored one)"
    ]


def test_a_version_1_file_whose_log_is_gone_is_not_certified_and_says_why(plain, tmp_path, capsys, monkeypatch):
    _, plant = plain
    v1 = _version_1(plant, tmp_path / "plant_v1.json", "gone.csv")
    monkeypatch.chdir(tmp_path)
    (line,) = _not_certified(capsys, v1)
    assert "its source log gone.csv is not found" in line


def test_a_version_1_log_that_the_defaults_cannot_read_is_not_certified_and_says_why(renamed, tmp_path, capsys):
    log, plant = renamed  # read with --time-column time: a version 1 file does not say so
    v1 = _version_1(plant, tmp_path / "plant_v1.json", log)
    (line,) = _not_certified(capsys, v1)
    assert "cannot be read" in line and "no time column 't'" in line


# -- the file itself ----------------------------------------------------------------------------


def test_the_stored_frf_round_trips_exactly(plain, tmp_path):
    _, plant = plain
    pf = load_plant(plant)
    pf.save(tmp_path / "again.json")
    back = load_plant(tmp_path / "again.json")
    assert back == pf
    f = pf.frf
    assert np.all(np.diff(f.freq_hz) > 0) and f.band_hz == (1.0, 100.0)
    assert np.all(f.n_averages >= 4)  # bands of at least four FFT bins: every point has a coherence
    assert np.all((f.coherence > 0) & (f.coherence <= 1))


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda f: f.update(re=f["re"][:-1]), '"frf.re" has'),
        (lambda f: f.update(n_averages=[1.5] * len(f["n_averages"])), r"frf.n_averages\[0\] must be an integer"),
        (lambda f: f.update(re=[0.0] * len(f["re"]), im=[0.0] * len(f["im"])), r"\|H\| = 0 at"),
        (lambda f: f.update(re=[1e300] * len(f["re"])), r"\|H\| = 1e\+300 at"),
        (lambda f: f.update(coherence=[2.0] * len(f["coherence"])), "frf.coherence must lie in"),
        (lambda f: f.update(freq_hz=f["freq_hz"][::-1]), "strictly increasing"),
        (lambda f: f.update(extra=1), "unknown keys"),
        (lambda f: f.pop("im"), '"frf.im" must be a list'),
    ],
)
def test_a_bad_stored_frf_is_one_error(plain, tmp_path, mutate, match):
    _, plant = plain
    d = json.loads(plant.read_text())
    mutate(d["frf"])
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=match):
        load_plant(bad)


def test_a_plant_written_without_an_frf_says_so(tmp_path, capsys):
    from rdht.model.plant import PlantModel

    path = tmp_path / "by_hand.json"
    PlantFile(PlantModel(32.0, 0.08, 3e-3), "sampled", 1e-3).save(path)
    assert _not_certified(capsys, path) == [
        f"rdht: note: {path}: the robustness certification was skipped: it stores no measured FRF (a plant "
        "written by hand?)"
    ]
    with pytest.raises(ValueError, match="stores no measured FRF"):
        workflow.certify_plant(load_plant(path), 0.7071, 1e-3)


def test_measured_frf_validates_its_shape():
    f = np.linspace(1.0, 10.0, 5)
    with pytest.raises(ValueError, match="at least 4 frequencies"):
        MeasuredFRF(f[:3], np.ones(3), np.ones(3), np.ones(3, int), (1.0, 10.0))
    with pytest.raises(ValueError, match="one value per frequency"):
        MeasuredFRF(f, np.ones(4), np.ones(5), np.ones(5, int), (1.0, 10.0))
    with pytest.raises(ValueError, match="n_averages must be integers >= 1"):
        MeasuredFRF(f, np.ones(5), np.ones(5), np.zeros(5, int), (1.0, 10.0))


def test_rdht_robust_refuses_a_plant_file_marked_poor_unless_asked(tmp_path, capsys):
    log = _chirp(tmp_path / "log.csv")
    d = {"t": _bench_chirp(1.5, 2).t_s, **_bench_chirp(1.5, 2).channels}  # the numbers log.csv holds
    with open(log, "w") as fh:  # a static gain of 1.5: identify marks the fit poor
        fh.write("t,T_d,T_p\n")
        for row in zip(d["t"].tolist(), d["T_d"].tolist(), (1.5 * d["T_p"]).tolist(), strict=True):
            fh.write(",".join(repr(v) for v in row) + "\n")
    plant = tmp_path / "plant.json"
    assert main(["identify", str(log), "--allow-poor-fit", "--save", str(plant)]) == 0
    capsys.readouterr()
    assert main(["robust", str(plant), "--target-zeta", "0.7071"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "holds a fit marked poor" in err and "--allow-poor-fit" in err
    assert main(["robust", str(plant), "--target-zeta", "0.7071", "--allow-poor-fit", "--json"]) == 0
