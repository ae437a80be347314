"""Identification that catches wrong models: a rate that contradicts the time column, a static
gain other than the model's 1, a fit of noise certified by ``robust`` or ``tune --frf``, and FRF
files whose numbers no fit can use."""

from __future__ import annotations

import functools
import json

import numpy as np
import pytest

from rdht.cli import main
from rdht.ident.excitation import chirp
from rdht.ident.fit import GAIN_SIGMAS, GAIN_TOLERANCE, STATIC_GAIN_REASON
from rdht.ident.identify import identify_log
from rdht.model.plant import DiscretePlant, PlantModel
from rdht.twin import Bench, paper_bench

DT = 1e-3


def _write(path, t, u, y):
    with open(path, "w") as fh:
        fh.write("t,T_d,T_p\n")
        for row in zip(t.tolist(), u.tolist(), y.tolist(), strict=True):
            fh.write(",".join(repr(v) for v in row) + "\n")
    return path


def _model_log(path, plant: PlantModel, seed=0, noise_nm=0.01, duration_s=8.0):
    """A chirp through model (2) sampled exactly, with white output noise (seeded)."""
    u = chirp(0.0, 100.0, duration_s, 0.5, fs_hz=1.0 / DT).value
    y = DiscretePlant.from_plant(plant, DT).simulate(u) + np.random.default_rng(seed).normal(0.0, noise_nm, u.size)
    return _write(path, np.arange(u.size) * DT, u, y)


@functools.cache
def _twin_chirp(hose_m, seed):
    return Bench(paper_bench(hose_m), seed=seed).chirp(0.0, 100.0, 8.0, 0.5)


def _twin_log(path, hose_m=1.5, seed=2, gain=1.0):
    """The twin's chirp log; with ``gain``, its t, T_d and ``gain`` x T_p alone (the numbers the
    log file holds: a float written by repr reads back to itself)."""
    log = _twin_chirp(hose_m, seed)
    if gain == 1.0:
        log.to_csv(path)
    else:
        _write(path, log.t_s, log["T_d"], gain * log["T_p"])
    return path


@pytest.fixture(scope="module")
def twin_log(tmp_path_factory):
    """``twin_log(hose_m=1.5, seed=2, gain=1.0)``: the path of that twin chirp log, written once
    per module for the tests that only read it."""
    folder = tmp_path_factory.mktemp("twin_logs")

    @functools.cache
    def make(hose_m=1.5, seed=2, gain=1.0):
        return _twin_log(folder / f"log_{hose_m}_{seed}_{gain}.csv", hose_m=hose_m, seed=seed, gain=gain)

    return make


def _gain_reasons(res):
    return [r for r in res.reasons if STATIC_GAIN_REASON in r]


# -- the sample rate --------------------------------------------------------------------------------


def test_a_rate_that_contradicts_the_time_column_is_an_error_naming_both(twin_log, capsys):
    log = twin_log()
    assert main(["identify", str(log), "--fs", "2000"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "2000 Hz" in err and "contradicts the time column 't'" in err and "1000 Hz" in err
    assert main(["identify", str(log), "--fs", "1000"]) == 0  # the same rate: fine
    assert main(["robust", str(log), "--fs", "2000", "--target-zeta", "0.7071"]) == 2
    assert "contradicts the time column" in capsys.readouterr().err


def test_a_rate_is_still_taken_for_a_log_without_a_time_column(twin_log, tmp_path):
    d = _twin_chirp(1.5, 2)  # twin_log()'s numbers
    path = tmp_path / "no_time.csv"
    with open(path, "w") as fh:
        fh.write("T_d,T_p\n")
        for u, y in zip(d["T_d"].tolist(), d["T_p"].tolist(), strict=True):
            fh.write(f"{u!r},{y!r}\n")
    assert identify_log(path, fs_hz=1000.0).fit_quality == "good"


# -- the static gain --------------------------------------------------------------------------------


@pytest.mark.parametrize("hose_m", [1.0, 1.5, 2.0])
def test_a_static_gain_of_1_5_makes_the_fit_poor_and_free_gain_repairs_it(twin_log, hose_m):
    log = twin_log(hose_m=hose_m, gain=1.5)
    res = identify_log(log)
    assert res.fit_quality == "poor"
    (reason,) = _gain_reasons(res)
    ratio = res.fit.extra["static_gain_ratio"]
    # the twin's own low-frequency ratio is ~0.98 (below): 1.5 x that, to its unmodelled 2 %
    assert ratio == pytest.approx(1.5 * 0.98, abs=0.03)
    assert f"{ratio:.3g} times the model" in reason
    free = identify_log(log, free_gain=True)
    assert free.fit_quality == "good", free.reasons  # the gain is fitted: nothing to check


def test_identify_refuses_a_wrong_static_gain_and_suggests_free_gain(twin_log, tmp_path, capsys):
    log = twin_log(gain=1.5)
    assert main(["identify", str(log), "--save", str(tmp_path / "plant.json")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and STATIC_GAIN_REASON in err
    assert "--free-gain fits the static gain" in err and "--allow-poor-fit" in err
    assert not (tmp_path / "plant.json").exists()
    assert main(["identify", str(log), "--free-gain", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["fit_quality"] == "good"


@pytest.mark.parametrize("hose_m, seed", [(1.0, 0), (1.5, 1), (1.5, 7), (2.0, 3)])
def test_the_static_gain_check_does_not_fire_on_the_twins_ordinary_logs(twin_log, hose_m, seed):
    res = identify_log(twin_log(hose_m=hose_m, seed=seed))
    assert res.fit_quality == "good", res.reasons
    ratio, std = res.fit.extra["static_gain_ratio"], res.fit.extra["static_gain_ratio_std"]
    assert abs(ratio - 1.0) - GAIN_TOLERANCE < GAIN_SIGMAS * std


@pytest.mark.parametrize("hose_cm", [100, 150, 200])
def test_the_static_gain_check_does_not_fire_on_table_1_plants_and_measures_their_gain(tmp_path, hose_cm):
    p = PlantModel.from_table1(hose_cm)
    sampled = PlantModel(p.freq_hz, p.zeta, p.delay_s - DT / 2)  # Table I's delay is continuous
    res = identify_log(_model_log(tmp_path / "log.csv", sampled, seed=hose_cm))
    assert res.fit_quality == "good", res.reasons
    ratio, std = res.fit.extra["static_gain_ratio"], res.fit.extra["static_gain_ratio_std"]
    # the exact model: the ratio is 1 within its standard error (4 sigma: a two-sided 6e-5 tail)
    assert abs(ratio - 1.0) < 4 * std
    bad = identify_log(_model_log(tmp_path / "g.csv", PlantModel(p.freq_hz, p.zeta, sampled.delay_s, 1.5)))
    assert _gain_reasons(bad)
    # the exact model with gain 1.5: the ratio measures it (no unmodelled dynamics here)
    assert bad.fit.extra["static_gain_ratio"] == pytest.approx(1.5, rel=0.02)


def test_a_gain_within_the_tolerance_is_not_refused(tmp_path):
    p = PlantModel(32.02, 0.0831, 3.25e-3, gain=1.05)
    res = identify_log(_model_log(tmp_path / "log.csv", p))
    assert not _gain_reasons(res)


# -- the same gate in robust and tune --frf ----------------------------------------------------------


@pytest.fixture(scope="module")
def noise_log(tmp_path_factory):
    """A chirp in, white noise out: no plant at all."""
    d = tmp_path_factory.mktemp("noise")
    u = chirp(0.0, 100.0, 8.0, 0.5, fs_hz=1.0 / DT).value
    y = np.random.default_rng(4).normal(0.0, 0.3, u.size)
    return _write(d / "noise.csv", np.arange(u.size) * DT, u, y)


def test_robust_refuses_a_fit_that_identify_refuses(noise_log, capsys):
    assert main(["identify", str(noise_log)]) == 2
    refused = capsys.readouterr().err
    assert main(["robust", str(noise_log), "--input", "T_d", "--output", "T_p", "--target-zeta", "0.7071"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the fit cannot be trusted" in err and "--allow-poor-fit" in err
    assert err == refused  # one gate, one sentence
    assert main(["robust", str(noise_log), "--target-zeta", "0.7071", "--allow-poor-fit", "--json"]) == 0
    assert "designs" in json.loads(capsys.readouterr().out)


def test_tune_frf_refuses_a_fit_that_identify_refuses(noise_log, capsys, tmp_path):
    from conftest import tune_argv

    ctl = tmp_path / "ctl.json"
    assert main([*tune_argv(), "--frf", str(noise_log), "--save", str(ctl)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the fit cannot be trusted" in err and "--allow-poor-fit" in err
    assert not ctl.exists()
    assert main([*tune_argv(), "--frf", str(noise_log), "--allow-poor-fit", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["robust"]["source"] == str(noise_log)


# -- numbers no fit can use -------------------------------------------------------------------------


@pytest.mark.parametrize("value", [0.0, 1e-300, 1e300])
@pytest.mark.parametrize("command", [["identify"], ["robust", "--target-zeta", "0.7071"]])
def test_an_frf_file_of_zeros_or_extreme_numbers_is_one_error(tmp_path, capsys, value, command):
    path = tmp_path / "frf.csv"
    with open(path, "w") as fh:
        fh.write("freq_hz,re,im\n")
        for f in np.linspace(1.0, 100.0, 200).tolist():
            fh.write(f"{f!r},{value!r},{value!r}\n")
    assert main([command[0], str(path), *command[1:]]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("rdht: error: ") and "data row 1" in err
    assert "not a measured response" in err


@pytest.mark.parametrize("which", ["plant", "ctl"])
def test_a_json_integer_beyond_float_range_is_one_error(tmp_path, capsys, which):
    from conftest import tune_argv

    from rdht.model.plantfile import PlantFile

    path = tmp_path / f"{which}.json"
    if which == "plant":
        PlantFile(PlantModel(32.0, 0.08, 3e-3), "sampled", 1e-3).save(path)
        text = path.read_text().replace('"zeta": 0.08', '"zeta": 1' + "0" * 400)
        argv = ["tune", "--plant", str(path), "--target-freq-hz", "25", "--target-zeta", "0.7071"]
    else:
        assert main([*tune_argv(), "--save", str(path)]) == 0
        d = json.loads(path.read_text())
        key = next(iter(d["coefficients"]))
        text = json.dumps(d).replace(f'"{key}": {json.dumps(d["coefficients"][key])}', f'"{key}": 1' + "0" * 400)
        argv = ["export", str(path), "--target", "c", "--out", str(tmp_path / "fw")]
    assert "0" * 400 in text
    path.write_text(text)
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "beyond the range of a float" in err
