"""The twin's time integration: converged at its default substeps, and the kernel's
line bookkeeping (the lines' views made once per run) equal to stepping tick by tick."""

import math
from dataclasses import replace

import numpy as np
import pytest

from rdht.twin import Bench, paper_bench, physics
from rdht.twin.calibrate import identify_twin


@pytest.mark.parametrize("hose_m", [1.0, 2.0])
def test_table1_fit_is_converged_at_the_default_substeps(hose_m):
    """A noise-free clamped chirp identified at the default substeps and at four times as many
    gives the same plant within a tenth of Table I's reproduction tolerances
    (tests/test_twin.py: 3 % / 15 % / 0.3 ms): the integration, second order in the step,
    adds nothing the comparisons with the paper could see."""
    base = paper_bench(hose_m)
    # four times the substeps pack chooses (more than the requested four for the 1 m line's
    # shorter segments)
    n_sub = int(physics.pack(base, math.inf, 0.0, 0.0)[physics.P.n_sub])
    fine = replace(base, substeps=4 * n_sub)
    a = identify_twin(base, hose_lengths_m=(hose_m,), duration_s=10.0)[hose_m].plant
    b = identify_twin(fine, hose_lengths_m=(hose_m,), duration_s=10.0)[hose_m].plant
    assert physics.pack(fine, math.inf, 0.0, 0.0)[physics.P.n_sub] == 4 * n_sub
    assert a.freq_hz == pytest.approx(b.freq_hz, rel=0.003)
    assert a.zeta == pytest.approx(b.zeta, rel=0.015)
    assert a.delay_s == pytest.approx(b.delay_s, abs=0.03e-3)


def test_a_run_equals_its_ticks_one_by_one():
    """physics.run makes the lines' views of the state once for the whole run; per-tick
    advance() makes them every tick: same arithmetic, so the
    same state and log to rounding (a closed loop would amplify any difference in the
    bookkeeping, an open loop shows it directly)."""
    params = paper_bench(1.5)
    p = physics.pack(params, math.inf, 0.0, 0.0)
    n = 400
    cmd = 0.5 * np.sin(2 * np.pi * 30.0 * np.arange(n) * 1e-3)
    x1, ring1 = physics.initial_state(p)
    log1 = np.zeros((n, physics.N_CHANNELS))
    physics.run(p, x1, ring1, 0, cmd, np.zeros(n), np.zeros(n + 1), np.zeros((n, 3)), False, np.zeros(1), log1)
    x2, ring2 = physics.initial_state(p)
    out = np.zeros(physics.N_CHANNELS)
    t_p = np.zeros(n)
    for k in range(n):
        physics.sense(p, x2, 0.0, 0.0, np.zeros(3), out)
        t_p[k] = out[physics.C_TP_TRUE]
        ring2[k % ring2.size] = cmd[k]
        physics.advance(p, x2, ring2, 0.0, 0.0)
    # the torque is ~1 Nm: 1e-9 Nm is rounding, far below any physical effect
    np.testing.assert_allclose(log1[:, physics.C_TP_TRUE], t_p, rtol=0, atol=1e-9)
    np.testing.assert_allclose(x1, x2, rtol=1e-9, atol=1e-15)
    assert np.max(np.abs(t_p)) > 0.1  # the run did move the bench


def test_bench_channels_are_contiguous_rows():
    """A bench log's channels are separate contiguous arrays (what to_csv and the FRF
    estimators read), each its own values."""
    log = Bench.with_hose(1.5, seed=1).chirp(0.0, 50.0, 0.5, 0.5)
    for name in ("T_d", "T_p", "T_o", "p_A"):
        assert log[name].flags.c_contiguous
    assert not np.array_equal(log["T_p"], log["T_o"])


@pytest.mark.parametrize("a", [0.0, 1e-9, 1e-4, 3e-3, 0.0199, 0.02, 0.05, 1.0, 30.0])
@pytest.mark.parametrize("f", [-0.3, 0.0, 0.2])
def test_dahl_step_is_the_exact_exponential_update(a, f):
    """The Dahl update per step (exact: f_c sign(dtheta) - (f_c sign(dtheta) - f) exp(-a), with
    a = |dtheta| / theta_c) in both of its branches: below a = 0.02 its Taylor polynomial of
    1 - exp(-a) to a^4 leaves at most a^5 / 120 of |target - f| (plus rounding: 1e-15 of f_c),
    above it exp itself; both directions of motion, and a resting step leaves f as it is."""
    f_c, theta_c = 0.27, 0.05
    for sign in (1.0, -1.0):
        dtheta = sign * a * theta_c
        target = math.copysign(f_c, dtheta) if dtheta != 0.0 else -f_c
        exact = target - (target - f) * math.exp(-a)
        bound = (a**5 / 120.0 if a < 0.02 else 0.0) * abs(target - f) + 1e-15 * f_c
        assert abs(physics._dahl(f, dtheta, f_c, theta_c) - exact) <= bound
    assert physics._dahl(f, 0.0, f_c, theta_c) == f
    assert physics._dahl(f, 1e-3, 0.0, theta_c) == 0.0  # no friction: nothing to carry


def _open_loop_log(p, n, run):
    """The log of ``run(x, ring, log)`` from rest, ``n`` ticks."""
    x, ring = physics.initial_state(p)
    # Bench.run's layout, so that the loop compiled for it is reused; a log of one row would be
    # C-contiguous as well (numba would compile the loop for that layout, for this test alone),
    # so it has a second row, which a run of one tick must leave as it is
    log = np.zeros((physics.N_CHANNELS, max(n, 2))).T
    run(x, ring, log)
    assert not log[n:].any()
    return log[:n]


@pytest.mark.parametrize("n", [1, physics._NOISE_BLOCK - 1, physics._NOISE_BLOCK, 2 * physics._NOISE_BLOCK + 1])
def test_noise_drawn_in_blocks_is_numpys_stream_at_every_block_boundary(n):
    """run_drawing draws the noise a block of ticks at a time: for runs shorter than a block,
    of exactly one and ending one tick into a block, the log is the one physics.run gives
    with numpy's bulk draws, bit for bit, and the generator is left where the bulk draw
    leaves it (a partial last block draws only the ticks that remain)."""
    p = physics.pack(paper_bench(1.5), math.inf, 0.0, 0.0, (1.01, 0.99), (300.0, -200.0))
    cmd = 0.5 * np.sin(2 * np.pi * 30.0 * np.arange(n) * 1e-3)
    std, ref, no_ctl = np.array([2000.0, 2000.0, 0.05]), np.zeros(n + 1), np.zeros(1)
    bulk, drawn = np.random.default_rng(5), np.random.default_rng(5)
    z = bulk.standard_normal((n, 3)) * std
    want = _open_loop_log(p, n, lambda x, ring, log: physics.run(p, x, ring, 0, cmd, cmd, ref, z, False, no_ctl, log))
    got = _open_loop_log(
        p, n, lambda x, ring, log: physics.run_drawing(p, x, ring, 0, cmd, cmd, ref, drawn, std, False, no_ctl, log)
    )
    np.testing.assert_array_equal(got, want)
    assert drawn.integers(0, 2**62, 5).tolist() == bulk.integers(0, 2**62, 5).tolist()
