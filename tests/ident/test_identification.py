import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from rdht.ident import excitation
from rdht.ident.fit import fit_family, fit_sopdt, initial_guess
from rdht.ident.frf import FrequencyResponse, estimate_frf, log_grid, spread
from rdht.model.plant import PlantModel

NOISE_NM = 0.04e5 * 1.2206e-5 * math.sqrt(2)  # 0.04 bar on each of the two sensors


def test_chirp_properties():
    ex = excitation.chirp(0, 100, 20, 0.5, bias=1.0)
    assert ex.t_s.size == 20000 and ex.fs_hz == pytest.approx(1000.0)
    assert ex.value[0] == pytest.approx(1.0, abs=1e-12)  # starts at the bias, no step
    assert np.max(ex.value) == pytest.approx(1.5, abs=1e-3)
    # instantaneous frequency from zero crossings in the middle: ~50 Hz at t = 10 s
    x = ex.value - 1.0
    zc = np.nonzero(np.diff(np.sign(x[9800:10200])))[0]
    assert len(zc) / 2 / 0.4 == pytest.approx(50.0, rel=0.05)
    with pytest.raises(ValueError, match="f1_hz"):
        excitation.chirp(0, 600, 1, 1)
    with pytest.raises(ValueError, match="amplitude"):
        excitation.chirp(0, 10, 1, 0)


def test_step_and_sine_and_csv(tmp_path):
    s = excitation.step(2.0, 0.1, t_step_s=0.05)
    assert s.value[49] == 0 and s.value[50] == 2.0
    w = excitation.sine(1.0, 5.0, 1.0)
    assert_allclose(w.value[[50, 100]], [1.0, 0.0], atol=1e-12)
    path = tmp_path / "c.csv"
    w.to_csv(path)
    data = np.genfromtxt(path, delimiter=",", names=True)
    assert_allclose(data["T_d"], w.value)
    with pytest.raises(FileNotFoundError):
        w.to_csv(tmp_path / "missing" / "c.csv")
    assert not list(tmp_path.glob("*.part"))


def test_h1_recovers_sampled_plant_from_a_chirp():
    p = PlantModel.from_table1(150)
    dp = p.discretize(1e-3)
    ex = excitation.chirp(0, 100, 20, 0.5)
    frf = estimate_frf(ex.value, dp.simulate(ex.value), 1000.0).band(2, 80)
    assert_allclose(frf.response, dp.frequency_response(frf.freq_hz), atol=0.05)


def test_h1_with_welch_segments_on_noise_input_and_coherence():
    rng = np.random.default_rng(3)
    p = PlantModel(freq_hz=30, zeta=0.2, delay_s=2e-3)
    dp = p.discretize(1e-3)
    u = rng.normal(size=60000)
    y = dp.simulate(u)
    clean = estimate_frf(u, y, 1000.0, segment_s=2.0, warn=False)
    m = (clean.freq_hz > 2) & (clean.freq_hz < 100)
    assert_allclose(clean.response[m], dp.frequency_response(clean.freq_hz[m]), atol=0.03)
    assert np.all(clean.coherence[m] > 0.97)
    noisy_y = y + rng.normal(size=y.size) * 3.0
    with pytest.warns(UserWarning, match="coherence below"):
        noisy = estimate_frf(u, noisy_y, 1000.0, segment_s=2.0)
    assert noisy.low_coherence_bands(0.9)
    # repeated records average like segments
    rec = estimate_frf([u[:30000], u[30000:]], [y[:30000], y[30000:]], 1000.0, segment_s=2.0, warn=False)
    assert rec.n_averages[0] > clean.n_averages[0] / 2


def test_band_averaging_onto_a_user_grid_gives_coherence():
    p = PlantModel.from_table1(150)
    ex = excitation.chirp(0, 100, 20, 0.5)
    y = p.discretize(1e-3).simulate(ex.value)
    grid = log_grid(1, 80, 30)
    frf = estimate_frf(
        ex.value, y + np.random.default_rng(0).normal(size=y.size) * NOISE_NM, 1000.0, freq_hz=grid, warn=False
    )
    assert frf.freq_hz.size <= grid.size
    assert np.all(np.isfinite(frf.coherence[frf.n_averages > 1]))
    assert np.all(frf.coherence[(frf.freq_hz > 5) & (frf.freq_hz < 60)] > 0.9)


def test_frf_validation():
    with pytest.raises(ValueError, match="same number of records"):
        estimate_frf([np.ones(10)], [np.ones(10), np.ones(10)], 1000.0)
    with pytest.raises(ValueError, match="finite"):
        estimate_frf(np.array([1.0, np.nan] * 8), np.ones(16), 1000.0)
    with pytest.raises(ValueError, match="fs_hz"):
        estimate_frf(np.ones(16), np.ones(16), -1.0)
    with pytest.raises(ValueError, match="segment_s"):
        estimate_frf(np.ones(16), np.ones(16), 1000.0, segment_s=10.0)


@settings(max_examples=25, deadline=None)
@given(st.floats(10, 80), st.floats(0.03, 0.5), st.floats(0, 10e-3), st.sampled_from(["continuous", "sampled"]))
def test_noise_free_fit_recovers_parameters_to_1e6(f_hz, zeta, tau, model):
    p = PlantModel(freq_hz=f_hz, zeta=zeta, delay_s=tau)
    f = np.linspace(1, 80, 320)
    if model == "continuous":
        frf = FrequencyResponse(f, p.frequency_response(f), np.nan, 1)
    else:
        frf = FrequencyResponse(f, p.discretize(1e-3).frequency_response(f), np.nan, 1, sample_period_s=1e-3)
    r = fit_sopdt(frf, (1, 80), model=model)
    assert_allclose([r.plant.freq_hz, r.plant.zeta], [f_hz, zeta], rtol=1e-6)
    assert abs(r.plant.delay_s - tau) <= 1e-6 * max(tau, 1e-3)


def test_free_gain_fit():
    p = PlantModel(freq_hz=32.0, zeta=0.08, delay_s=3e-3, gain=0.8)
    f = np.linspace(1, 80, 300)
    r = fit_sopdt(FrequencyResponse(f, p.frequency_response(f), np.nan, 1), free_gain=True)
    assert_allclose([r.plant.gain, r.plant.freq_hz], [0.8, 32.0], rtol=1e-6)


def test_start_survives_phase_wrapping():
    """A long delay wraps the phase many times; the scan still finds it."""
    p = PlantModel(freq_hz=20.0, zeta=0.1, delay_s=30e-3)
    f = np.linspace(1, 80, 800)
    frf = FrequencyResponse(f, p.frequency_response(f), np.nan, 1)
    assert fit_sopdt(frf).plant.delay_s == pytest.approx(30e-3, rel=1e-6)
    fn, z, _tau, _g = initial_guess(frf)
    assert fn == pytest.approx(20.0, rel=0.05) and z == pytest.approx(0.1, rel=0.3)


def _noisy_fit(seed, p, ex, y):
    rng = np.random.default_rng(seed)
    frf = estimate_frf(ex.value, y + rng.normal(size=y.size) * NOISE_NM, 1000.0, warn=False)
    return fit_sopdt(frf)


def test_noisy_chirp_accuracy_and_honest_standard_errors():
    p = PlantModel.from_table1(150)
    ex = excitation.chirp(0, 100, 20, 0.5)
    y = p.discretize(1e-3).simulate(ex.value)
    z = []
    for seed in range(8):  # more noise levels and plants: test_reliability_ident
        r = _noisy_fit(seed, p, ex, y)
        assert abs(r.plant.freq_hz / p.freq_hz - 1) < 0.005
        assert abs(r.plant.zeta / p.zeta - 1) < 0.05
        assert abs(r.plant.delay_s - p.delay_s) < 0.1e-3
        err = np.array([r.plant.freq_hz - p.freq_hz, r.plant.zeta - p.zeta, r.plant.delay_s - p.delay_s])
        z.append(err / np.array([r.freq_hz_std, r.zeta_std, r.delay_s_std]))
    z_rms = np.sqrt(np.mean(np.square(z), axis=0))
    # standard errors consistent with the spread: z-scores of unit RMS (chi-square, 8 seeds: 99 % of
    # RMS values lie in 0.39-1.57)
    assert np.all(z_rms > 0.39) and np.all(z_rms < 1.6), z_rms


def test_family_joint_and_individual():
    p = PlantModel.from_table1(100)
    f = np.linspace(1, 80, 200)
    frfs = [FrequencyResponse(f, p.frequency_response(f) * (1 + 0.01 * k), np.nan, 1) for k in range(3)]
    fam = fit_family(frfs)
    assert len(fam["each"]) == 3
    assert fam["joint"].plant.freq_hz == pytest.approx(p.freq_hz, rel=1e-3)
    sp = spread(frfs, [(1, 10), (10, 60)])
    assert sp[0]["max_rel_mag_dev"] == pytest.approx(0.01 / 1.01, rel=1e-6)  # from the median


def test_fit_validation():
    f = np.linspace(1, 80, 100)
    frf = FrequencyResponse(f, PlantModel.from_table1(150).frequency_response(f), np.nan, 1)
    with pytest.raises(ValueError, match="band_hz"):
        fit_sopdt(frf, (80, 1))
    with pytest.raises(ValueError, match="FRF points"):
        fit_sopdt(frf, (1.0, 2.0))
    with pytest.raises(ValueError, match="sample period"):
        fit_sopdt(frf, model="sampled")
    with pytest.raises(ValueError, match="criterion"):
        fit_sopdt(frf, criterion="max")
