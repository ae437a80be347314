import math

import numpy as np
import pytest
from conftest import ZETA_T
from hypothesis import given
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from rdht.control.tuning import (
    DiscretePid,
    KbPid,
    ParallelPid,
    discretize_pid,
    kb_from_parallel,
    parallel_from_kb,
    target_model,
    tune,
    tune_discrete,
)
from rdht.model.constants import PAPER_PRINTED_GAINS_150, SPEC_GAINS
from rdht.model.plant import PlantModel


def _round_like(x, ref):
    """Round x to the number of significant digits ``ref`` is printed with."""
    text = f"{ref:.10g}".lstrip("-").replace(".", "").lstrip("0")
    digits = len(text)
    return float(f"{x:.{digits}g}")


@pytest.mark.parametrize("cm", [100, 150, 200])
def test_gains_reproduce_spec_section_4_to_the_printed_digits(cm):
    g = tune(PlantModel.from_table1(cm), 25.0, ZETA_T)
    par = g.to_parallel()
    got = {"kb_p": g.kb_p, "kb_i": g.kb_i, "kb_d": g.kb_d, "tf_s": g.tf_s, "kp": par.kp, "ki": par.ki, "kd": par.kd}
    for key, ref in SPEC_GAINS[cm].items():
        assert _round_like(got[key], ref) == ref, (cm, key, got[key], ref)


def test_paper_printed_150cm_gains():
    g = tune(PlantModel.from_table1(150), 25.0, ZETA_T)
    assert round(g.kb_p, 4) == PAPER_PRINTED_GAINS_150["kb_p"]
    assert round(g.kb_i, 2) == PAPER_PRINTED_GAINS_150["kb_i"]
    assert round(g.kb_d, 4) == PAPER_PRINTED_GAINS_150["kb_d"]
    assert round(g.tf_s, 4) == PAPER_PRINTED_GAINS_150["tf_s"]


def test_parallel_kp_is_negative_for_the_paper_plants():
    for cm in (100, 150, 200):
        assert tune(PlantModel.from_table1(cm), 25.0, ZETA_T).to_parallel().kp < 0


plants = st.builds(PlantModel, freq_hz=st.floats(5, 200), zeta=st.floats(0.01, 2.0), delay_s=st.floats(0, 0.02))
targets = st.tuples(st.floats(1, 100), st.floats(0.2, 2.0))


@given(plants, targets)
def test_numerator_cancels_plant_poles_for_any_plant_and_target(plant, target):
    g = tune(plant, *target)
    num = g.numerator()
    den = np.array([1.0, 2 * plant.zeta * plant.omega_rad_s, plant.omega_rad_s**2])
    assert_allclose(num / num[0], den, rtol=1e-12)


@given(plants, targets)
def test_delay_free_closed_loop_is_the_target(plant, target):
    g = tune(plant, *target)
    gt = target_model(plant, *target).delay_free()
    f = np.logspace(-1, 3, 30)
    loop = g.frequency_response(f) * plant.delay_free().frequency_response(f)
    assert_allclose(loop / (1 + loop), gt.frequency_response(f), rtol=1e-9, atol=1e-12)


@given(st.floats(-5, 5), st.floats(-500, 500), st.floats(-1, 1), st.floats(1e-4, 1))
def test_form_conversions_round_trip(kp, ki, kd, tf):
    p = ParallelPid(kp=kp, ki=ki, kd=kd, tf_s=tf)
    back = parallel_from_kb(kb_from_parallel(p))
    assert_allclose([back.kp, back.ki, back.kd, back.tf_s], [kp, ki, kd, tf], rtol=1e-9, atol=1e-12)
    f = np.array([0.3, 3.0, 30.0])
    assert_allclose(p.frequency_response(f), p.to_kb().frequency_response(f), rtol=1e-9)


@pytest.mark.parametrize("method", ["tustin", "matched"])
def test_discretizations_approach_the_continuous_pid_at_low_frequency(method):
    g = tune(PlantModel.from_table1(150), 25.0, ZETA_T)
    d = discretize_pid(g, 1e-3, method)
    f = np.array([0.5, 2.0, 5.0])
    assert_allclose(d.frequency_response(f), g.frequency_response(f), rtol=2e-2)
    assert_allclose(d.integral_gain, g.kb_i, rtol=1e-12)


@given(plants.filter(lambda p: p.freq_hz < 150), st.tuples(st.floats(2, 60), st.floats(0.3, 1.5)))
def test_exact_discrete_design_places_the_sampled_target_poles(plant, target):
    dt = 1e-3
    try:
        pid = tune_discrete(plant, *target, dt)
    except ValueError:
        return  # target not reachable at this sample rate: said so, nothing to check
    dp = plant.delay_free().discretize(dt)
    num_p, den_p = dp.tf_delay_free()
    num_c, den_c = pid.tf()
    char = np.polyadd(np.polymul(den_c, den_p), np.polymul(num_c, num_p))
    poles = np.roots(char)
    wt, xit = 2 * math.pi * target[0], target[1]
    expect = np.exp(np.roots([1, 2 * xit * wt, wt * wt]) * dt)
    plant_poles = np.exp(plant.poles() * dt)
    for pz in np.concatenate([expect, plant_poles]):  # target poles + cancelled plant poles
        assert np.min(np.abs(poles - pz)) < 1e-6 * max(1.0, abs(pz)) + 1e-6


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_tuning_validation(bad):
    p = PlantModel.from_table1(150)
    with pytest.raises(ValueError, match="target_freq_hz"):
        tune(p, bad, 0.7)
    with pytest.raises(ValueError, match="target_zeta"):
        tune(p, 25.0, bad)
    with pytest.raises(ValueError, match="tf_s"):
        KbPid(kb_p=1, kb_i=1, kb_d=1, tf_s=bad)
    with pytest.raises(ValueError, match="target_freq_hz"):
        tune_discrete(p, bad, 0.7, 1e-3)


def test_unreachable_discrete_target_is_explained():
    with pytest.raises(ValueError, match="cannot be reached"):
        tune_discrete(PlantModel.from_table1(150), 400.0, 0.7, 1e-3)
    with pytest.raises(ValueError, match="filter pole"):
        DiscretePid(c0=1, r_i=1, r_f=1, a=1.0, dt_s=1e-3)
