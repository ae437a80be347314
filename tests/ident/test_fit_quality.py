"""The SOPDT fit's quality flags, standard errors and sampled response (rdht.ident.fit), and what
importing it costs."""

import json
import subprocess
import sys

import numpy as np
import pytest
from numpy.testing import assert_allclose

from rdht.ident import excitation
from rdht.ident import fit as fit_module
from rdht.ident.fit import fit_sopdt, response
from rdht.ident.frf import FrequencyResponse, estimate_frf
from rdht.model.plant import PlantModel

P150 = PlantModel.from_table1(150)


def _noisy(plant, u, sigma, seed):
    return plant.discretize(1e-3).simulate(u) + np.random.default_rng(seed).normal(size=u.size) * sigma


def test_fit_at_a_bound_and_undetermined_parameters_are_poor():
    f = np.linspace(1, 80, 400)
    frf = FrequencyResponse(f, P150.frequency_response(f), np.nan, 1)
    r = fit_sopdt(frf, max_delay_s=1e-3)
    assert r.fit_quality == "poor" and any("delay ended at the upper bound 1 ms" in x for x in r.reasons)
    good = fit_sopdt(frf)
    assert good.fit_quality == "good" and good.reasons == ()
    # a band far below a 2 kHz resonance: w and zeta are not determined by the data
    hi = PlantModel(2000.0, 0.3, 1e-3)
    r = fit_sopdt(FrequencyResponse(f, hi.frequency_response(f) + 1e-3 * np.exp(1j * f), np.nan, 1))
    assert r.fit_quality == "poor"


def test_json_has_no_nan_literals():
    f = np.linspace(1, 80, 400)
    r = fit_sopdt(FrequencyResponse(f, P150.frequency_response(f), np.nan, 1))
    d = r.as_dict()
    object.__setattr__(r, "zeta_std", float("nan"))
    assert r.as_dict()["zeta_std"] is None
    json.dumps(r.as_dict(), allow_nan=False)
    assert d["convention"] == "continuous" and d["delay_ms_continuous"] == pytest.approx(P150.delay_s * 1e3, rel=1e-6)


def test_sampled_response_of_the_fit_against_scipy_zoh():
    """The fit's sampled model against an independent reference: scipy's ZOH discretization of
    the delay-free plant, times z^-d for a whole-sample delay (1e-9 of the peak: two ways of
    computing the same exponentials)."""
    from scipy import signal

    f = np.linspace(0.1, 499, 2000)
    zi = np.exp(-2j * np.pi * f * 1e-3)
    for fn in (0.5, 32.0, 120.0, 400.0):
        for zeta in (0.01, 0.0831, 0.9, 1.0, 1.5, 8.0):
            w = 2 * np.pi * fn
            num, den, _ = signal.cont2discrete(([w * w], [1.0, 2 * zeta * w, w * w]), 1e-3, method="zoh")
            z = 1 / zi
            ref0 = np.polyval(np.ravel(num), z) / np.polyval(den, z)
            for d in (0, 3, 10):
                got = response(f, fn, zeta, d * 1e-3, 1.0, "sampled", 1e-3)
                assert_allclose(got, ref0 * zi**d, rtol=0, atol=1e-9 * np.max(np.abs(ref0)))


@pytest.mark.parametrize(
    "plant, noise", [(P150, 0.01), (PlantModel(5.0, 0.01, 3e-3), 0.2), (PlantModel(10.0, 0.01, 3e-3), 0.05)]
)
def test_standard_errors_are_honest_across_noise_levels(plant, noise):
    """z-scores of unit RMS over 12 seeds (chi-square, 12 dof: 99 % of RMS values lie in
    0.51-1.48), from 1 % to 20 % output noise, with the record's leakage term modelled."""
    ex = excitation.chirp(0, 100, 20, 0.5)
    y0 = plant.discretize(1e-3).simulate(ex.value)
    z = []
    for seed in range(12):
        y = y0 + np.random.default_rng(seed).normal(size=y0.size) * noise * np.std(y0)
        r = fit_sopdt(estimate_frf(ex.value, y, 1000.0, warn=False))
        err = np.array([r.plant.freq_hz - plant.freq_hz, r.plant.zeta - plant.zeta, r.plant.delay_s - plant.delay_s])
        z.append(err / np.array([r.freq_hz_std, r.zeta_std, r.delay_s_std]))
    z_rms = np.sqrt(np.mean(np.square(z), axis=0))
    assert np.all(z_rms > 0.5) and np.all(z_rms < 1.6), z_rms


def test_noise_free_chirp_has_no_leakage_floor():
    ex = excitation.chirp(0, 100, 20, 0.5)
    r = fit_sopdt(estimate_frf(ex.value, P150.discretize(1e-3).simulate(ex.value), 1000.0, warn=False))
    assert abs(r.plant.freq_hz - P150.freq_hz) < 1e-8 and r.freq_hz_std < 1e-8
    off = fit_sopdt(estimate_frf(ex.value, P150.discretize(1e-3).simulate(ex.value), 1000.0, warn=False), leakage=False)
    assert off.freq_hz_std > 1e-4  # without the leakage term the noise-free fit keeps a floor


#: one fresh interpreter answers both import questions: first rdht.ident.fit and
#: rdht.ident.identify on their own (the package's __init__, which imports the controller, not
#: executed), then, with every rdht module forgotten and numba still not loaded (else the first
#: answer is already True), ``import rdht.ident.fit`` through the package
_IMPORTS = (
    "import importlib.util, sys, types\n"
    "spec = importlib.util.find_spec('rdht')\n"
    "m = types.ModuleType('rdht'); m.__path__ = list(spec.submodule_search_locations)\n"
    "sys.modules['rdht'] = m\n"
    "import rdht.ident.fit, rdht.ident.identify\n"
    "alone = 'numba' in sys.modules\n"
    "for name in [n for n in sys.modules if n == 'rdht' or n.startswith('rdht.')]:\n"
    "    del sys.modules[name]\n"
    "import rdht.ident.fit\n"
    "print(alone, 'numba' in sys.modules)"
)


@pytest.fixture(scope="module")
def numba_loaded():
    """``(by the fit modules alone, by import rdht.ident.fit)``: whether numba was imported."""
    out = subprocess.run([sys.executable, "-c", _IMPORTS], capture_output=True, text=True, check=True).stdout
    alone, through_package = out.split()
    return alone == "True", through_package == "True"


def test_the_fit_modules_do_not_import_numba(numba_loaded):
    """rdht.ident.fit and rdht.ident.identify on their own (see the next test for the package)."""
    assert numba_loaded[0] is False


def test_importing_the_fit_does_not_load_numba(numba_loaded):
    assert numba_loaded[1] is False


def test_the_fit_calls_no_matrix_exponential(monkeypatch):
    """The sampled model's response is in closed form: no expm per residual."""
    import scipy.linalg

    import rdht.model.plant as plant_module

    def forbidden(*a, **k):
        raise AssertionError("expm called inside the fit")

    ex = excitation.chirp(0, 100, 10, 0.5)
    frf = estimate_frf(ex.value, _noisy(P150, ex.value, 0.07, 0), 1000.0, warn=False)
    # fits and the grid search's responses are kept between fits: computed afresh here, under the ban
    fit_module.clear_caches()
    monkeypatch.setattr(scipy.linalg, "expm", forbidden)
    if hasattr(plant_module, "expm"):
        monkeypatch.setattr(plant_module, "expm", forbidden)
    r = fit_sopdt(frf)
    assert abs(r.plant.freq_hz - P150.freq_hz) < 0.05 and r.fit_quality == "good"
