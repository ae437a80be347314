"""Adaptive predictor: the closed-loop estimate is unbiased where the naive one is not, its
standard errors are calibrated, updates are certified and bumpless, bad input is refused."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import lfilter

from rdht._validate import InputError
from rdht.control import adaptive as A
from rdht.control import kernel
from rdht.control.controller import TorqueController
from rdht.model.plant import DiscretePlant, PlantModel

DT = 1e-3
TRUE = PlantModel(30.0, 0.09, 3.6e-3, 1.05)
DESIGN = PlantModel.from_table1(150)


def closed_loop(true, design, n, seed, noise_rms, pole, square_hz=0.5, switch=None):
    """The Smith-predictor loop designed on ``design`` around the exact sampled ``true`` plant,
    with output noise of RMS ``noise_rms`` (Nm) coloured by a first-order pole at ``pole``
    (0: white), the setpoint a ``square_hz`` square wave plus a 0.1 Nm dither; ``switch`` =
    (k, model): from sample k on, the design on that model (installed bumplessly). Returns
    (r, u, y)."""
    ctl = TorqueController.design(design, 25.0, 0.7071)
    if switch is not None:
        ctl = A.AdaptiveController(ctl, 0.02)
    dp = DiscretePlant.from_plant(true, DT)
    rng = np.random.default_rng(seed)
    v = lfilter([1.0 - pole], [1.0, -pole], rng.standard_normal(n))
    v *= noise_rms / np.std(v)
    r = np.resize(A.dither(0.1, DT), n) + 0.5 * np.sign(np.sin(2 * np.pi * square_hz * DT * np.arange(n)))
    # the state update in plain floats (the loop is the test's cost; numpy's 2 x 2 products
    # would be most of it)
    (p00, p01), (p10, p11) = dp.phi.tolist()
    c0, c1 = dp.c.tolist()
    (a0, a1), (b0, b1) = dp.gamma_a.tolist(), dp.gamma_b.tolist()
    x0 = x1 = 0.0
    u, y = [0.0] * n, [0.0] * n
    d = dp.delay_samples
    rl, vl = r.tolist(), v.tolist()
    step = ctl.step
    for k in range(n):
        if switch is not None and k == switch[0]:
            ctl.install(switch[1], 25.0)
        y[k] = yk = c0 * x0 + c1 * x1 + vl[k]
        u[k] = step(rl[k], yk)
        ua = u[k - d - 1] if k - d - 1 >= 0 else 0.0
        ub = u[k - d] if k - d >= 0 else 0.0
        x0, x1 = p00 * x0 + p01 * x1 + a0 * ua + b0 * ub, p10 * x0 + p11 * x1 + a1 * ua + b1 * ub
    return r, np.array(u), np.array(y)


@pytest.fixture(scope="module")
def coloured_runs():
    # strongly coloured noise (pole 0.95, ~8 Hz corner) at 2.5 x the sensor noise: the
    # command carries it back into the plant's input, the case where a direct fit is biased
    out = []
    for seed in range(10):
        r, u, y = closed_loop(TRUE, DESIGN, 2000, seed, 0.05, 0.95)
        out.append(
            (
                A.estimate_closed_loop(r, u, y, DT, DESIGN),
                A.estimate_closed_loop(r, u, y, DT, DESIGN, instrument=False),
            )
        )
    return out


def test_the_instrumented_estimate_is_unbiased_in_closed_loop_where_the_naive_one_is_not(coloured_runs):
    iv = np.array([[e.freq_hz, e.delay_s] for e, _ in coloured_runs])
    naive = np.array([[e.freq_hz, e.delay_s] for _, e in coloured_runs])
    # ten windows: the standard error of the mean delay is ~0.05 ms (0.16 ms spread / sqrt 10);
    # the instrumented mean within 0.1 ms (2 such errors, 0.1 sample) and 1 % in frequency
    assert abs(iv[:, 1].mean() - TRUE.delay_s) < 0.1e-3
    assert abs(iv[:, 0].mean() / TRUE.freq_hz - 1.0) < 0.01
    # the direct fit's delay is off by more than 0.2 ms (4 such errors): a bias, not noise
    assert naive[:, 1].mean() - TRUE.delay_s > 0.2e-3


def test_standard_errors_are_calibrated_against_the_spread_over_seeds():
    ests = []
    for seed in range(10):
        r, u, y = closed_loop(TRUE, DESIGN, 2000, seed, 0.02, 0.0)
        ests.append(A.estimate_closed_loop(r, u, y, DT, DESIGN))
    for name in ("freq_hz", "delay_s"):
        spread = np.std([getattr(e, name) for e in ests], ddof=1)
        claimed = np.mean([getattr(e, name + "_std") for e in ests])
        # ten samples give the spread to about +/- 25 % (one sigma); a factor 2 either way is
        # a wrong error model, not sampling
        assert 0.5 < spread / claimed < 2.0, name
    assert all(e.informative for e in ests)


def test_a_constant_setpoint_is_not_enough_excitation():
    n = 2000
    est = A.estimate_closed_loop(np.ones(n), np.ones(n), np.ones(n), DT, DESIGN)
    assert not est.informative
    assert "no excitation" in est.reason and "dither" in est.reason
    assert est.plant == DESIGN  # nothing learned: the start is kept


def test_a_short_window_is_refused():
    with pytest.raises(InputError, match="at least 480 samples"):
        A.estimate_closed_loop(np.zeros(100), np.zeros(100), np.zeros(100), DT, DESIGN)


def test_the_dither_has_the_documented_rms_and_band():
    d = A.dither(0.1, DT)
    assert np.sqrt(np.mean(d * d)) == pytest.approx(0.1, rel=1e-12)
    spec = np.abs(np.fft.rfft(d))
    f = np.fft.rfftfreq(d.size, DT)
    inside = (f >= 2.0) & (f <= 80.0)
    assert spec[~inside].max() < 1e-9 * spec[inside].max()
    assert np.max(np.abs(d)) / 0.1 < 2.5  # Schroeder phases: a low crest factor


# ---------------------------------------------------------------------------------------------
# installing a design
# ---------------------------------------------------------------------------------------------


def _drive(ctl, n, seed):
    rng = np.random.default_rng(seed)
    return [ctl.step(float(a), float(b)) for a, b in rng.standard_normal((n, 2))]


def test_set_coefficients_of_a_retuned_design_is_retune_bit_for_bit():
    a = TorqueController.design(DESIGN, 25.0, 0.7071)
    b = a.copy()
    _drive(a, 100, 0)
    _drive(b, 100, 0)
    a.retune(18.0, 0.7071)
    assert A.set_coefficients(b.state, TorqueController.design(DESIGN, 18.0, 0.7071).coefficients) == 0
    assert np.array_equal(a.state, b.state)
    assert _drive(a, 200, 1) == _drive(b, 200, 1)


@pytest.mark.parametrize(
    ("change", "why"),
    [({"nb": 99}, "another delay line"), ({"d": 7}, "d + 2 > nb"), ({"c0": math.nan}, "not finite")],
)
def test_set_coefficients_refuses_and_changes_nothing(change, why):
    a = TorqueController.design(DESIGN, 25.0, 0.7071)
    _drive(a, 50, 0)
    before = a.state.copy()
    coeffs = dict(a.coefficients, **change)
    assert A.set_coefficients(a.state, coeffs) == 1, why
    assert np.array_equal(a.state, before, equal_nan=True)


def test_an_install_in_a_settled_loop_does_not_move_the_command():
    ad = A.AdaptiveController(TorqueController.design(DESIGN, 25.0, 0.7071), 0.02)
    ad.prime(2.0)
    # settled: the measurement is what the delayed model predicts, so the error is zero
    y = float(kernel.read_state(ad.state)["xd_0"])
    u0 = ad.step(2.0, y)
    old_c0 = ad.coefficients["c0"]
    ad.install(PlantModel(27.0, 0.07, 5.2e-3, 1.1), 25.0)
    assert ad.coefficients["c0"] != old_c0 and ad.coefficients["d"] == 5
    u1 = ad.step(2.0, y)
    assert u1 == pytest.approx(u0, abs=1e-12)


def test_adaptation_needs_a_designed_smith_controller():
    from rdht.control.tuning import tune_discrete

    bare = TorqueController(tune_discrete(DESIGN, 25.0, 0.7071, DT), model=DESIGN)
    with pytest.raises(InputError, match="needs the design target"):
        A.AdaptiveController(bare, 0.02)
    pid_only = TorqueController(tune_discrete(DESIGN, 25.0, 0.7071, DT), smith=False)
    with pytest.raises(InputError, match="a plant model for the predictor and the design target"):
        A.AdaptiveController(pid_only, 0.02)


# ---------------------------------------------------------------------------------------------
# certified updates
# ---------------------------------------------------------------------------------------------


def _est(freq_hz, zeta, delay_s, gain, rel=0.002, informative=True):
    return A.Estimate(
        freq_hz,
        zeta,
        delay_s,
        gain,
        rel * freq_hz,
        rel * zeta * 5,
        0.03e-3,
        rel * gain,
        0.02,
        2000,
        DT,
        informative,
        "" if informative else "not enough excitation: test",
    )


def _sup():
    return A.Supervisor(DESIGN, 25.0, 0.7071, DT)


def test_estimates_within_the_hysteresis_change_nothing():
    sup = _sup()
    for k in range(10):  # scattered by up to 2 % in frequency and 0.25 sample in delay
        sign = 1 if k % 2 else -1
        d = sup.decide(_est(DESIGN.freq_hz * (1 + 0.02 * sign), DESIGN.zeta, DESIGN.delay_s + 0.25e-3 * sign, 1.0))
        assert d.action == "keep"
    assert sup.updates == 0 and sup.model == DESIGN


def test_a_single_outlier_installs_nothing():
    sup = _sup()
    assert sup.decide(_est(0.9 * DESIGN.freq_hz, DESIGN.zeta, DESIGN.delay_s, 1.0)).action == "keep"
    assert sup.decide(_est(DESIGN.freq_hz, DESIGN.zeta, DESIGN.delay_s, 1.0)).action == "keep"
    assert sup.updates == 0


def test_a_moved_plant_installs_a_certified_design_at_the_target():
    from rdht.control import robust

    sup = _sup()
    # -6 %: the installed design is still certified on it (index ~0.46), so hysteresis
    # applies: one estimate is not enough, the second in a row installs
    est = _est(0.94 * DESIGN.freq_hz, DESIGN.zeta, DESIGN.delay_s, 1.0)
    assert sup.decide(est).action == "keep" and sup.updates == 0
    d = sup.decide(est)
    assert d.action == "update" and d.target_freq_hz == 25.0 and sup.updates == 1
    assert d.model.freq_hz == pytest.approx(est.freq_hz)
    # the certificate it was installed on, recomputed independently of the supervisor
    err = A.estimate_error(est, d.model, DT)
    assert robust.robust_index(err, d.model, 25.0, 0.7071, DT).index * robust.SAFETY <= 1.0


def test_a_move_that_uncertifies_the_installed_design_installs_at_once():
    sup = _sup()
    # -12 %: the installed design's index on it is ~0.93 > 1 / 1.2, no hysteresis
    d = sup.decide(_est(0.88 * DESIGN.freq_hz, DESIGN.zeta, DESIGN.delay_s, 1.0))
    assert d.action == "update" and "no longer certified" in d.reason and sup.updates == 1


def test_a_delay_beyond_the_installed_range_falls_back_to_a_certified_lower_target():
    from rdht.control import robust

    sup = _sup()
    # +6 ms known to +/- 5 ms: the installed design is not certified on it, nor is the target
    # on the estimate (a delay box of +/- 10 ms at 25 Hz), so a lower target is installed
    est = _est(DESIGN.freq_hz, DESIGN.zeta, DESIGN.delay_s + 6e-3, 1.0)
    est = A.Estimate(**{**est.__dict__, "delay_s_std": 5e-3})
    d = sup.decide(est)
    assert d.action == "fallback" and sup.fallbacks == 1
    assert 5.0 <= d.target_freq_hz < 25.0
    err = A.estimate_error(est, d.model, DT)
    assert robust.robust_index(err, d.model, d.target_freq_hz, 0.7071, DT).index * robust.SAFETY <= 1.0
    assert "no longer certified" in d.reason


def test_a_delay_beyond_the_delay_line_is_rejected_while_the_design_holds():
    sup = A.Supervisor(DESIGN, 25.0, 0.7071, DT, max_delay_s=DESIGN.delay_s + 0.2e-3)
    est = _est(DESIGN.freq_hz, DESIGN.zeta, DESIGN.delay_s + 0.6e-3, 1.0)
    sup.decide(est)
    d = sup.decide(est)
    assert d.action == "rejected" and sup.rejected == 1 and sup.model == DESIGN
    assert "does not fit the delay line" in d.reason


def test_without_excitation_the_certified_design_is_kept():
    sup = _sup()
    d = sup.decide(_est(20.0, 0.3, 9e-3, 2.0, informative=False))
    assert d.action == "starved" and sup.starved == 1 and sup.model == DESIGN
    assert "not enough excitation" in d.reason


@settings(max_examples=12, deadline=None, derandomize=True)
@given(
    freq_ratio=st.floats(0.6, 1.5),
    zeta=st.floats(0.03, 0.4),
    extra_delay_ms=st.floats(-2.0, 8.0),
    rel_std=st.floats(0.001, 0.01),
    delay_std_ms=st.floats(0.01, 3.0),
)
def test_whatever_the_estimate_the_installed_design_is_certified_on_it(
    freq_ratio, zeta, extra_delay_ms, rel_std, delay_std_ms
):
    from rdht.control import robust

    sup = _sup()
    est = _est(DESIGN.freq_hz * freq_ratio, zeta, max(0.0, DESIGN.delay_s + extra_delay_ms * 1e-3), 1.0, rel=rel_std)
    est = A.Estimate(**{**est.__dict__, "delay_s_std": delay_std_ms * 1e-3})
    for _ in range(2):  # twice: past the hysteresis
        d = sup.decide(est)
    index = robust.robust_index(
        A.estimate_error(est, sup.model, DT), sup.model, sup.installed_target_hz, 0.7071, DT
    ).index
    if "no target is certified" in d.reason:  # the documented last resort: the lowest target
        assert sup.installed_target_hz == sup.min_target_hz
    else:
        assert index * robust.SAFETY <= 1.0 + 1e-9, d


def test_a_design_change_inside_the_window_splits_stage_one():
    true = PlantModel(28.7, 0.09, 3.0e-3)
    mismatched = PlantModel(32.7, 0.089, 3.0e-3)  # rings against the true plant
    errs = {True: [], False: []}
    for seed in range(4):
        r, u, y = closed_loop(true, mismatched, 2000, seed, 0.02, 0.0, square_hz=1.3, switch=(1000, true))
        for split in (True, False):
            e = A.estimate_closed_loop(r, u, y, DT, mismatched, breaks=[1000] if split else ())
            errs[split].append([e.freq_hz / true.freq_hz - 1.0, (e.delay_s - true.delay_s) / DT])
    split, single = (np.abs(np.mean(errs[k], axis=0)) for k in (True, False))
    # one r -> u map for two loops biases the delay; one per side halves that bias, and stays
    # within the targets' tolerances (3 %, 0.25 sample) with a margin (the first half's loop
    # rings longer than the FIR, which leaves about 1 % in frequency)
    assert split[0] < 0.015 and split[1] < 0.1
    assert split[1] < 0.5 * single[1]


def test_a_small_move_needs_a_run_of_windows_that_share_no_data():
    # -3 %: beyond the 2.5 % hysteresis, within twice it; the design stays certified on it
    sup = A.Supervisor(DESIGN, 25.0, 0.7071, DT, confirm=5)
    est = _est(0.97 * DESIGN.freq_hz, DESIGN.zeta, DESIGN.delay_s, 1.0)
    assert [sup.decide(est).action for _ in range(4)] == ["keep"] * 4
    assert sup.decide(est).action == "update" and sup.updates == 1
    # a run broken by one estimate back on the installed model starts again
    sup = A.Supervisor(DESIGN, 25.0, 0.7071, DT, confirm=5)
    back = _est(DESIGN.freq_hz, DESIGN.zeta, DESIGN.delay_s, 1.0)
    actions = [sup.decide(e).action for e in (est, est, est, back, est, est, est, est)]
    assert actions == ["keep"] * 8 and sup.updates == 0


def test_a_large_move_is_confirmed_by_the_next_window():
    # -6 %: beyond twice the hysteresis; two in a row install whatever confirm says
    sup = A.Supervisor(DESIGN, 25.0, 0.7071, DT, confirm=5)
    est = _est(0.94 * DESIGN.freq_hz, DESIGN.zeta, DESIGN.delay_s, 1.0)
    assert [sup.decide(est).action for _ in range(2)] == ["keep", "update"]


def test_confirm_is_validated():
    with pytest.raises(InputError, match="confirm must be an integer >= 1, got 0"):
        A.Supervisor(DESIGN, 25.0, 0.7071, DT, confirm=0)


@pytest.mark.parametrize("th", [(31.0, 0.1, 3.3e-3), (28.0, 0.07, 4.0e-3), (33.0, 0.09, 2.9999e-3)])
def test_the_search_jacobian_gives_the_costs_gradient(th):
    # away from the optimum (Kaufman's form is not the residual's full Jacobian there) J'e is
    # still the gradient of the cost; the last point's steps cross a whole sample of delay
    r, u, y = closed_loop(TRUE, DESIGN, 1200, 3, 0.02, 0.0)
    x = A._instrumented_input(r, u, 120)
    pr = A._Projected(x, y[119:], DT, 12)
    th = np.array(th)
    e = pr.residual(th)
    grad = pr.jacobian(th).T @ e
    h = np.array([1e-5 * th[0], 1e-5 * th[1], 1e-4 * DT])
    fd = np.empty(3)
    for j in range(3):
        tp, tm = th.copy(), th.copy()
        tp[j] += h[j]
        tm[j] -= h[j]
        fd[j] = 0.25 * (np.sum(pr.residual(tp) ** 2) - np.sum(pr.residual(tm) ** 2)) / h[j]
    # central differences of a smooth cost (truncation ~(1e-5)^2) against the coefficients'
    # one-sided differences of 1e-6 (relative error ~1e-6): agree to 1e-4
    assert grad == pytest.approx(fd, rel=1e-4)


def test_the_standard_errors_jacobian_is_the_fitted_responses_derivative():
    r, u, y = closed_loop(TRUE, DESIGN, 1200, 4, 0.02, 0.0)
    x = A._instrumented_input(r, u, 120)
    pr = A._Projected(x, y[119:], DT, 12)
    th = np.array([30.2, 0.088, 3.55e-3])
    coef, _ = pr.solve(th)
    jac = pr.response_jacobian(th)
    h = np.array([1e-4 * th[0], 1e-4 * th[1], 1e-3 * DT])
    for j in range(3):
        tp, tm = th.copy(), th.copy()
        tp[j] += h[j]
        tm[j] -= h[j]
        fd = coef[0] * (pr.basis(tp)[:, 0] - pr.basis(tm)[:, 0]) / (2 * h[j])
        # the same central difference, of the coefficients instead of the filtered responses:
        # equal to second order in the step (~1e-8 relative)
        np.testing.assert_allclose(jac[:, j], fd, rtol=0, atol=1e-6 * np.max(np.abs(fd)))


def test_after_a_held_out_window_a_window_that_determines_nothing_does_not_delay_the_restart():
    def est(f):
        return A.Estimate(f, 0.09, 3e-3, 1.0, 0.01 * f, 0.005, 0.05e-3, 0.01, 0.01, 2000, DT)

    fu = A.Fusion(2.0, DT)
    for i in range(5):
        fu.add(2.0 + 0.5 * i, est(30.0))
    fu.add(4.5, est(27.0))  # held out: the change lies within the window ending at 4.5
    assert fu.held_out
    fu.undetermined(5.0)
    fu.add(5.5, est(27.0))  # confirms: the stretch restarts from the first window that saw it
    # windows beginning after 4.5 are clean and combine: the one ending at 6.5 with 7.0
    assert len(fu.add(6.5, est(27.0)) and fu) == 1
    assert len(fu.add(7.0, est(27.0)) and fu) == 2


@pytest.mark.parametrize("start", [DESIGN, PlantModel(36.0, 0.12, 2.4e-3)])
def test_without_noise_the_search_lands_on_the_plant(start):
    # the exact sampled plant in the loop, no noise: the FIR is exact (r -> u is a rational map
    # rung down within its taps to e^-5.5) and the search must find the plant itself from a
    # start 10-20 % off in frequency and a sample off in delay
    r, u, y = closed_loop(TRUE, DESIGN, 2000, 5, 0.0, 0.0)
    est = A.estimate_closed_loop(r, u, y, DT, start)
    assert est.informative
    # the FIR's truncation (e^-5.5 of the ring-down) is the only error left: well below the
    # estimator's 3 % / 0.25 sample targets, 0.1 % and 0.02 sample
    assert est.freq_hz == pytest.approx(TRUE.freq_hz, rel=1e-3)
    assert est.delay_s == pytest.approx(TRUE.delay_s, abs=0.02 * DT)
    assert est.gain == pytest.approx(TRUE.gain, rel=1e-3)
