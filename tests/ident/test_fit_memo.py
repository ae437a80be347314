"""The fit's memo (rdht._memo behind rdht.ident.fit.fit_sopdt) returns what a fresh fit
returns, bit for bit, keys on everything the fit reads, and cannot be changed by a caller; the
fit's per-fit response evaluator is the public ``response`` to the last bit."""

import dataclasses

import numpy as np
import pytest

from rdht.ident import excitation
from rdht.ident import fit as fit_module
from rdht.ident.fit import fit_sopdt, response
from rdht.ident.frf import FrequencyResponse, estimate_frf
from rdht.model.plant import PlantModel

P150 = PlantModel.from_table1(150)


@pytest.fixture(scope="module")
def record_frf():
    """A 2 s noisy chirp's FRF (one whole record, so the fit models its leakage term; 0.5 Hz
    bins, 158 of them in the 1-80 Hz band)."""
    ex = excitation.chirp(0, 100, 2, 0.5)
    y = P150.discretize(1e-3).simulate(ex.value) + np.random.default_rng(5).normal(size=ex.value.size) * 0.05
    return estimate_frf(ex.value, y, 1000.0, warn=False)


@pytest.fixture(scope="module")
def small_frf():
    """40 points of the sampled 150 cm plant with a deterministic ripple and an input DFT (so
    the leakage option applies): every option changes what is fitted, each fit is cheap."""
    f = np.linspace(1.0, 80.0, 40)
    h = P150.discretize(1e-3).frequency_response(f) * (1.0 + 0.01 * np.sin(f))
    return FrequencyResponse(f, h, 0.99, 1, sample_period_s=1e-3, input_dft=np.ones(f.size))


def _same(a, b):
    """Every field of two FitResults equal to the last bit (arrays by their bytes)."""
    for field in dataclasses.fields(a):
        x, y = getattr(a, field.name), getattr(b, field.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), field.name
        elif isinstance(x, dict):
            assert x.keys() == y.keys(), field.name
            for k in x:
                assert np.array(x[k]).tobytes() == np.array(y[k]).tobytes(), (field.name, k)
        else:
            assert x == y, field.name


def test_a_memoised_fit_equals_a_fresh_one_bit_for_bit(record_frf):
    fit_module.clear_caches()
    first = fit_sopdt(record_frf)
    hits = fit_module._FITS.hits
    again = fit_sopdt(record_frf)
    assert fit_module._FITS.hits == hits + 1  # served by the memo
    fit_module.clear_caches()
    fresh = fit_sopdt(record_frf)  # computed anew, grid included
    assert fit_module._FITS.hits == 0 and fit_module._FITS.misses == 1
    _same(first, again)
    _same(first, fresh)
    assert first.extra["leakage_terms"] > 0  # the leakage path was part of what is compared


def test_what_a_caller_changes_in_its_result_does_not_reach_the_memo(record_frf):
    fit_module.clear_caches()
    kept = fit_sopdt(record_frf)
    mine = fit_sopdt(record_frf)
    mine.covariance[:] = 0.0
    mine.extra["starts"] = -1
    object.__setattr__(mine, "zeta_std", float("nan"))
    _same(fit_sopdt(record_frf), kept)


def test_a_changed_input_or_option_is_fitted_afresh(small_frf):
    record_frf = small_frf
    fit_module.clear_caches()
    base = fit_sopdt(record_frf)
    h = record_frf.response.copy()
    i = int(np.argmin(np.abs(record_frf.freq_hz - 30.0)))
    h[i] = np.nextafter(h[i].real, np.inf) + 1j * h[i].imag  # one bit of one in-band point
    changed = [
        (dataclasses.replace(record_frf, response=h), {}),
        (dataclasses.replace(record_frf, coherence=np.full(record_frf.freq_hz.size, 0.5)), {}),
        (record_frf, {"band_hz": (1.0, 79.0)}),
        (record_frf, {"model": "continuous"}),
        (record_frf, {"free_gain": True}),
        (record_frf, {"criterion": "rms"}),
        (record_frf, {"max_delay_s": 0.04}),
        (record_frf, {"leakage": False}),
        (record_frf, {"start": P150}),
    ]
    for k, (frf, kw) in enumerate(changed):
        fit_sopdt(frf, **kw)
        assert fit_module._FITS.misses == 2 + k, kw
    assert fit_sopdt(dataclasses.replace(record_frf, response=h)).residual_std != base.residual_std
    # a coherence the verdict reads: its change reaches the result (the band is now incoherent)
    assert "coherence" in " ".join(fit_sopdt(changed[1][0]).reasons)


def test_data_outside_the_band_do_not_change_the_key(small_frf):
    record_frf = small_frf
    fit_module.clear_caches()
    base = fit_sopdt(record_frf, (1.0, 80.0))
    h = np.where(record_frf.freq_hz > 80.0, 0.0, record_frf.response)
    other = fit_sopdt(dataclasses.replace(record_frf, response=h), (1.0, 80.0))
    assert fit_module._FITS.hits == 1  # the fit reads the band alone
    _same(base, other)


def test_the_fit_s_evaluator_is_the_public_response_to_the_last_bit():
    f = np.linspace(0.5, 480.0, 777)
    for model, dt in (("continuous", None), ("continuous", 1e-3), ("sampled", 1e-3), ("sampled", 5e-4)):
        at = fit_module._Response(f, model, dt)
        for fn, zeta, delay_s, gain in (
            (32.02, 0.0831, 3.25e-3, 1.0),
            (120.0, 0.9, 0.0, 1.3),
            (5.0, 3.0, 12.7e-3, 0.8),
        ):
            for _ in range(2):  # the second call reads the kept power of z^-1
                assert (
                    at(fn, zeta, delay_s, gain).tobytes() == response(f, fn, zeta, delay_s, gain, model, dt).tobytes()
                )


def test_the_grid_terms_are_read_only():
    terms = fit_module._grid_terms(np.linspace(1.0, 80.0, 50).tobytes(), "sampled", 1e-3, 0.01)
    for a in terms:
        with pytest.raises(ValueError, match="read-only"):
            a[(0,) * a.ndim] = 1.0


def test_the_kept_leakage_basis_is_a_fresh_ones_bit_for_bit(record_frf):
    """The leakage basis a fit keeps for its last natural frequency and damping: the same
    arrays for another delay or gain (the basis does not depend on them), a fresh computation
    for another damping or criterion, equal to the last bit to one from an empty keep."""
    b = record_frf.band(1.0, 80.0)

    def fresh(x, criterion):
        leak = fit_module._Leak.of(b.freq_hz, b.input_dft, 6, 1e-3)
        return fit_module._leak_basis(np.array(x), leak, criterion)

    leak = fit_module._Leak.of(b.freq_hz, b.input_dft, 6, 1e-3)
    r = np.ones(2 * b.freq_hz.size)
    first = fit_module._leak_basis(np.array([32.0, 0.083, 3.2]), leak, "std")
    coef = fit_module._leak_coefficients(leak.kept, r)
    assert fit_module._leak_basis(np.array([32.0, 0.083, 4.1, 1.2]), leak, "std") is first
    assert fit_module._leak_coefficients(leak.kept, r).tobytes() == coef.tobytes()
    assert first.tobytes() == fresh([32.0, 0.083, 3.2], "std").tobytes()
    with pytest.raises(ValueError, match="read-only"):
        first[0, 0] = 1.0
    for x, criterion in (([32.0, 0.084, 3.2], "std"), ([32.0, 0.083, 3.2], "rms")):
        other = fit_module._leak_basis(np.array(x), leak, criterion)
        assert other is not first and other.tobytes() != first.tobytes()
        assert other.tobytes() == fresh(x, criterion).tobytes()
        assert fit_module._leak_coefficients(leak.kept, r).tobytes() != coef.tobytes()
