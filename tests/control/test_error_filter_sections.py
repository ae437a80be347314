"""The two-section model-error filter F = F1 F2 in the runtime controller: fault policy, state
handling, linear state space, and retune / set_gains / copy of both sections."""

import math

import numpy as np
import pytest
from two_section_filter import GENERAL, PLANT
from two_section_filter import filtered as _filtered
from two_section_filter import general as _general
from two_section_filter import pid as _pid
from two_section_filter import stream as _stream

from rdht.control import equations as eq
from rdht.control import structures
from rdht.control.controller import TorqueController
from rdht.control.tuning import tune_discrete
from rdht.model.plant import PlantModel


def _walk(body):
    for s in body:
        yield s
        if isinstance(s, eq.If):
            yield from _walk(s.then)
            yield from _walk(s.orelse)


def _f_in_state(ctl):
    k = ctl.coefficients
    return eq.ErrorFilter(
        eq.Biquad(k["fb0"], k["fb1"], k["fb2"], k["fa1"], k["fa2"]),
        eq.Biquad(k["f2b0"], k["f2b1"], k["f2b2"], k["f2a1"], k["f2a2"]),
    )


def _settled_then_retuned(structure, gain=1.1, n=4000, at=3000):
    """Commands of a loop settled at 5 Nm on a plant with a gain error, retuned at sample ``at``."""
    ctl = TorqueController.design(PLANT, 25.0, 0.7071, structure=structure)
    true = PlantModel(PLANT.freq_hz, PLANT.zeta, PLANT.delay_s, gain=gain)
    dp = true.discretize(1e-3)
    d = dp.delay_samples
    x, hist, us = np.zeros(2), [0.0] * (n + d + 2), np.empty(n)
    for k in range(n):
        if k == at:
            ctl.retune(15.0, 0.9)
        us[k] = u = ctl.step(5.0, float(dp.c @ x))
        hist[k + d + 1] = u
        x = dp.phi @ x + dp.gamma_a * hist[k] + dp.gamma_b * hist[k + 1]
    return us[at - 1], us[at:]


@pytest.mark.parametrize("name", ["f2z1", "f2z2"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_f2_state_gives_safe_output_and_fault_bit(name, bad):
    ctl = _general(safe_output=0.7)
    _stream(ctl, 50)
    ctl.state[eq.INDEX[name]] = bad
    u = ctl.step(1.0, 0.2)
    assert u == 0.7 and ctl.fault & eq.FAULT_STATE
    st = ctl.named_state
    assert st["f2z1"] == 0.0 and st["f2z2"] == 0.0  # re-initialised at rest
    u = ctl.step(1.0, 0.2)
    assert math.isfinite(u) and ctl.fault == 0


def test_f2_states_are_guarded_in_the_description():
    assert {"f2z1", "f2z2"} <= set(eq._GUARDED)
    for proc in (eq.RESET, eq.PRIME):
        assigned = {s.target for s in _walk(proc.body) if isinstance(s, eq.Assign)}
        assert {"f2z1", "f2z2"} <= assigned, proc.name


def test_reset_and_prime_clear_the_f2_states():
    ctl = _general()
    _stream(ctl, 60)
    assert ctl.named_state["f2z1"] != 0.0 and ctl.named_state["f2z2"] != 0.0
    ctl.prime(2.0)
    assert ctl.named_state["f2z1"] == 0.0 and ctl.named_state["f2z2"] == 0.0
    _stream(ctl, 60)
    ctl.reset()
    assert ctl.named_state["f2z1"] == 0.0 and ctl.named_state["f2z2"] == 0.0


def test_named_state_and_coefficients_carry_the_second_section():
    ctl = _general()
    k = ctl.coefficients
    sec = GENERAL.second
    assert (k["f2b0"], k["f2b1"], k["f2b2"], k["f2a1"], k["f2a2"]) == (sec.b0, sec.b1, sec.b2, sec.a1, sec.a2)
    assert {"f2z1", "f2z2"} <= set(ctl.named_state)


def test_a_biquad_is_the_cascade_with_an_identity_second_section():
    ctl = TorqueController(_pid(), model=PLANT, error_filter=GENERAL.first)
    assert ctl.config.error_filter == eq.ErrorFilter(first=GENERAL.first)
    ref = TorqueController(_pid(), model=PLANT, error_filter=eq.ErrorFilter(first=GENERAL.first))
    assert np.array_equal(_stream(ctl), _stream(ref))


def test_linear_state_space_and_to_control_match_the_kernel_with_two_sections():
    ctl = _general(torque_limit=1e6)  # never saturates: the linear model is exact
    a, b, c, d = ctl.linear_state_space()
    rng = np.random.default_rng(1)
    n = 300
    r, y = rng.standard_normal(n), rng.standard_normal(n)
    x = np.zeros(a.shape[0])
    u_ss = np.empty(n)
    for k in range(n):
        u_ss[k] = (c @ x + d @ [r[k], y[k]])[0]
        x = a @ x + b @ [r[k], y[k]]
    u_k = np.array([ctl.step(float(p), float(q)) for p, q in zip(r, y, strict=True)])
    # same operations up to the order of summation: rounding, ~1e-15 of the ~1e2 amplitude
    assert np.max(np.abs(u_ss - u_k)) <= 1e-11 * max(1.0, np.max(np.abs(u_k)))
    control = pytest.importorskip("control")
    sys = ctl.to_control()
    assert sys.nstates == a.shape[0]
    t = np.arange(n) * ctl.dt
    resp = control.forced_response(sys, T=t, U=np.vstack([r, y]))
    assert np.max(np.abs(np.ravel(resp.outputs) - u_k)) <= 1e-11 * max(1.0, np.max(np.abs(u_k)))


def test_retune_redesigns_both_sections_in_the_live_state():
    opts = {"freq_ratio": 1.5, "zeta": 0.4}
    ctl = _filtered(**opts)
    _stream(ctl, 100)
    ctl.retune(20.0, 0.8)
    ref = TorqueController.design(PLANT, 20.0, 0.8, structure="filtered_smith", structure_options=opts)
    assert _f_in_state(ctl) == ref.config.error_filter == ctl.config.error_filter
    assert ctl.config.error_filter.second != eq.Biquad()  # the second section really changed
    assert ctl.coefficients == ref.coefficients


def test_set_gains_redesigns_both_sections():
    ctl = _filtered()
    before = ctl.config.error_filter
    pid = tune_discrete(PLANT, 15.0, 1.0, 1e-3)
    ctl.set_gains(pid)
    want = structures.design_filter(PLANT, pid)
    assert _f_in_state(ctl) == want == ctl.config.error_filter
    # F's poles depend on the plant only: the second section is unchanged, the first is not
    assert want.second == before.second and want.first != before.first


def test_copy_keeps_both_sections_and_the_options():
    opts = {"freq_ratio": 1.5, "zeta": 0.4}
    ctl = _filtered(**opts)
    _stream(ctl, 80)
    cp = ctl.copy()
    assert _f_in_state(cp) == ctl.config.error_filter and cp.named_state["f2z1"] == ctl.named_state["f2z1"]
    cp.retune(20.0, 0.8)
    ref = TorqueController.design(PLANT, 20.0, 0.8, structure="filtered_smith", structure_options=opts)
    assert cp.config.error_filter == ref.config.error_filter
    assert ctl.config.error_filter == _filtered(**opts).config.error_filter  # the original untouched


@pytest.mark.parametrize("structure", ["smith", "filtered_smith"])
def test_retune_is_bumpless_when_the_model_is_not_exact(structure):
    """Was a bug for filtered_smith (src/rdht/control/controller.py set_gains, ~line 440: "its states
    are kept; the model error they filter is ~0 when settled"; pre-existing, 0.43 Nm with the
    one-biquad F): with any model error the settled model error is not 0 (10 % gain error:
    0.45 Nm), F1's new numerator acts on the kept states, and the command, settled at 4.545 Nm,
    moves by 0.09 Nm after retune, which promises "without a bump in the output". The smith
    structure moves by 2e-15 Nm. (Re-solving F's states for the new numerator at the settled
    input would keep it: both designs have F(1) = 1 and the same steady state.)"""
    before, after = _settled_then_retuned(structure)
    # 1e-6 Nm: far above rounding (the smith loop: 1e-15), far below anything a joint feels
    assert np.max(np.abs(after - before)) <= 1e-6, np.max(np.abs(after - before))
