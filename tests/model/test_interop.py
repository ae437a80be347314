"""Interop with scipy.signal and python-control (an optional extra, tested when installed)."""

import math

import numpy as np
import pytest
from conftest import ZETA_T
from numpy.testing import assert_allclose
from scipy import signal

from rdht.control import analysis
from rdht.control.controller import TorqueController
from rdht.model.plant import PlantModel, pade

F_HZ = np.logspace(-1, 2.5, 40)


@pytest.fixture(scope="module")
def plant():
    return PlantModel(freq_hz=32.02, zeta=0.0831, delay_s=3.75e-3, gain=1.3)


def _scipy_response(system, f_hz):
    return signal.freqresp(system, w=2 * np.pi * f_hz)[1]


def test_to_scipy_is_the_delay_free_part_plus_the_exact_delay(plant):
    system, delay_s = plant.to_scipy()
    assert delay_s == plant.delay_s
    h = _scipy_response(system, F_HZ) * np.exp(-2j * np.pi * F_HZ * delay_s)
    assert_allclose(h, plant.frequency_response(F_HZ), rtol=1e-12)  # rounding of two evaluations


@pytest.mark.parametrize("order", [1, 3, 6])
def test_to_scipy_with_pade_is_all_pass_and_matches_the_delay_at_low_frequency(plant, order):
    system, delay_s = plant.to_scipy(pade_order=order)
    assert delay_s == 0.0
    h = _scipy_response(system, F_HZ)
    h0 = plant.delay_free().frequency_response(F_HZ)
    assert_allclose(np.abs(h), np.abs(h0), rtol=1e-9)  # the Pade factor is all-pass
    # phase error of the (n, n) Pade approximant: its leading term (n!)^2 / ((2n)! (2n+1)!)
    # x^(2n+1), x = w tau; the next terms are O(x^2) smaller: < 5 % for x < 0.3
    x = 2 * np.pi * F_HZ * plant.delay_s
    low = (x < 0.3) & (x > 1e-2)  # below, the error is at rounding level
    err = np.abs(np.angle(h[low] / plant.frequency_response(F_HZ[low])))
    lead = math.factorial(order) ** 2 / (math.factorial(2 * order) * math.factorial(2 * order + 1))
    assert_allclose(err, lead * x[low] ** (2 * order + 1), rtol=0.05, atol=1e-12)


def test_pade_closed_form_against_its_defining_series():
    # exp(-x) = N(x)/D(x) + O(x^(2n+1)): the Taylor coefficients of D exp(-x) - N vanish to 2n
    for n in (1, 2, 4, 7):
        num, den = pade(1.0, n)
        series = np.array([(-1.0) ** k / math.factorial(k) for k in range(2 * n + 1)])
        prod = np.convolve(den[::-1], series)[: 2 * n + 1]  # ascending powers of s
        # rounding relative to the largest coefficient (den is monic in s^n: up to 1e4 at n = 7)
        assert_allclose((prod - np.concatenate([num[::-1], np.zeros(n)])) / np.max(np.abs(den)), 0.0, atol=1e-15)


def test_pade_order_is_validated(plant):
    for bad in (0, 21, 2.5, True, "3"):
        with pytest.raises(ValueError, match="pade_order must be an integer from 1 to 20"):
            plant.to_scipy(pade_order=bad)


def test_zero_delay_pade_is_the_plant_itself():
    p = PlantModel(freq_hz=10.0, zeta=0.3, delay_s=0.0)
    system, delay_s = p.to_scipy(pade_order=4)
    assert delay_s == 0.0
    assert_allclose(_scipy_response(system, F_HZ), p.frequency_response(F_HZ), rtol=1e-12)


# ---- python-control -----------------------------------------------------------------------


def test_to_control_matches_the_model_and_the_scipy_form(plant):
    control = pytest.importorskip("control")
    system, delay_s = plant.to_control()
    assert isinstance(system, control.TransferFunction) and control.isctime(system, strict=True)
    assert delay_s == plant.delay_s
    h = system(2j * np.pi * F_HZ) * np.exp(-2j * np.pi * F_HZ * delay_s)
    assert_allclose(h, plant.frequency_response(F_HZ), rtol=1e-12)
    # poles and DC gain from python-control's own algebra
    assert_allclose(np.sort_complex(system.poles()), np.sort_complex(plant.poles()), rtol=1e-12)
    assert control.dcgain(system) == pytest.approx(plant.gain, rel=1e-14)


def test_to_control_with_pade_uses_control_pade(plant):
    control = pytest.importorskip("control")
    system, delay_s = plant.to_control(pade_order=3)
    assert delay_s == 0.0
    ref = control.tf(*plant.transfer_coefficients()) * control.tf(*control.pade(plant.delay_s, 3))
    assert_allclose(system(2j * np.pi * F_HZ), ref(2j * np.pi * F_HZ), rtol=1e-12)
    # and our closed-form Pade (used by to_scipy) is the same approximant
    num, den = control.pade(plant.delay_s, 3)
    assert_allclose(pade(plant.delay_s, 3)[0], num, rtol=1e-12)
    assert_allclose(pade(plant.delay_s, 3)[1], den, rtol=1e-12)


def test_from_control_round_trip_and_state_space(plant):
    control = pytest.importorskip("control")
    back = PlantModel.from_control(*plant.to_control())
    for name in ("freq_hz", "zeta", "delay_s", "gain"):
        assert getattr(back, name) == pytest.approx(getattr(plant, name), rel=1e-13)
    # any realization of the same system, e.g. a state-space one with a scaled denominator
    w = plant.omega_rad_s
    ss = control.tf2ss(control.tf([3.0 * plant.gain * w * w], [3.0, 6.0 * plant.zeta * w, 3.0 * w * w]))
    got = PlantModel.from_control(ss, delay_s=1e-3)
    assert got.freq_hz == pytest.approx(plant.freq_hz, rel=1e-12)
    assert got.zeta == pytest.approx(plant.zeta, rel=1e-12)
    assert got.gain == pytest.approx(plant.gain, rel=1e-12)
    assert got.delay_s == 1e-3


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda c: c.tf([1.0], [1.0, 2.0, 3.0], 1e-3), "continuous-time"),
        (lambda c: c.tf([1.0, 1.0], [1.0, 2.0, 3.0]), "numerator of degree 0"),
        (lambda c: c.tf([1.0], [1.0, 2.0, 3.0, 4.0]), "denominator of degree 2"),
        (lambda c: c.tf([1.0], [1.0, -2.0, 3.0]), "stable second-order denominator"),
        (lambda c: c.tf([-1.0], [1.0, 2.0, 3.0]), "gain"),
        (lambda c: c.ss(np.eye(2) * -1.0, np.eye(2), np.eye(2), np.zeros((2, 2))), "SISO"),
    ],
)
def test_from_control_rejects_what_is_not_the_plant_of_equation_2(make, match):
    control = pytest.importorskip("control")
    with pytest.raises(ValueError, match=match):
        PlantModel.from_control(make(control))


def test_sampled_plant_and_controller_as_discrete_control_systems(plant):
    control = pytest.importorskip("control")
    dt = 1e-3
    dp = plant.discretize(dt)
    z = np.exp(2j * np.pi * F_HZ[F_HZ < 450] * dt)
    sys_d = dp.to_control()
    assert control.isdtime(sys_d, strict=True) and sys_d.dt == dt
    assert_allclose(sys_d(z), dp.transfer(z), rtol=1e-10)
    assert_allclose(dp.to_control(delayed=False)(z), dp.transfer(z, delayed=False), rtol=1e-12)
    ctl = TorqueController.design(plant, 25.0, ZETA_T)
    c_d = ctl.pid.to_control()
    assert c_d.dt == dt
    assert_allclose(c_d(z), ctl.pid.transfer(z), rtol=1e-10)


def test_python_control_closes_the_loop_like_the_analysis_module(plant):
    # an independent check of analysis.closed_loop_response: feedback() of python-control
    # on C(z) P(z) for the loop without predictor (the predictor loop is C P / (1 + C (P + M0 - M)))
    control = pytest.importorskip("control")
    ctl = TorqueController.design(plant, 25.0, ZETA_T, smith=False)
    loop = control.feedback(ctl.pid.to_control() * plant.discretize(ctl.dt).to_control(), 1)
    f = np.array([1.0, 5.0, 20.0, 40.0])
    z = np.exp(2j * np.pi * f * ctl.dt)
    assert_allclose(loop(z), analysis.closed_loop_response(ctl, plant, f), rtol=1e-8)
    # and the closed-loop poles agree with analysis.closed_loop_poles
    assert_allclose(np.sort_complex(loop.poles()), np.sort_complex(analysis.closed_loop_poles(ctl, plant)), atol=1e-8)
