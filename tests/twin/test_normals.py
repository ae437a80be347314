"""The compiled noise stream is numpy's: the same standard normals, in the same order, from the
same PCG64 generator, which continues afterwards as if numpy had drawn them."""

import math

import numpy as np
import pytest

from rdht._validate import InputError
from rdht.twin import normals, paper_bench, physics


@pytest.mark.parametrize("seed", [0, 1, 2**63 + 5])
def test_compiled_draws_are_numpys_standard_normals(seed):
    """Bit for bit over 600 000 draws (some 4000 of them through the ziggurat's rare tail and
    wedge branches), and the generator's next doubles and integers equal numpy's afterwards."""
    rng = np.random.default_rng(seed)
    words = normals.take(rng)
    out = np.empty((200_000, 3))
    normals.fill(words, out)
    normals.give_back(rng, words)
    ref = np.random.default_rng(seed)
    np.testing.assert_array_equal(out, ref.standard_normal((200_000, 3)))
    np.testing.assert_array_equal(rng.standard_normal(7), ref.standard_normal(7))
    assert rng.integers(0, 2**62, 5).tolist() == ref.integers(0, 2**62, 5).tolist()


def test_the_python_step_is_the_compiled_step():
    """The PCG64 step in Python integers (run when numba's JIT is off) and the compiled one
    give the same state and output for states spread over the 128-bit range."""
    rng = np.random.default_rng(3)
    for hi, lo, inc_hi, inc_lo in rng.integers(0, 2**64, (200, 4), dtype=np.uint64):
        inc_lo |= np.uint64(1)  # PCG's increment is odd
        compiled = _step_compiled(hi, lo, inc_hi, inc_lo)
        assert tuple(int(v) for v in compiled) == tuple(int(v) for v in normals._pcg64_next_py(hi, lo, inc_hi, inc_lo))


def _step_compiled(hi, lo, inc_hi, inc_lo):
    from numba import njit

    return njit(lambda a, b, c, d: normals._pcg64_next(a, b, c, d))(hi, lo, inc_hi, inc_lo)


def test_only_a_pcg64_generator_is_taken():
    with pytest.raises(InputError, match="needs a PCG64 generator, got Philox"):
        normals.take(np.random.Generator(np.random.Philox(0)))


@pytest.mark.parametrize("closed_loop", [False, True])
def test_drawing_in_the_loop_equals_handing_numpys_draws_to_run(closed_loop):
    """physics.run_drawing logs what physics.run logs when given rng.standard_normal((n, 3))
    times the noise's standard deviations, bit for bit, and leaves the generator where numpy's
    bulk draw leaves it."""
    from rdht.control.controller import TorqueController
    from rdht.model.plant import PlantModel

    ctl = TorqueController.design(PlantModel(freq_hz=32.02, zeta=0.0831, delay_s=3.75e-3), 15.0, math.sqrt(0.5))
    p = physics.pack(paper_bench(1.5), math.inf, 0.0, 0.0, (1.01, 0.99), (300.0, -200.0))
    n = 1500
    sp = 0.4 * np.sin(2 * np.pi * 7.0 * np.arange(n) * 1e-3)
    std = np.array([2000.0, 2000.0, 0.05])
    logs, rngs = [], []
    for drawing in (False, True):
        rng = np.random.default_rng(11)
        x, ring = physics.initial_state(p)
        log = np.zeros((n, physics.N_CHANNELS))
        if drawing:
            words = normals.take(rng)
            physics.run_drawing(p, x, ring, 0, sp, sp, np.zeros(n + 1), words, std, closed_loop, ctl.state.copy(), log)
            normals.give_back(rng, words)
        else:
            z = rng.standard_normal((n, 3)) * std
            physics.run(p, x, ring, 0, sp, sp, np.zeros(n + 1), z, closed_loop, ctl.state.copy(), log)
        logs.append(log)
        rngs.append(rng)
    np.testing.assert_array_equal(logs[1], logs[0])
    x, ring = physics.initial_state(p)
    quiet = np.zeros((n, physics.N_CHANNELS))
    physics.run(p, x, ring, 0, sp, sp, np.zeros(n + 1), np.zeros((n, 3)), closed_loop, ctl.state.copy(), quiet)
    assert not np.array_equal(quiet[:, physics.C_PA], logs[0][:, physics.C_PA])  # the noise is in the log
    assert rngs[0].standard_normal() == rngs[1].standard_normal()
