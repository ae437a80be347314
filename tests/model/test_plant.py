import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import signal

from rdht.model.constants import TABLE_I
from rdht.model.plant import DiscretePlant, PlantModel


def test_table1_presets_match_constants():
    # Table I prints continuous-convention delays; the model's is the sampled one, half a sample
    # shorter at the loop's period (1 ms by default, as rdht tune --delay-ms takes it)
    for cm, (f, z, d) in TABLE_I.items():
        p = PlantModel.from_table1(cm)
        assert (p.freq_hz, p.zeta) == (f, z) and p.delay_s == pytest.approx(d * 1e-3 - 0.5e-3, abs=1e-15)
        assert PlantModel.from_table1(cm, dt_s=0.2e-3).delay_s == pytest.approx(d * 1e-3 - 0.1e-3, abs=1e-15)


def test_frequency_response_is_exact_delay_times_second_order():
    p = PlantModel(freq_hz=32.02, zeta=0.0831, delay_s=3.75e-3)
    f = np.logspace(-1, 2.5, 50)
    w = 2 * np.pi * f
    _, h0 = signal.freqs([p.omega_rad_s**2], [1, 2 * p.zeta * p.omega_rad_s, p.omega_rad_s**2], worN=w)
    assert_allclose(p.frequency_response(f), h0 * np.exp(-1j * w * 3.75e-3), rtol=1e-12)
    # unit static gain, peak 1/(2 zeta sqrt(1 - zeta^2)) at w sqrt(1 - 2 zeta^2)
    fr = p.freq_hz * np.sqrt(1 - 2 * p.zeta**2)
    assert_allclose(abs(p.frequency_response(fr)), 1 / (2 * p.zeta * np.sqrt(1 - p.zeta**2)), rtol=1e-12)
    assert_allclose(
        np.angle(p.frequency_response(p.freq_hz) * np.exp(1j * 2 * np.pi * p.freq_hz * p.delay_s)),
        -np.pi / 2,
        atol=1e-12,
    )


@pytest.mark.parametrize("zeta", [0.05, 0.7, 1.0, 2.5])
def test_step_response_matches_scipy_lti(zeta):
    p = PlantModel(freq_hz=20.0, zeta=zeta, delay_s=2.3e-3)
    t = np.linspace(0, 0.3, 3001)
    w = p.omega_rad_s
    _, y = signal.step(signal.lti([w * w], [1, 2 * zeta * w, w * w]), T=t)
    shifted = np.interp(t - p.delay_s, t, y, left=0.0)
    mask = t > p.delay_s + 1e-3  # interpolation of the shift is exact only on the grid
    assert_allclose(p.step_response(t)[mask], shifted[mask], atol=2e-3)
    assert np.all(p.step_response(t[t <= p.delay_s]) == 0.0)


@pytest.mark.parametrize("delay_ms", [0.0, 0.4, 3.75, 4.0, 9.99])
def test_discretization_is_exact_at_samples_with_fractional_delay(delay_ms):
    p = PlantModel(freq_hz=32.02, zeta=0.0831, delay_s=delay_ms * 1e-3)
    dp = p.discretize(1e-3)
    assert_allclose(dp.delay_s, p.delay_s, atol=1e-15)
    t = np.arange(200) * 1e-3
    assert_allclose(dp.simulate(np.ones(200)), p.step_response(t), atol=1e-12)


def test_discrete_frequency_response_matches_simulation_of_a_sine():
    p = PlantModel.from_table1(150)
    dp = p.discretize(1e-3)
    f = 17.0
    n = 4000
    k = np.arange(n)
    y = dp.simulate(np.cos(2 * np.pi * f * k * 1e-3))
    h = dp.frequency_response(f)
    expect = np.real(h * np.exp(2j * np.pi * f * k * 1e-3))
    assert_allclose(y[-500:], expect[-500:], atol=1e-9)


def test_round_delay_option_rounds():
    dp = PlantModel(32.02, 0.0831, 3.75e-3).discretize(1e-3, delay="round")
    assert (dp.delay_samples, dp.delay_fraction) == (4, 0.0)


@pytest.mark.parametrize(
    "kw, name",
    [
        ({"freq_hz": 0.0, "zeta": 0.1, "delay_s": 0.0}, "freq_hz"),
        ({"freq_hz": float("nan"), "zeta": 0.1, "delay_s": 0.0}, "freq_hz"),
        ({"freq_hz": 10.0, "zeta": -0.1, "delay_s": 0.0}, "zeta"),
        ({"freq_hz": 10.0, "zeta": float("inf"), "delay_s": 0.0}, "zeta"),
        ({"freq_hz": 10.0, "zeta": 0.1, "delay_s": -1e-3}, "delay_s"),
        ({"freq_hz": 10.0, "zeta": 0.1, "delay_s": float("nan")}, "delay_s"),
        ({"freq_hz": 10.0, "zeta": 0.1, "delay_s": 0.0, "gain": 0.0}, "gain"),
    ],
)
def test_plant_validation_names_the_parameter(kw, name):
    with pytest.raises(ValueError, match=name):
        PlantModel(**kw)


def test_bad_preset_and_bad_discretization():
    with pytest.raises(ValueError, match="hose_cm"):
        PlantModel.from_table1(175)
    with pytest.raises(ValueError, match="dt_s"):
        DiscretePlant.from_plant(PlantModel.from_table1(150), 0.0)
    with pytest.raises(ValueError, match="delay"):
        PlantModel.from_table1(150).discretize(1e-3, delay="pade")


def test_plant_is_frozen():
    p = PlantModel.from_table1(150)
    with pytest.raises(AttributeError):
        p.freq_hz = 3.0


def test_responses_over_delays_equal_one_discretization_per_delay():
    from rdht.model.plant import sampled_responses_over_delays

    p = PlantModel(freq_hz=32.02, zeta=0.0831, delay_s=0.0, gain=1.2)
    f = np.linspace(0.5, 120.0, 301)
    taus = np.array([0.0, 0.3e-3, 1e-3, 3.75e-3, 9.999e-3, 25e-3])
    got = sampled_responses_over_delays(p, 1e-3, f, taus)
    assert got.shape == (taus.size, f.size)
    for row, tau in zip(got, taus, strict=False):
        ref = PlantModel(freq_hz=p.freq_hz, zeta=p.zeta, delay_s=tau, gain=p.gain).discretize(1e-3)
        # q^(d+1) as one exp here, as an integer power there: rounding of a few 1e-16 x d
        assert_allclose(row, ref.frequency_response(f), rtol=1e-13)
    assert sampled_responses_over_delays(p, 1e-3, f, []).shape == (0, f.size)
    with pytest.raises(ValueError, match="delays_s must be finite and >= 0"):
        sampled_responses_over_delays(p, 1e-3, f, [1e-3, -1e-4])
