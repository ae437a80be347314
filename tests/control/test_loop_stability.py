"""The loop's stability test against the eigenvalues of a state-space realization of the sampled
loop (the controller's linear_state_space, the ZOH plant and its delay line), over the input
range a user reaches: short sample periods, nearly undamped and overdamped plants, long delays."""

import math

import numpy as np
import pytest

from rdht.cli import main
from rdht.control import analysis, structures
from rdht.control.controller import TorqueController
from rdht.model.plant import PlantModel


def closed_loop_eigenvalues(ctl: TorqueController, true: PlantModel) -> np.ndarray:
    """Eigenvalues of the loop (setpoint 0) as one state-space system: the controller's states,
    the plant's two and the commands older than the controller's own delay line. Independent of
    the polynomial algebra under test: only matrices from the kernel's coefficients and the
    plant's sampling.

    The plant reads its input u[k - j] from the controller's delay line (its last d + 1 states
    hold u[k - 1] .. u[k - d - 1]) and from the extra states h_j = u[k - j], j > d + 1. A second
    copy of the same line for the plant would add only a nilpotent block (the two copies'
    difference is shifted out in d + 1 samples), which changes no eigenvalue but the 0s; left
    in, it doubles the matrix, and LAPACK can return that defective block as a ring of radius up
    to eps**(1/d), which nears 1 at long delay lines (see the next test)."""
    a, b, c, d = ctl.linear_state_space()
    dp = true.discretize(ctl.dt)
    nd = dp.delay_samples
    n = a.shape[0]
    line = ctl.coefficients["d"] + 1  # the controller's delay line: its last `line` states
    first = n - line
    # the documented layout: u[k - 1] is loaded with the command u = C x + D (r, y), and each
    # older entry with the one before it (the realisation is only valid if it is so)
    np.testing.assert_array_equal(a[first], c[0])
    np.testing.assert_array_equal(b[first], d[0])
    np.testing.assert_array_equal(a[first + 1 :], np.eye(n)[first : n - 1])
    np.testing.assert_array_equal(b[first + 1 :], 0.0)
    h = max(line, nd + 1)
    m = n + 2 + h - line
    ip = slice(n, n + 2)
    y = np.zeros(m)
    y[ip] = dp.c
    u = np.zeros(m)
    u[:n] = c[0]
    u += d[0, 1] * y  # u[k] = C x + D_y y[k]
    eye = np.eye(m)

    def past(j):  # u[k - j] as a row of the state
        if j == 0:
            return u
        return eye[first + j - 1] if j <= line else eye[n + 2 + j - line - 1]

    big = np.zeros((m, m))
    big[:n, :n] = a
    big[:n] += np.outer(b[:, 1], y)
    big[ip, ip] = dp.phi
    big[ip] += np.outer(dp.gamma_a, past(nd + 1)) + np.outer(dp.gamma_b, past(nd))
    for j in range(line + 1, h + 1):
        big[n + 2 + j - line - 1] = past(j - 1)
    return np.linalg.eigvals(big)


def _with_its_own_delay_line(ctl: TorqueController, true: PlantModel) -> np.ndarray:
    """The same loop with a second delay line for the plant, h_j = u[k - j], j = 1..d+1: the
    plainest realisation, too large for the short sample periods."""
    a, b, c, d = ctl.linear_state_space()
    dp = true.discretize(ctl.dt)
    nd = dp.delay_samples
    n = a.shape[0]
    m = n + 2 + nd + 1
    ip, ih = slice(n, n + 2), n + 2
    y = np.zeros(m)
    y[ip] = dp.c
    u = np.zeros(m)
    u[:n] = c[0]
    u += d[0, 1] * y
    big = np.zeros((m, m))
    big[:n, :n] = a
    big[:n] += np.outer(b[:, 1], y)
    rows = [u, *np.eye(m)[ih : ih + nd + 1]]  # u[k - j] for j = 0..nd+1
    big[ip, ip] = dp.phi
    big[ip] += np.outer(dp.gamma_a, rows[nd + 1]) + np.outer(dp.gamma_b, rows[nd])
    big[ih] = u
    for j in range(2, nd + 2):
        big[ih + j - 1, ih + j - 2] = 1.0
    return np.linalg.eigvals(big)


@pytest.mark.parametrize("structure", ["smith", "filtered_smith"])
def test_the_shared_delay_line_changes_only_the_zero_eigenvalues(structure):
    """closed_loop_eigenvalues against the plainest realisation, at sample periods where it is
    small: the same spectral radius (to 1e-8, at 1 and 0.1 ms), and at 1 ms the same eigenvalues
    away from 0 (the plainest one's nilpotent block comes out as a ring whose radius grows with
    the delay line: small at d = 3, below the 0.3 under which the two are not compared). The
    eigenvalues to 1e-5: the plant pair is a triple root of the loop with the exact model (the
    plant, the predictor's model and the PID's cancelling zeros), which rounding splits by
    ~eps**(1/3) in either realisation."""
    for dt in (1e-3, 1e-4):
        plant = PlantModel(32.0, 0.08, 3.75e-3 - dt / 2)
        ctl = TorqueController.design(plant, 25.0, 0.7, dt=dt, structure=structure, design_only=True)
        for true in (plant, PlantModel(28.0, 0.12, plant.delay_s), PlantModel(32.0, 0.08, plant.delay_s + 5e-3)):
            got, ref = closed_loop_eigenvalues(ctl, true), _with_its_own_delay_line(ctl, true)
            assert got.size < ref.size
            assert abs(np.max(np.abs(got)) - np.max(np.abs(ref))) < 1e-8
            if dt == 1e-3:
                big_got = np.sort_complex(got[np.abs(got) > 0.3])
                big_ref = np.sort_complex(ref[np.abs(ref) > 0.3])
                np.testing.assert_allclose(big_got, big_ref, atol=1e-5)


def _radius(ctl, true):
    return float(np.max(np.abs(closed_loop_eigenvalues(ctl, true))))


@pytest.mark.parametrize("dt_ms", [1.0, 0.25, 0.1, 0.05, 0.01])
@pytest.mark.parametrize("structure", ["smith", "filtered_smith"])
def test_is_stable_agrees_with_the_eigenvalues_at_short_sample_periods(dt_ms, structure):
    """The reproducers: at 0.25-0.01 ms the product polynomial put a stable loop's roots outside
    the circle ("not stable even with the exact model"). Every verdict here is the eigenvalues'
    whenever their radius is clear of 1 by more than their own rounding (1e-9: the matrices'
    entries are O(1) and the eigenvalues near 1 are simple or the model's cancelled pair)."""
    dt = dt_ms * 1e-3
    plant = PlantModel(32.0, 0.08, 3.75e-3 - dt / 2)
    ctl = TorqueController.design(plant, 25.0, 0.7, dt=dt, structure=structure, design_only=True)
    # at 0.01 ms the realisation has 750+ states (the predictor's and the plant's delay lines):
    # the reproducer itself (the exact model) and the +/-10 % plants, whose eigenvalues take
    # seconds each; the larger errors and the delay errors (up to 2300 states, half a minute
    # each) are checked at the longer sample periods
    short = dt_ms < 0.05
    cases = (
        [plant]
        + [PlantModel(32.0 * (1 + e), 0.08, plant.delay_s) for e in ((-0.1, 0.1) if short else (-0.1, 0.1, -0.3, 0.5))]
        + [
            PlantModel(32.0, 0.08, plant.delay_s + x)
            for x in (5e-3, 12e-3, 30e-3)
            if (plant.delay_s + x) / dt < 2000 and not short
        ]
    )
    verdicts = []
    for true in cases:
        rho = _radius(ctl, true)
        if abs(rho - 1.0) > 1e-9:
            assert analysis.is_stable(ctl, true) == (rho < 1.0), (true, rho)
            verdicts.append(rho < 1.0)
    assert analysis.is_stable(ctl, plant)
    assert True in verdicts
    assert False in verdicts or dt_ms < 0.05  # with the 30 ms delay error (dt >= 0.05 ms) both kinds


@pytest.mark.parametrize("zeta", [1e-6, 1e-3, 2.0, 1e6])
def test_is_stable_agrees_with_the_eigenvalues_for_extreme_plant_damping(zeta):
    plant = PlantModel(32.0, zeta, 3.25e-3)
    ctl = TorqueController.design(plant, 25.0, 0.7, dt=1e-3, design_only=True)
    assert analysis.is_stable(ctl, plant)
    for true in (
        PlantModel(32.0 * 0.9, zeta, 3.25e-3),
        PlantModel(32.0 * 1.1, zeta, 3.25e-3),
        PlantModel(32.0, zeta, 3.25e-3 + 15e-3),
        PlantModel(32.0, zeta * 3, 3.25e-3 + 5e-3),
    ):
        rho = _radius(ctl, true)
        if abs(rho - 1.0) > 1e-9:
            assert analysis.is_stable(ctl, true) == (rho < 1.0), (true, rho)


@pytest.mark.parametrize("tau_s", [0.1, 0.3])
def test_delay_margins_of_a_long_delay_agree_with_the_eigenvalues(tau_s):
    """The delay scan's edge with a long model delay (the margin shrinks towards the small-gain
    bound as the delay's phase sweeps faster): stable at the edge, unstable 1 ms beyond it."""
    plant = PlantModel(32.0, 0.08, tau_s)
    ctl = TorqueController.design(plant, 25.0, 0.7, dt=1e-3, design_only=True)
    m = analysis.delay_mismatch_margins(ctl, search_s=40e-3, resolution_s=1e-5)
    assert 0 < m.plus_s < 40e-3
    assert _radius(ctl, PlantModel(32.0, 0.08, tau_s + m.plus_s)) < 1.0
    assert _radius(ctl, PlantModel(32.0, 0.08, tau_s + m.plus_s + 1e-3)) > 1.0


def test_the_delay_search_reaches_the_real_edge():
    """A plant whose loops survive more than the former 25 ms cap (20 Hz, zeta 0.15, 5 ms;
    target 10 Hz): both edges found, each stable at it and unstable just beyond (eigenvalues)."""
    plant = PlantModel(20.0, 0.15, 4.5e-3)
    for structure in ("smith", "filtered_smith"):
        ctl = TorqueController.design(plant, 10.0, 0.7, dt=1e-3, structure=structure, design_only=True)
        filt = ctl.config.error_filter
        rob = structures.robustness(ctl.pid, filt, plant, target_freq_hz=10.0)
        assert not rob.delay_max_searched and rob.delay_max_s > 25e-3
        assert _radius(ctl, PlantModel(20.0, 0.15, rob.delay_max_s)) < 1.0
        assert _radius(ctl, PlantModel(20.0, 0.15, rob.delay_max_s + 2e-5)) > 1.0


def test_disturbance_step_agrees_with_the_kernel_simulation():
    """disturbance_step (factors on the circle, one FFT) against the compiled kernel's loop."""
    plant = PlantModel(32.0, 0.08, 3.25e-3)
    for structure in ("smith", "filtered_smith"):
        for dt in (1e-3, 1e-4):
            ctl = TorqueController.design(plant, 25.0, 0.7, dt=dt, structure=structure, torque_limit=1e9)
            n = round(0.4 / dt)
            y, exact = structures.disturbance_step(ctl.pid, ctl.config.error_filter, plant.discretize(dt), n)
            ref = analysis.simulate_loop(ctl, plant, np.zeros(n), input_disturbance=np.ones(n)).output
            assert exact
            # the kernel and the FFT differ by rounding (1e-9 of a response of order 1)
            np.testing.assert_allclose(y, ref, atol=1e-8)


def test_disturbance_step_in_place_is_the_plain_formula_bit_for_bit():
    """disturbance_step forms q and H = Nd / A (1 - F k Nd / Tc) in place (its grid reaches 2^22
    points): bit for bit the response of the same operations written as one expression."""
    from numpy.polynomial import polynomial as P

    from rdht.control import loop as L
    from rdht.control.filters import horner

    for zeta, structure in ((0.08, "smith"), (0.08, "filtered_smith"), (0.02, "filtered_smith")):
        plant = PlantModel(32.0, zeta, 3.25e-3)
        ctl = TorqueController.design(plant, 25.0, 0.7, structure=structure, design_only=True)
        dp, n = plant.discretize(ctl.dt), 700
        y, _ = structures.disturbance_step(ctl.pid, ctl.config.error_filter, dp, n)
        lp = L.loop_polynomials(ctl.pid, ctl.config.error_filter, dp)
        k = lp.cancelling_gain()
        tc = P.polyadd(lp.cd, k * lp.n0)
        # the size disturbance_step picks: the smallest power of two >= 2 n whose alias is small
        size = 1 << max((2 * n - 1).bit_length(), 4)
        rho = max(float(np.max(np.abs(np.roots(c)))) for c in [lp.a, tc] + [d for _, d in lp.f_sections] if c.size > 1)
        while size < 1 << 22 and 2.0 * math.log(size) + size * math.log(rho) > math.log(1e-12):
            size *= 2
        q = np.exp(-2j * math.pi * np.arange(size // 2 + 1) / size)
        nd = np.trim_zeros(lp.nd, "b")
        shift = int(np.argmax(nd != 0.0))
        nd_q = q**shift * horner(q, nd[shift:])
        f = np.ones_like(q)
        for num, den in lp.f_sections:
            f = f * horner(q, num) / horner(q, den)
        h = nd_q / horner(q, lp.a) * (1.0 - f * k * nd_q / horner(q, tc))
        assert y.tobytes() == np.cumsum(np.fft.irfft(h, size)[:n]).tobytes()


@pytest.mark.parametrize(
    "extra",
    [
        ["--dt-ms", "0.25"],
        ["--dt-ms", "0.1"],
        ["--dt-ms", "0.05"],
        ["--dt-ms", "0.01"],
        ["--zeta", "1e-6"],
        ["--zeta", "1e6"],
    ],
)
def test_tune_reproducers_run_without_a_traceback(extra, capsys):
    argv = ["tune", "--freq-hz", "32", "--delay-ms", "3.75", "--target-freq-hz", "25", "--target-zeta", "0.7"]
    if "--zeta" not in extra:
        argv += ["--zeta", "0.08"]
    assert main([*argv, *extra]) == 0
    out = capsys.readouterr().out
    assert "smith" in out and "true delay survived" in out


@pytest.mark.parametrize(
    "extra,match",
    [
        (["--target-freq-hz", "1e-9", "--target-zeta", "0.7"], "below 1e-6 cycles per sample"),
        (["--target-freq-hz", "25", "--target-zeta", "1e-4"], "target_zeta must lie in"),
    ],
)
def test_tune_refuses_what_it_cannot_design_in_one_sentence(extra, match, capsys):
    argv = ["tune", "--freq-hz", "32", "--zeta", "0.08", "--delay-ms", "3.75", *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert match in err and "Traceback" not in err and err.count("\n") == 1


def test_nominal_stability_is_exact_on_the_factors():
    """With the model as the true plant the test is on A, Tc and F's sections alone: no
    rounding of their product can make the designed loop unstable, even at 1 us steps."""
    plant = PlantModel(32.0, 0.08, 3.75e-3)
    for dt in (1e-6, 1e-5):
        ctl = TorqueController.design(plant, 25.0, 0.7, dt=dt, structure="filtered_smith", design_only=True)
        known, rest = analysis._loop(ctl).factors(*structures.plant_q(plant, dt))
        assert rest.tolist() == [1.0] and len(known) == 4
        assert analysis.is_stable(ctl, plant)
        assert math.isclose(
            float(np.max(np.abs(analysis.closed_loop_poles(ctl, plant)))),
            math.exp(-0.08 * 2 * math.pi * 32 * dt),
            rel_tol=1e-9,
        )


def test_the_factors_roots_and_verdicts_in_one_pass_are_numpys_one_by_one():
    """The stability test's one-pass helpers give, bit for bit, what numpy gives polynomial by
    polynomial: roots_each is np.roots (values and dtype, leading and trailing zeros, double and
    complex roots, mixed degrees in one call), _stable_each is stable_q of each row, _allclose
    is np.allclose (also with a non-finite entry)."""
    from rdht.control import loop as L

    rng = np.random.default_rng(11)
    polys = [np.array([1.0, -2.0, 1.0]), np.array([0.0, 0.0, 3.0, 1.0, 0.0]), np.array([4.0]), np.zeros(3)]
    for _ in range(400):
        p = rng.normal(size=int(rng.integers(1, 7))) * 10.0 ** int(rng.integers(-5, 5))
        polys.append(np.concatenate([np.zeros(int(rng.integers(0, 2))), p, np.zeros(int(rng.integers(0, 3)))]))
    for p, got in zip(polys, L.roots_each(polys), strict=True):
        ref = np.roots(p)
        assert got.dtype == ref.dtype and got.tobytes() == ref.tobytes(), p
    rows = [p for p in polys if p.size and p[0] != 0.0]
    for i in range(0, len(rows), 5):
        chunk = rows[i : i + 5]
        assert L._stable_each(chunk).tolist() == [bool(L.stable_q(c)[0]) for c in chunk]
    for _ in range(500):
        x = rng.normal(size=3)
        y = x * (1.0 + rng.normal(size=3) * 10.0 ** int(rng.integers(-12, -6)))
        assert L._allclose(x, y, 1e-9, 1e-12) == np.allclose(x, y, rtol=1e-9, atol=1e-12)
    for x, y in (([1.0, np.inf], [1.0, np.inf]), ([1.0, np.nan], [1.0, np.nan]), ([1.0, 2.0], [1.0, np.inf])):
        assert L._allclose(np.array(x), np.array(y), 1e-9, 1e-12) == np.allclose(x, y, rtol=1e-9, atol=1e-12)
