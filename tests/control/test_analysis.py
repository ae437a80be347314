"""The discrete loop must deliver G_t of (8)."""

import math

import numpy as np
import pytest
from conftest import ZETA_T
from numpy.testing import assert_allclose

from rdht.control import analysis
from rdht.control.controller import TorqueController
from rdht.control.tuning import target_model, tune
from rdht.model.constants import (
    PAPER_THEORY_OVERSHOOT_PERCENT,
    PAPER_THEORY_PHASE_MARGIN_DEG,
)
from rdht.model.plant import PlantModel

N = 250
T = np.arange(N) * 1e-3


@pytest.fixture(scope="module")
def loops():
    p = PlantModel(32.02, 0.0831, 3.75e-3)  # Table I's 150 cm plant with 3.75 ms taken as its pure delay
    gt = target_model(p, 25.0, ZETA_T)
    t_fine = np.arange(0, 0.25, 1e-5)
    out = {
        "plant": p,
        "gt": gt,
        "gt_metrics": analysis.step_metrics(t_fine, gt.step_response(t_fine)),
        "ref": gt.step_response(T),
    }
    for name, ctl in {
        "exact": TorqueController.design(p, 25.0, ZETA_T),
        "tustin": TorqueController(tune(p, 25.0, ZETA_T), model=p, discretization="tustin"),
        "nosmith": TorqueController.design(p, 25.0, ZETA_T, smith=False),
    }.items():
        y = analysis.simulate_loop(ctl, p, np.ones(N)).output
        out[name] = (ctl, y, analysis.step_metrics(T, y), float(np.sqrt(np.mean((y - out["ref"]) ** 2))))
    return out


def test_target_theory_matches_the_paper(loops):
    assert loops["gt_metrics"].overshoot_percent == pytest.approx(PAPER_THEORY_OVERSHOOT_PERCENT, abs=0.05)
    m = analysis.delay_free_margins(tune(loops["plant"], 25.0, ZETA_T), loops["plant"])
    assert m.phase_margin_deg == pytest.approx(PAPER_THEORY_PHASE_MARGIN_DEG, abs=0.1)
    assert 15.0 < m.crossover_hz < 17.0
    assert math.isinf(m.gain_margin)


def test_smith_loop_delivers_the_target(loops):
    _, y, m, rms = loops["exact"]
    assert abs(m.overshoot_percent - 4.3) <= 1.0
    gts = loops["gt_metrics"].settling_time_s
    assert abs(m.settling_time_s - gts) <= 0.2 * gts
    assert rms < 0.003
    # the open- and closed-loop dead time is the plant's: nothing moves before tau
    assert np.all(np.abs(y[loops["plant"].delay_s > T]) < 1e-12)


def test_plain_tustin_misses_the_target(loops):
    _, _, m, rms = loops["tustin"]
    assert m.overshoot_percent > 5.3
    assert rms > 0.004
    assert rms > 10 * loops["exact"][3]


def test_without_predictor_the_same_pid_rings(loops):
    _, _, m, _ = loops["nosmith"]
    assert m.overshoot_percent > 15.0
    assert m.overshoot_percent > 3 * loops["exact"][2].overshoot_percent


def test_closed_loop_frequency_response_matches_target_and_simulation(loops):
    ctl = loops["exact"][0]
    p = loops["plant"]
    f = np.array([1.0, 5.0, 10.0, 20.0, 25.0, 32.0])
    g = analysis.closed_loop_response(ctl, p, f)
    assert_allclose(np.abs(g), np.abs(loops["gt"].frequency_response(f)), rtol=0.02)
    # and the analytic sampled response equals a simulated sine
    fs = 20.0
    k = np.arange(3000)
    res = analysis.simulate_loop(
        TorqueController.design(p, 25.0, ZETA_T, torque_limit=1e6), p, np.cos(2 * np.pi * fs * k * 1e-3)
    )
    expect = np.real(analysis.closed_loop_response(ctl, p, fs) * np.exp(2j * np.pi * fs * k * 1e-3))
    assert_allclose(res.output[-500:], expect[-500:], atol=1e-8)


@pytest.mark.parametrize("w_scale", [0.9, 1.1])
@pytest.mark.parametrize("dtau", [-0.5e-3, 0.5e-3])
def test_stable_under_model_mismatch(loops, w_scale, dtau):
    p = loops["plant"]
    ctl = loops["exact"][0]
    true = PlantModel(freq_hz=p.freq_hz * w_scale, zeta=p.zeta, delay_s=p.delay_s + dtau)
    assert analysis.is_stable(ctl, true)
    y = analysis.simulate_loop(ctl, true, np.ones(1500)).output
    assert abs(y[-1] - 1.0) < 1e-3


def test_delay_mismatch_margins_are_reported_and_true(loops):
    ctl = loops["exact"][0]
    p = loops["plant"]
    m = analysis.delay_mismatch_margins(ctl, search_s=40e-3)
    assert m.plus_s > 0.5e-3 and m.minus_s <= -0.5e-3
    # just beyond the upper margin the loop is unstable, just inside it is stable
    inside = PlantModel(freq_hz=p.freq_hz, zeta=p.zeta, delay_s=p.delay_s + m.plus_s - 0.2e-3)
    outside = PlantModel(freq_hz=p.freq_hz, zeta=p.zeta, delay_s=p.delay_s + m.plus_s + 0.2e-3)
    assert analysis.is_stable(ctl, inside) and not analysis.is_stable(ctl, outside)
    big = TorqueController.design(p, 25.0, ZETA_T, torque_limit=1e9)
    y = analysis.simulate_loop(big, outside, np.ones(20000)).output
    assert np.max(np.abs(y[-2000:] - 1.0)) > 1.0  # the eigenvalue test agrees with a simulation


def test_input_disturbance_rings_at_open_loop_damping(loops):
    """The design cancels the plant poles, so they stay in the disturbance response."""
    ctl = loops["exact"][0]
    p = loops["plant"]
    n = 600
    d = np.ones(n)
    res = analysis.simulate_loop(ctl, p, np.zeros(n), input_disturbance=d)
    freq, zeta = analysis.ringing(res.t_s[60:], res.output[60:], final=0.0)
    assert freq == pytest.approx(p.freq_hz * math.sqrt(1 - p.zeta**2), rel=0.03)
    assert zeta == pytest.approx(p.zeta, rel=0.15)
    poles = analysis.closed_loop_poles(ctl, p)
    for pz in np.exp(p.poles() * 1e-3):
        assert np.min(np.abs(poles - pz)) < 1e-5


def test_step_metrics_on_closed_form():
    t = np.linspace(0, 1, 100001)
    y = 1 - np.exp(-t / 0.1)
    m = analysis.step_metrics(t, y)
    assert m.overshoot_percent == 0.0
    assert m.rise_time_s == pytest.approx(0.1 * math.log(9), rel=1e-4)
    assert m.settling_time_s == pytest.approx(0.1 * math.log(50), rel=1e-3)


def test_disturbance_response_matches_simulation_and_rings(loops):
    ctl = TorqueController.design(loops["plant"], 25.0, ZETA_T, torque_limit=1e6)
    p = loops["plant"]
    fs = 30.0
    k = np.arange(4000)
    d = np.cos(2 * np.pi * fs * k * 1e-3)
    res = analysis.simulate_loop(ctl, p, np.zeros(k.size), input_disturbance=d)
    h = analysis.disturbance_response(ctl, p, fs)
    expect = np.real(h * np.exp(2j * np.pi * fs * k * 1e-3))
    assert_allclose(res.output[-500:], expect[-500:], atol=1e-6)
    # the uncancelled plant resonance: near 32 Hz the disturbance passes amplified
    assert abs(analysis.disturbance_response(ctl, p, p.freq_hz)) > 2.0


def test_sampled_delay_free_margins_approach_the_continuous_ones(loops):
    ctl = loops["exact"][0]
    cont = analysis.delay_free_margins(tune(loops["plant"], 25.0, ZETA_T), loops["plant"])
    samp = analysis.sampled_delay_free_margins(ctl)
    assert samp.phase_margin_deg == pytest.approx(cont.phase_margin_deg, abs=2.0)
    assert samp.crossover_hz == pytest.approx(cont.crossover_hz, rel=0.05)
    assert samp.gain_margin > 5.0  # sampling adds a phase crossover the continuous loop lacks


def test_exact_delay_free_margins_match_the_closed_form_of_the_target_loop(loops):
    # with (7) the delay-free loop is w_t^2 / (s (s + 2 xi_t w_t)): crossover
    # w_c = w_t sqrt(sqrt(1 + 4 xi^4) - 2 xi^2), phase margin atan(2 xi w_t / w_c)
    for xi in (0.3, ZETA_T, 1.2):
        m = analysis.delay_free_margins(tune(loops["plant"], 25.0, xi), loops["plant"])
        wc_over_wt = math.sqrt(math.sqrt(1 + 4 * xi**4) - 2 * xi**2)
        assert m.crossover_hz == pytest.approx(25.0 * wc_over_wt, rel=1e-9)  # roots of a quartic
        assert m.phase_margin_deg == pytest.approx(math.degrees(math.atan(2 * xi / wc_over_wt)), abs=1e-7)
        assert math.isinf(m.gain_margin)


def test_exact_margins_agree_with_the_grid_search():
    from rdht.control.tuning import KbPid

    p = PlantModel.from_table1(150)
    p0 = p.delay_free()
    for g in (KbPid(0.5, 300.0, 0.004, 0.002), KbPid(2.0, 50.0, 0.001, 0.0005)):
        exact = analysis.delay_free_margins(g, p)
        grid = analysis._margins(lambda f, g=g: g.frequency_response(f) * p0.frequency_response(f), 0.01, 1e4)
        # the grid search interpolates the phase between 4000 log-spaced points: ~1e-4 relative
        assert exact.crossover_hz == pytest.approx(grid.crossover_hz, rel=1e-9)
        assert exact.phase_margin_deg == pytest.approx(grid.phase_margin_deg, abs=1e-2)
        if math.isfinite(grid.gain_margin):
            assert exact.gain_margin == pytest.approx(grid.gain_margin, rel=1e-3)
            assert exact.phase_crossover_hz == pytest.approx(grid.phase_crossover_hz, rel=1e-3)
        else:
            assert math.isinf(exact.gain_margin)


def test_simulate_loop_starts_from_rest_whatever_the_controller_went_through(loops):
    p = loops["plant"]
    fresh = TorqueController.design(p, 25.0, ZETA_T)
    used = TorqueController.design(p, 25.0, ZETA_T)
    for k in range(300):  # leave integral, filter, predictor models and delay line non-zero
        used.step(2.0, 0.5 * math.sin(0.1 * k))
    used.step(float("nan"), 0.0)  # and a fault on the last sample
    before = used.state.copy()
    r = np.ones(N)
    ref = analysis.simulate_loop(fresh, p, r).output
    assert np.array_equal(analysis.simulate_loop(used, p, r).output, ref)
    assert np.array_equal(used.state, before)  # the controller itself is untouched
    # the explicit alternative continues from the present state, and differs
    cont = analysis.simulate_loop(used, p, r, controller_state="current").output
    assert np.max(np.abs(cont - ref)) > 0.1
    # "current" on a controller at rest is "rest"
    assert np.array_equal(analysis.simulate_loop(fresh, p, r, controller_state="current").output, ref)


def test_simulate_loop_rejects_an_unknown_controller_state(loops):
    with pytest.raises(ValueError, match="controller_state must be 'rest' or 'current'"):
        analysis.simulate_loop(loops["exact"][0], loops["plant"], np.ones(3), controller_state="warm")


def test_schur_cohn_test_agrees_with_the_roots():
    rng = np.random.default_rng(7)
    polys = rng.normal(size=(400, 7)) * np.array([1, 1, 1, 0.8, 0.6, 0.4, 0.2])
    polys[:, 0] = 1.0
    by_roots = np.array([np.max(np.abs(np.roots(c))) < 1.0 for c in polys])
    assert by_roots.any() and not by_roots.all()  # both kinds are in the sample
    assert np.array_equal(analysis.schur_stable(polys), by_roots)
    # roots on the circle are not stable; trailing zeros (roots at 0) change nothing
    assert not analysis.schur_stable([1.0, 0.0, -1.0])[0]
    assert analysis.schur_stable([1.0, -0.5, 0.0, 0.0])[0]


def test_delay_margins_agree_with_a_bisection_on_the_poles(loops):
    # the vectorized Schur-Cohn scan against the eigenvalue test it replaced
    ctl = loops["exact"][0]
    p = loops["plant"]
    m = analysis.delay_mismatch_margins(ctl, search_s=20e-3, resolution_s=1e-7)

    def unstable(dtau):
        return (
            np.max(
                np.abs(
                    analysis.closed_loop_poles(
                        ctl, PlantModel(freq_hz=p.freq_hz, zeta=p.zeta, delay_s=p.delay_s + dtau)
                    )
                )
            )
            >= 1.0
        )

    assert not unstable(m.plus_s) and unstable(m.plus_s + 2e-7)
    assert m.minus_s == pytest.approx(-p.delay_s)  # stable down to no delay at all (searched to 0)


def test_robustness_report_of_tune(loops):
    ctl = loops["exact"][0]
    p = loops["plant"]
    rep = analysis.robustness(ctl)
    # searched by default to max(20 ms, 4 tau, 4 / f_t) beyond the model's delay
    assert rep.delay == analysis.delay_mismatch_margins(
        ctl, search_s=analysis.default_delay_search_s(p, ctl._target[0])
    )
    assert rep.delay.search_s == max(20e-3, 4 * p.delay_s, 4.0 / ctl._target[0])
    assert rep.freq_errors == (-0.1, 0.1) and rep.stable_with_freq_error == (True, True)
    # a large frequency error the same check finds unstable: the plant's own poles
    # are no longer cancelled and the predictor fights the true plant
    far = analysis.robustness(ctl, freq_errors=(-0.6, 0.1, 3.0))
    expect = tuple(
        bool(
            np.max(
                np.abs(
                    analysis.closed_loop_poles(
                        ctl, PlantModel(freq_hz=p.freq_hz * (1 + e), zeta=p.zeta, delay_s=p.delay_s)
                    )
                )
            )
            < 1.0
        )
        for e in (-0.6, 0.1, 3.0)
    )
    assert far.stable_with_freq_error == expect == (False, True, False)  # by the roots
    with pytest.raises(ValueError, match="freq_errors must be finite and > -1"):
        analysis.robustness(ctl, freq_errors=(-1.0,))
    with pytest.raises(ValueError, match="robustness needs the plant model"):
        analysis.robustness(TorqueController(ctl.pid, smith=False))


def test_sine_fit_recovers_a_known_sine():
    t = np.arange(5000) * 1e-3
    y = 0.3 + 2.0 * np.sin(2 * np.pi * 7.0 * t + 0.4)
    amp, phase, offset = analysis.sine_fit(t, y, 7.0)
    # exact data: least squares returns it to rounding
    assert (amp, phase, offset) == pytest.approx((2.0, 0.4, 0.3), abs=1e-12)


# ---------------------------------------------------------------------------------------------
# filtered Smith predictor: every function that builds the sampled loop includes F(z)
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def filtered(loops):
    """filtered_smith (and the paper's smith for contrast) on the 150 cm plant, unsaturated."""
    p = loops["plant"]
    ctl = TorqueController.design(p, 25.0, ZETA_T, structure="filtered_smith", torque_limit=1e9)
    smith = TorqueController.design(p, 25.0, ZETA_T, torque_limit=1e9)
    return {
        "plant": p,
        "ctl": ctl,
        "smith": smith,
        "nosmith": TorqueController.design(p, 25.0, ZETA_T, structure="filtered_smith", smith=False, torque_limit=1e9),
        "margins": analysis.delay_mismatch_margins(ctl, search_s=20e-3),
    }


def _true_plant(f, case):
    p = f["plant"]
    delay = {
        "delay+": p.delay_s + 0.5e-3,
        "delay-": p.delay_s - 0.5e-3,
        # 1 ms from the edge: the pole that crosses there (the plant's mode) moves by ~5e-4 in
        # |z| per ms, so the loop decays (or grows) by > 1e3 within the 20 s simulated
        "inside": p.delay_s + f["margins"].plus_s - 1e-3,
        "outside": p.delay_s + f["margins"].plus_s + 1e-3,
    }.get(case, p.delay_s)
    scale = {"freq-10%": 0.9, "freq+10%": 1.1}.get(case, 1.0)
    return PlantModel(freq_hz=p.freq_hz * scale, zeta=p.zeta, delay_s=delay, gain=p.gain)


def _dominant_radius(dy, lo, hi, order=2):
    """|pole| of the linear predictor dy[k] = a1 dy[k-1] + ... + a_n dy[k-n] (n = ``order``)
    fitted (least squares) on dy[lo:hi]: the magnitude of the one pair (or real pole) that
    dominates there; ``order`` 4 when that pair is double (k rho^k terms: two pairs that a
    second-order predictor cannot represent)."""
    m = np.column_stack([dy[lo + order - j : hi - j] for j in range(1, order + 1)])
    coef, *_ = np.linalg.lstsq(m, dy[lo + order : hi], rcond=None)
    return float(np.max(np.abs(np.roots([1.0, *(-coef)]))))


def _largest_multiplicity(poles, rho, tol=1e-3):
    """How many pole pairs (or real poles) lie within ``tol`` of the largest radius ``rho``."""
    near = poles[np.abs(np.abs(poles) - rho) < tol]
    return max(1, int(np.sum(near.imag >= 0)))


@pytest.mark.parametrize("case", ["exact", "delay+", "delay-", "freq-10%", "freq+10%", "inside", "outside", "nosmith"])
def test_filtered_smith_poles_and_stability_agree_with_a_long_simulation(filtered, case):
    """is_stable and closed_loop_poles describe the loop simulate_loop runs (the compiled
    kernel, F included): it decays or grows, and where the largest pole is excited (near the
    delay margin, beyond it, without predictor) at that pole's rate."""
    ctl = filtered["nosmith" if case == "nosmith" else "ctl"]
    true = _true_plant(filtered, case)
    rho = float(np.max(np.abs(analysis.closed_loop_poles(ctl, true))))
    stable = analysis.is_stable(ctl, true)
    assert stable == (rho < 1.0)
    n = 20000
    d = np.where(np.arange(n) >= 300, 1.0, 0.0)
    y = analysis.simulate_loop(ctl, true, np.ones(n), input_disturbance=d).output
    dy = np.diff(y)  # the steps removed: what is left are the loop's modes
    # below 1e6 Nm (the kernel's in_max of 1e9 would fault) and above 1e-9 of the peak (rounding)
    big = np.nonzero(np.abs(y[1:]) >= 1e6)[0]
    hi = int(big[0]) if big.size else int(np.nonzero(np.abs(dy) > 1e-9 * np.max(np.abs(dy[:2000])))[0][-1])
    if stable:
        assert np.max(np.abs(dy[-1000:])) < 1e-3 * np.max(np.abs(dy[300:1300]))  # decays ...
        # ... never slower than the largest pole (the predictor model's own pair A, cancelled by
        # the PID's zeros, is a pole of the loop that no input excites: on the exact and near
        # models the response decays faster than rho)
        poles = analysis.closed_loop_poles(ctl, true)
        order = 2 * _largest_multiplicity(poles, rho)
        assert _dominant_radius(dy, hi - 300, hi, order) <= rho + 1e-6
    else:
        assert hi < n - 2 or np.abs(dy[-1]) > 1e3 * np.abs(dy[1000])  # grows
    if case in ("inside", "outside", "nosmith"):
        # the largest pole dominates the last 300 live samples by (rho2 / rho)^k < 1e-6 of the
        # others: the fitted pair is rho to that relative size
        assert _dominant_radius(dy, hi - 300, hi) == pytest.approx(rho, abs=1e-6)
    if case == "outside":
        assert not stable


def _old_characteristic(ctl, true):
    """The loop as if F = 1 (what the analysis answered before it read config.error_filter)."""
    from rdht.control import structures

    lp = structures.loop_polynomials(ctl.pid, structures.Biquad(), ctl.config.predictor())
    return lp.characteristic(*structures.plant_q(true, ctl.dt))


@pytest.mark.parametrize("case", ["delay+", "freq-10%", "freq+10%", "outside", "nosmith"])
def test_filtered_smith_characteristic_annihilates_the_simulation(filtered, case):
    """After the last step, char(q) applied to the simulated dy is zero: every mode of the
    compiled loop is a closed_loop_pole. The F = 1 characteristic leaves a large residual."""
    ctl = filtered["nosmith" if case == "nosmith" else "ctl"]
    true = _true_plant(filtered, case)
    n = 700  # < 1e9 Nm (the kernel's in_max) even without predictor (rho = 1.023): no fault
    d = np.where(np.arange(n) >= 300, 1.0, 0.0)
    y = analysis.simulate_loop(ctl, true, np.ones(n), input_disturbance=d).output
    dy = np.diff(y)

    def residual(char):
        """max |char(q) dy| over samples 400-650, after the steps' numerators (degree < 30
        here) have passed, per unit of sum |c_i| max |dy| there (the size of what cancels)."""
        k = slice(400, 650)
        return float(np.max(np.abs(np.convolve(dy, char)[k])) / (np.sum(np.abs(char)) * np.max(np.abs(dy[k]))))

    # rounding: y ~ 1 carries ~1e-16 absolute, dy there is >= 1e-4: <= ~1e-12 relative
    new, old = residual(analysis._characteristic_q(ctl, true)), residual(_old_characteristic(ctl, true))
    assert new < 1e-10
    assert old > 1e3 * new and old > 1e-8


@pytest.mark.parametrize("case", ["exact", "delay+", "delay-", "freq-10%", "freq+10%"])
def test_filtered_smith_frequency_responses_match_a_simulated_multisine(filtered, case):
    """closed_loop_response and disturbance_response against the FFT of the simulated loop's
    periodic steady state (a multisine on 1 Hz bins, one 1000-sample period analysed)."""
    ctl = filtered["ctl"]
    true = _true_plant(filtered, case)
    rho = float(np.max(np.abs(analysis.closed_loop_poles(ctl, true))))
    per, periods = 1000, 4
    bins = np.array([1, 3, 7, 12, 20, 25, 31, 32, 40, 61, 100, 200, 350, 499])
    rng = np.random.default_rng(11)
    k = np.arange(per * periods)
    x = np.sum(np.cos(2 * np.pi * bins[:, None] * k / per + rng.uniform(0, 2 * np.pi, bins.size)[:, None]), 0)
    zero = np.zeros(k.size)
    # what is left of the start-up transient after 3 periods is < rho^3000 of it (< 1e-21 here);
    # rounding in the kernel ~1e-15: 1e-9 on responses of order 1-5 is the comparison's margin
    assert rho ** (per * (periods - 1)) < 1e-15
    for fn, r, d in ((analysis.closed_loop_response, x, zero), (analysis.disturbance_response, zero, x)):
        y = analysis.simulate_loop(ctl, true, r, input_disturbance=d).output
        h_sim = np.fft.rfft(y[-per:])[bins] / np.fft.rfft(x[-per:])[bins]
        h = fn(ctl, true, bins.astype(float))
        assert_allclose(h, h_sim, rtol=0, atol=1e-9)
    # ... and the F = 1 answer differs from the simulation (except the setpoint path on the
    # exact model, where F never acts)
    from rdht.control import structures

    z = np.exp(2j * np.pi * bins / per)
    pz = true.discretize(ctl.dt).transfer(z)
    ys_old, yd_old = structures.loop_responses(ctl.pid, structures.Biquad(), ctl.config.predictor(), pz, z)
    assert np.max(np.abs(yd_old - h_sim)) > 0.05
    if case == "exact":
        assert_allclose(analysis.closed_loop_response(ctl, true, bins.astype(float)), ys_old, atol=1e-12)


def test_filtered_smith_delay_margins_match_the_structures_search(filtered):
    from rdht.control import structures

    ctl, p = filtered["ctl"], filtered["plant"]
    rob = structures.robustness(ctl.pid, ctl.config.error_filter, p, search_s=20e-3, resolution_s=1e-6)
    dm = analysis.delay_mismatch_margins(ctl, search_s=20e-3, resolution_s=1e-6)
    # two searches on the same 0.1 ms grid from the model's delay, each refined to 1e-6 from
    # the stable side of the same edge
    assert p.delay_s + dm.plus_s == pytest.approx(rob.delay_max_s, abs=2e-6)
    assert p.delay_s + dm.minus_s == pytest.approx(rob.delay_min_s, abs=2e-6)
    rep = analysis.robustness(ctl, search_s=20e-3)
    assert rep.delay == dm
    assert rep.stable_with_freq_error == (rob.stable_freq_minus_10, rob.stable_freq_plus_10) == (True, True)
    # the filtered loop survives no less delay than the paper's ("no worse"; 14.60 vs
    # 14.43 ms beyond the model on this plant), and its margin is a number of its own
    smith_plus = analysis.delay_mismatch_margins(filtered["smith"], search_s=20e-3).plus_s
    assert dm.plus_s >= smith_plus and abs(dm.plus_s - smith_plus) > 1e-4


def test_identity_filter_gives_the_smith_loop_bit_for_bit(filtered):
    """F = 1 multiplies by [1, 0, 0]: the loop polynomials and responses are those of the
    paper's loop formed without a filter, to the last bit."""
    from numpy.polynomial import polynomial as P

    from rdht.control import structures

    ctl = filtered["smith"]
    true = PlantModel(30.0, 0.1, 4.6e-3)
    nc, dc = structures.pid_polynomials(ctl.pid)
    d0, n0, nm = structures.model_polynomials(ctl.config.predictor())
    npl, dpl = structures.plant_q(true, ctl.dt)
    ref = np.trim_zeros(
        P.polyadd(
            P.polymul(P.polymul(dc, d0), dpl),
            P.polymul(nc, P.polysub(P.polymul(npl, d0), P.polymul(P.polysub(nm, n0), dpl))),
        ),
        "b",
    )
    assert np.array_equal(analysis._characteristic_q(ctl, true), ref)
    f = np.array([1.0, 25.0, 32.0])
    z = np.exp(2j * np.pi * f * ctl.dt)
    c, pz = ctl.pid.transfer(z), true.discretize(ctl.dt).transfer(z)
    dm = ctl.config.predictor()
    extra = dm.transfer(z, delayed=False) - dm.transfer(z, delayed=True)
    assert np.array_equal(analysis.closed_loop_response(ctl, true, f), pz * c / (1.0 + c * (pz + extra)))
    assert np.array_equal(
        analysis.disturbance_response(ctl, true, f), pz * (1.0 + c * extra) / (1.0 + c * (pz + extra))
    )


def test_a_controllers_kept_loop_is_the_fresh_one_and_a_retune_forms_it_again():
    """ControllerConfig.loop (formed once per configuration) holds, bit for bit, the polynomials
    loop_polynomials forms afresh, and the same verdicts; a retune replaces the configuration,
    so its loop is formed again from the new gains."""
    from rdht.control.loop import loop_polynomials

    plant = PlantModel(32.0, 0.08, 3.25e-3)
    ctl = TorqueController.design(plant, 25.0, 0.7, structure="filtered_smith", design_only=True)
    cfg = ctl.config
    kept = analysis._loop(ctl)
    assert kept is analysis._loop(ctl) is cfg.loop
    fresh = loop_polynomials(cfg.pid, cfg.error_filter, cfg.predictor())
    for name in ("cn", "cd", "a", "n0", "nd", "fn", "fd"):
        assert getattr(kept, name).tobytes() == getattr(fresh, name).tobytes()
    for true in (plant, PlantModel(32.0 * 0.9, 0.08, 3.25e-3), PlantModel(32.0, 0.08, 30e-3)):
        assert kept.is_stable(*analysis._plant_q(true.discretize(ctl.dt))) == fresh.is_stable(
            *analysis._plant_q(true.discretize(ctl.dt))
        )
    ctl.retune(10.0, 0.7)
    assert analysis._loop(ctl) is not kept
    assert analysis._loop(ctl).cn.tobytes() == loop_polynomials(ctl.pid, cfg.error_filter, cfg.predictor()).cn.tobytes()
    assert analysis._loop(ctl).cn.tobytes() != kept.cn.tobytes()


def test_a_configuration_with_its_loop_formed_pickles_and_deep_copies_as_before():
    """The kept loop (its memo holds a lock) is not part of a configuration's state: once a
    stability test has formed it, the configuration still pickles and deep-copies, to an equal
    configuration that forms its own loop again."""
    import copy
    import pickle

    plant = PlantModel(32.0, 0.08, 3.25e-3)
    ctl = TorqueController.design(plant, 25.0, 0.7, design_only=True)
    assert analysis.is_stable(ctl, plant)
    assert "loop" in ctl.config.__dict__
    for other in (pickle.loads(pickle.dumps(ctl.config)), copy.deepcopy(ctl.config)):
        assert other == ctl.config and "loop" not in other.__dict__
        assert other.loop.cn.tobytes() == ctl.config.loop.cn.tobytes()
    assert copy.deepcopy(ctl).config == ctl.config
