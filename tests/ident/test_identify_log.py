"""rdht.ident.identify on whole logs: repeated chirps cut on their period, bands and columns
checked, and a fit that cannot be trusted refused unless kept on request."""

import json
import warnings

import numpy as np
import pytest
from conftest import one_line_error

from rdht._validate import InputError
from rdht.cli import main
from rdht.ident import excitation
from rdht.ident.frf import detect_period
from rdht.ident.identify import IdentifyResult, identify_log
from rdht.ident.io import LogError, read_log
from rdht.model.plant import PlantModel

P150 = PlantModel.from_table1(150)


def _npz(path, u, y, fs=1000.0):
    np.savez(path, t=np.arange(u.size) / fs, T_d=u, T_p=y)
    return path


def _noisy(plant, u, sigma, seed):
    return plant.discretize(1e-3).simulate(u) + np.random.default_rng(seed).normal(size=u.size) * sigma


def test_values_near_1e300_give_one_message_and_no_runtime_warning(tmp_path, capsys):
    # 2 s: the limit on a record's values (1e150 / its length) is far below 1e300 at any length
    ex = excitation.chirp(0, 100, 2, 0.5)
    p = tmp_path / "huge.csv"
    excitation.write_columns(p, {"t": ex.t_s, "T_d": ex.value * 1e300, "T_p": ex.value * 1e300})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert main(["identify", str(p)]) == 2
    one_line_error(capsys, "too large for its spectra")


@pytest.mark.parametrize("repeats", [2, 5])
def test_repeated_chirp_is_cut_on_its_period(tmp_path, repeats):
    ex = excitation.chirp(0, 100, 20, 0.5)
    u = np.tile(ex.value, repeats)
    res = identify_log(_npz(tmp_path / "rep.npz", u, _noisy(P150, u, 0.07, repeats)), "T_d", "T_p", (1, 80))
    assert isinstance(res, IdentifyResult)
    assert res.period_samples == 20000 and res.periods_used == (repeats - 1 if repeats >= 3 else repeats)
    p = res.fit.plant
    # 0.07 Nm of noise: errors of a few standard errors at most (standard errors ~ 3e-3 Hz, 7e-5)
    assert abs(p.freq_hz - P150.freq_hz) < 0.02 and abs(p.zeta - P150.zeta) < 5e-4
    assert abs(p.delay_s - P150.delay_s) < 3e-5
    assert res.fit_quality == "good" and res.reasons == ()
    assert np.all(np.isfinite(res.frf.coherence))  # a coherence from the periods


def test_hundred_repeats_are_fast_and_right(tmp_path):
    ex = excitation.chirp(0, 100, 2, 0.5)  # 2 s periods: the band's 1 Hz low end needs >= 1 s
    u = np.tile(ex.value, 100)
    res = identify_log(_npz(tmp_path / "rep.npz", u, _noisy(P150, u, 0.07, 1)), "T_d", "T_p", (1, 80))
    assert res.period_samples == 2000 and res.periods_used == 99
    assert res.fit.n_points < 200  # the fit sees one period's bins, not 100 times as many
    assert abs(res.fit.plant.freq_hz / P150.freq_hz - 1) < 2e-3 and res.fit_quality == "good"


def test_detect_period():
    ex = excitation.chirp(0, 100, 3, 0.5)
    assert detect_period(np.tile(ex.value, 4), 1000.0) == 3000
    assert detect_period(ex.value, 1000.0) is None  # one chirp does not repeat
    assert detect_period(np.random.default_rng(0).normal(size=8000), 1000.0) is None


@pytest.mark.parametrize("seed", range(4))
def test_fast_heavily_damped_plant_does_not_trap_the_start(tmp_path, seed):
    plant = PlantModel(120.0, 0.9, 0.0)
    ex = excitation.chirp(0, 300, 20, 0.5)
    res = identify_log(_npz(tmp_path / "f.npz", ex.value, _noisy(plant, ex.value, 0.07, seed)), "T_d", "T_p", (1, 288))
    p = res.fit.plant
    # standard errors ~1.3 Hz, 0.009, so 4 sigma
    assert abs(p.freq_hz - 120.0) < 5.5 and abs(p.zeta - 0.9) < 0.04 and p.delay_s < 0.2e-3
    assert res.fit_quality == "good", res.reasons


def test_band_above_nyquist_and_rate_from_the_time_column(tmp_path, capsys):
    ex = excitation.chirp(0, 100, 10, 0.5)
    path = tmp_path / "log.csv"
    excitation.write_columns(path, {"t": ex.t_s, "T_d": ex.value, "T_p": _noisy(P150, ex.value, 0.07, 0)})
    assert read_log(path, ["T_d"]).fs_hz == 1000.0  # t = k / 1000 in decimal: exactly 1000
    assert main(["identify", str(path), "--band", "1", "500"]) == 2
    err = capsys.readouterr().err
    assert "band upper end 500 Hz is not below the Nyquist frequency 500 Hz" in err and err.count("\n") == 1


def test_input_equal_to_output_is_refused(tmp_path, capsys):
    ex = excitation.chirp(0, 100, 10, 0.5)
    path = _npz(tmp_path / "l.npz", ex.value, ex.value)
    with pytest.raises(InputError, match="input and output columns must differ, both are 'T_d'"):
        identify_log(path, "T_d", "T_d", (1, 80))
    assert main(["identify", str(path), "--input", "T_d", "--output", "T_d"]) == 2
    assert "--input and --output must name different columns" in capsys.readouterr().err


def test_excitation_only_outside_the_band_is_refused(tmp_path):
    s = excitation.sine(0.5, 200, 20)
    path = _npz(tmp_path / "s.npz", s.value, _noisy(P150, s.value, 0.07, 0))
    with pytest.raises(
        LogError,
        match=r"has 0.00% of its power in the band 1-80 Hz \(its excitation is "
        r"around 200 Hz\)",
    ):
        identify_log(path, "T_d", "T_p", (1, 80))


def test_poor_fits_are_errors_unless_kept(tmp_path, capsys):
    ex = excitation.chirp(0, 100, 8, 0.5)
    noise = np.random.default_rng(0).normal(size=ex.value.size)  # an output unrelated to the input
    path = _npz(tmp_path / "n.npz", ex.value, noise)
    res = identify_log(path, "T_d", "T_p", (1, 80))
    assert res.fit_quality == "poor"
    assert any("too large for model (2)" in r for r in res.reasons), res.reasons
    assert any("coherence >= 0.9" in r for r in res.reasons), res.reasons
    assert main(["identify", str(path), "--json"]) == 2
    err = capsys.readouterr().err
    assert "the fit cannot be trusted" in err and "--allow-poor-fit" in err and err.count("\n") == 1
    assert main(["identify", str(path), "--save", str(tmp_path / "p.json")]) == 2
    assert not (tmp_path / "p.json").exists()
    capsys.readouterr()
    assert main(["identify", str(path), "--json", "--allow-poor-fit", "--save", str(tmp_path / "p.json")]) == 0
    out = json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(f"JSON holds {c}"))
    assert out["fit_quality"] == "poor" and out["reasons"] == list(res.reasons)
    saved = json.loads((tmp_path / "p.json").read_text())
    assert saved["fit"]["fit_quality"] == "poor" and saved["fit"]["reasons"] == list(res.reasons)
