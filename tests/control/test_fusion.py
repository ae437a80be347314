"""Combining the estimates of successive windows: the combined error is what the windows'
scatter shows, a change restarts the combination, a drift is followed without lag; and the
numerics under the estimate (the FIR's normal equations from their shift structure, the
Newey-West sandwich by convolution) equal their textbook forms."""

import math

import numpy as np
import pytest
from numpy.lib.stride_tricks import sliding_window_view
from scipy.signal import lfilter

from rdht._validate import InputError
from rdht.control import adaptive as A
from rdht.model.plant import PlantModel

DT = 1e-3
WINDOW_S, HOP_S = 2.0, 0.5


def _est(freq_hz, delay_s, freq_std=0.02, delay_std=2e-5, informative=True):
    return A.Estimate(freq_hz, 0.09, delay_s, 1.0, freq_std, 0.005, delay_std, 0.002, 0.01, 2000, DT, informative)


def _feed(fusion, values, t0=2.0):
    out = []
    for i, (f, d) in enumerate(values):
        out.append(fusion.add(t0 + i * HOP_S, _est(f, d)))
    return out


# ---------------------------------------------------------------------------------------------
# numerics
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("n", "taps"), [(480, 120), (2000, 120), (2000, 300), (1000, 166)])
def test_the_fir_normal_equations_are_the_regressors_gram(n, taps):
    rng = np.random.default_rng(n + taps)
    r = np.cumsum(rng.standard_normal(n))  # a low-frequency setpoint: the ill-conditioned case
    u = rng.standard_normal(n)
    reg = sliding_window_view(r, taps)[:, ::-1]
    a = np.column_stack([reg, np.ones(reg.shape[0])])
    gram, rhs = A._fir_normal_equations(r, u, taps)
    # exact up to the rounding of sums of n products (relative 1e-13 of the largest entry)
    full = a.T @ a
    np.testing.assert_allclose(gram, np.triu(full), rtol=0, atol=1e-13 * np.abs(full).max())
    np.testing.assert_allclose(rhs, a.T @ u[taps - 1 :], rtol=0, atol=1e-13 * np.abs(rhs).max())


def test_the_sandwich_is_the_lagged_sum_of_scores():
    rng = np.random.default_rng(3)
    jac = rng.standard_normal((1500, 7))
    e = lfilter([1.0], [1.0, -0.9], rng.standard_normal(1500))  # correlated residuals
    lags = 60
    g = jac * e[:, None]
    s = g.T @ g
    for lag in range(1, lags + 1):
        c = g[:-lag].T @ g[lag:]
        s += (1.0 - lag / (lags + 1)) * (c + c.T)
    s *= e.size / (e.size - 7)
    h = np.linalg.inv(jac.T @ jac)
    ref = np.sqrt(np.diag(h @ s @ h))
    np.testing.assert_allclose(A._sandwich_std(jac, e, lags), ref, rtol=1e-12)


# ---------------------------------------------------------------------------------------------
# Fusion
# ---------------------------------------------------------------------------------------------


def test_windows_on_one_plant_are_combined_and_their_error_shrinks_to_the_floor():
    fu = A.Fusion(WINDOW_S, DT)
    rng = np.random.default_rng(0)
    vals = [(30.0 + 0.3 * rng.standard_normal(), 3e-3 + 0.2e-3 * rng.standard_normal()) for _ in range(20)]
    out = [fu.add(2.0 + i * HOP_S, _est(f, d, freq_std=0.3, delay_std=0.2e-3)) for i, (f, d) in enumerate(vals)]
    assert len(fu) == 9  # 6 s of windows every 0.5 s, each 2 s long
    # stated errors above the scatter floor (0.5 %, 0.1 sample): 6 s of windows hold three
    # independent ones, the error falls by sqrt(3)
    assert out[0].freq_hz_std == pytest.approx(0.3)
    assert out[-1].freq_hz_std == pytest.approx(0.3 / math.sqrt(3.0), rel=1e-9)
    assert out[-1].delay_s_std == pytest.approx(0.2e-3 / math.sqrt(3.0), rel=1e-9)
    # stated errors below the floor: one window counts with the floor, and so does the
    # combination (the error common to all windows on a plant does not average out)
    fu = A.Fusion(WINDOW_S, DT)
    out = _feed(fu, [(30.0, 3e-3)] * 20)
    assert fu.window_std(_est(30.0, 3e-3), "freq_hz") == pytest.approx(0.005 * 30.0)
    assert out[0].freq_hz_std == pytest.approx(0.005 * 30.0)
    assert out[-1].freq_hz_std == pytest.approx(0.005 * 30.0)
    assert out[-1].delay_s_std == pytest.approx(0.1 * DT)


def test_the_combined_error_covers_the_truth_as_stated():
    # windows stated and scattering at 1 % and 0.2 sample (twice the floors), independent every
    # 2 s: the combined estimate's error over many stretches, in its own standard errors, has
    # RMS ~1 (4 windows over 8 s: the last 3 combined, 3 independent)
    rng = np.random.default_rng(1)
    z = []
    for _ in range(300):
        fu = A.Fusion(WINDOW_S, DT)
        last = None
        for i in range(4):
            f = 30.0 * (1.0 + 0.01 * rng.standard_normal())
            d = 3e-3 + 0.2 * DT * rng.standard_normal()
            last = fu.add(2.0 + 2.0 * i, _est(f, d, freq_std=0.3, delay_std=0.2e-3))
        z.append([(last.freq_hz - 30.0) / last.freq_hz_std, (last.delay_s - 3e-3) / last.delay_s_std])
    rms = np.sqrt(np.mean(np.square(z), axis=0))
    # 300 stretches give the RMS to about +/- 4 % (one sigma); an outlier held out now and then
    # (beyond 4 standard errors) trims it a little
    np.testing.assert_allclose(rms, 1.0, atol=0.15)


def test_a_lone_outlier_is_held_out_and_the_stretch_goes_on():
    fu = A.Fusion(WINDOW_S, DT)
    _feed(fu, [(30.0, 3e-3)] * 8)
    out = fu.add(6.0, _est(31.5, 3.6e-3))  # 5 % and 0.6 sample off: beyond 4 standard errors
    assert fu.held_out and len(fu) == 8 and out.freq_hz == pytest.approx(30.0)
    out = fu.add(6.5, _est(30.0, 3e-3))
    # the outlier left out, the oldest window beyond the 6 s span gone: 8 again
    assert not fu.held_out and len(fu) == 8 and out.freq_hz == pytest.approx(30.0)


def test_a_confirmed_change_restarts_and_mixed_windows_are_not_combined():
    fu = A.Fusion(WINDOW_S, DT)
    _feed(fu, [(30.0, 3e-3)] * 8)
    fu.add(6.0, _est(27.5, 3e-3))  # 8 % lower: held out, then confirmed by the next
    assert fu.held_out
    out = fu.add(6.5, _est(27.0, 3e-3))
    assert not fu.held_out and len(fu) == 1 and out.freq_hz == 27.0
    # up to one window length after the first window that saw it, each window stands alone
    for t in (7.0, 7.5):
        out = fu.add(t, _est(27.0 + t / 100, 3e-3))
        assert len(fu) == 1 and out.freq_hz == pytest.approx(27.0 + t / 100)
    fu.add(8.0, _est(27.0, 3e-3))
    fu.add(8.5, _est(27.0, 3e-3))
    assert len(fu) == 2


def test_a_marked_change_restarts():
    fu = A.Fusion(WINDOW_S, DT)
    _feed(fu, [(30.0, 3e-3)] * 5)
    fu.mark(5.0)
    assert len(fu) == 0 and fu.current(5.5) is None
    assert fu.add(5.5, _est(30.0, 3e-3)).freq_hz_std == pytest.approx(0.005 * 30.0)  # one window, its floor
    with pytest.raises(InputError, match="only informative estimates"):
        fu.add(6.0, _est(30.0, 3e-3, informative=False))


def test_a_window_that_determines_nothing_keeps_the_stretch_and_readies_a_restart():
    fu = A.Fusion(WINDOW_S, DT)
    _feed(fu, [(30.0, 3e-3)] * 5)
    kept = fu.current(4.5)
    fu.undetermined(4.5)
    assert len(fu) == 5 and kept.freq_hz == pytest.approx(30.0)
    # a window that agrees goes on combining
    assert fu.add(5.0, _est(30.0, 3e-3)).freq_hz == pytest.approx(30.0) and len(fu) == 6
    # after another that determined nothing, one that disagrees restarts at once (no hold-out)
    fu.undetermined(5.5)
    out = fu.add(6.0, _est(27.0, 3e-3))
    assert not fu.held_out and len(fu) == 1 and out.freq_hz == 27.0


def test_a_drift_is_followed_without_lag():
    # the warm-up's drift, -0.75 %/s; each window sees the plant at its centre
    fu = A.Fusion(WINDOW_S, DT)
    for i in range(40):
        t = 2.0 + i * HOP_S
        truth = 30.0 * (1.0 - 0.0075 * (t - 1.0))
        out = fu.add(t, _est(truth, 3e-3))
        err = abs(out.freq_hz / truth - 1.0)
        # the plain mean of a full stretch (6 s) lags 2 s, 1.5 %: less while the trend is not
        # yet significant; once the stretch is full the trend carries it to the newest window
        assert err < 0.015
        if t >= 8.0:
            assert err < 1e-9


# ---------------------------------------------------------------------------------------------
# a design change inside the window (the estimate across it: tests/control/test_adaptive.py)
# ---------------------------------------------------------------------------------------------


def test_a_stretch_too_short_for_its_own_map_is_trimmed_off():
    assert A._usable_span(2000, [], 120) == (0, 2000)
    assert A._usable_span(2000, [1900], 120) == (0, 1900)  # 100 samples after: too short
    assert A._usable_span(2000, [200], 120) == (200, 2000)  # 200 before: too short with the FIR's lead
    assert A._usable_span(2000, [1000], 120) == (0, 2000)
    n = 2000
    r, u, y = (np.ones(n) for _ in range(3))
    r[::7] = 2.0
    est = A.estimate_closed_loop(r, u, y, DT, PlantModel(30.0, 0.09, 3e-3), breaks=list(range(100, 2000, 200)))
    assert not est.informative and "design changed too often" in est.reason
