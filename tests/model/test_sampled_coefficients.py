"""model.plant.sampled_coefficients, the sampling a fit's residual and grid search use: the
same floats as DiscretePlant's, to the last bit, for every damping regime and delay split, and
refused input named."""

import numpy as np
import pytest

from rdht.model import sampling
from rdht.model.plant import DiscretePlant, PlantModel, SampledCoefficients, response_at, sampled_coefficients

# under-, near-critically, critically and over-damped; below and above the series radius
# (w dt <= 1); delays of none, whole samples, a fraction, just below and above a sample
PLANTS = [
    (freq_hz, zeta, delay_s, gain)
    for freq_hz in (0.5, 32.02, 150.0, 480.0)
    for zeta in (1e-4, 0.0831, 1.0 - 1e-9, 1.0, 1.7, 15.0)
    for delay_s, gain in ((0.0, 1.0), (3e-3, 1.3), (3.25e-3, 0.7), (3e-3 - 1e-16, 1.0), (7.999999e-3, 2.0))
]


@pytest.mark.parametrize("dt_s", [1e-3, 2.5e-4])
def test_the_coefficients_are_the_discrete_plants_bit_for_bit(dt_s):
    zi = np.exp(-2j * np.pi * np.linspace(0.1, 0.45 / dt_s, 97) * dt_s)
    for freq_hz, zeta, delay_s, gain in PLANTS:
        dp = DiscretePlant.from_plant(PlantModel(freq_hz, zeta, delay_s, gain), dt_s)
        got = sampled_coefficients(freq_hz, zeta, delay_s, gain, dt_s)
        assert isinstance(got, SampledCoefficients)
        assert got[:7] == dp._coefficients and got.delay_samples == dp.delay_samples, (freq_hz, zeta, delay_s)
        # and the response from them is frequency_response's, to the last bit
        h = response_at(got, zi, zi ** (got.delay_samples + 1))
        assert h.tobytes() == dp._at(zi, None).tobytes()


def test_the_float_sampling_is_the_array_sampling_bit_for_bit():
    for w in (2 * np.pi * 0.5, 2 * np.pi * 32.02, 2 * np.pi * 480.0):
        for zeta in (0.0831, 1.0, 3.0):
            for eps in (0.0, 1e-4, 7.5e-4):
                arrays = sampling.sample_delayed(w, zeta, 1.2, 1e-3, eps)
                flat = np.concatenate([a.ravel() for a in arrays])
                assert flat.tobytes() == np.array(sampling.sample_delayed_floats(w, zeta, 1.2, 1e-3, eps)).tobytes()


@pytest.mark.parametrize(
    "args, match",
    [
        ((0.0, 0.1, 1e-3, 1.0, 1e-3), "freq_hz, zeta and gain must be finite and > 0"),
        ((30.0, float("nan"), 1e-3, 1.0, 1e-3), "freq_hz, zeta and gain must be finite and > 0"),
        ((30.0, 0.1, 1e-3, float("inf"), 1e-3), "freq_hz, zeta and gain must be finite and > 0"),
        ((30.0, 0.1, -1e-3, 1.0, 1e-3), "delay_s must be finite and >= 0"),
        ((30.0, 0.1, 1e-3, 1.0, 0.0), "dt_s finite and > 0"),
    ],
)
def test_refused_input_is_named(args, match):
    with pytest.raises(ValueError, match=match):
        sampled_coefficients(*args)
