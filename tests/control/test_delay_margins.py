"""Delay-mismatch margins (rdht.control.analysis): the chunked outward search equals one test of
the whole range, and a long delay needs no huge allocation."""

import pytest

from rdht.control.controller import TorqueController
from rdht.model.plant import PlantModel


@pytest.mark.parametrize("delay_s", [3.25e-3, 0.0, 12e-3])
def test_delay_margins_in_chunks_equal_the_whole_range_test(monkeypatch, delay_s):
    """The chunked outward search finds the same first unstable grid point as one test of the
    whole range did (that one needed 6 GB and minutes for a 1 s delay, a MemoryError at 9 s)."""
    from rdht.control import analysis

    ctl = TorqueController.design(PlantModel(32.02, 0.0831, delay_s), 25.0, 0.7071, dt=1e-3)
    chunked = analysis.delay_mismatch_margins(ctl, search_s=20e-3)
    monkeypatch.setattr(analysis, "_DELAY_CHUNK", 10**9)  # the former single test
    assert analysis.delay_mismatch_margins(ctl, search_s=20e-3) == chunked


def test_delay_margins_of_a_long_delay_are_not_a_memory_error():
    """rdht tune --delay-ms 9000 (the delay line holds 10,000 samples) died in a 121 GiB allocation
    in delay_mismatch_margins, called with search_s = 4 x the delay."""
    from rdht.control import analysis

    ctl = TorqueController.design(PlantModel(32.0, 0.08, 1.0), 25.0, 0.7071, dt=1e-3)
    m = analysis.delay_mismatch_margins(ctl, search_s=4.0)
    # a margin of the order of the delay-free loop's (~10-15 ms at 25 Hz), found well inside the search
    assert 1e-3 < m.plus_s < 0.1 and -0.1 < m.minus_s < -1e-3


def test_a_loop_tested_again_gives_what_a_fresh_loop_gives():
    """A loop keeps its own factors and its last true denominators' grids between stability
    tests (a delay scan tests one loop against hundreds of plants): every answer equals a fresh
    loop's, for more denominators than it keeps and in an order that re-uses and evicts them,
    and what it keeps stays bounded."""
    import dataclasses

    from rdht.control import loop as loop_module
    from rdht.control import margins, structures
    from rdht.control.loop import plant_q
    from rdht.control.tuning import tune_discrete

    model = PlantModel(32.02, 0.0831, 3.25e-3)
    pid = tune_discrete(model, 25.0, 0.7071, 1e-3)
    loop = margins.design_loop(pid, structures.design_filter(model, pid), model)
    trues = [
        PlantModel(32.02 * (1 + e), 0.0831, 3.25e-3 + d) for e in (-0.2, -0.1, 0.0, 0.1, 0.2) for d in (0.0, 30e-3)
    ]
    for true in [*trues, *trues[::-1], trues[0]]:
        num, den = plant_q(true, 1e-3)
        fresh = dataclasses.replace(loop)  # the same polynomials, nothing kept yet
        assert loop.is_stable(num, den) == fresh.is_stable(num, den)
    assert {loop.is_stable(*plant_q(t, 1e-3)) for t in trues} == {True, False}  # both answers occur
    assert len(loop.__dict__["_against_memo"]) == loop_module._AGAINST_MEMO_SIZE


def test_the_dense_grid_takes_the_base_grids_values_bit_for_bit():
    """stable_rows evaluates the loop's factors on the dense grid only where it adds points to
    the base grid, and takes the base grid's kept values elsewhere: the same numbers, bit for
    bit, as evaluating the whole dense grid."""
    import numpy as np

    from rdht.control import loop as loop_module
    from rdht.control import margins, structures
    from rdht.control.tuning import tune_discrete

    for model in (PlantModel(32.02, 0.0831, 3.25e-3), PlantModel(20.0, 0.05, 8e-3)):
        pid = tune_discrete(model, 20.0, 0.7071, 1e-3)
        loop = margins.design_loop(pid, structures.design_filter(model, pid), model)
        for e in (0.0, 0.1, -0.3):  # the model's own denominator (no ratio A / Dp) and others
            _, den = loop_module.plant_q(PlantModel(model.freq_hz * (1 + e), model.zeta, model.delay_s), 1e-3)
            ctx = loop._against(np.trim_zeros(den, "b"))
            t = loop_module._dense_grid(ctx.base, np.ones(ctx.base.size - 1, dtype=bool), 30)
            assert t.size > ctx.base.size
            for got, ref in zip(ctx.parts_on(t), ctx.parts(t), strict=True):
                assert (got is None and ref is None) or got.tobytes() == ref.tobytes()


def test_a_kept_true_plant_root_is_the_computed_one_and_another_denominator_is_solved_again():
    """The true denominators' roots (and their points of the stability test's base grid) are
    kept by their bytes for every loop: a kept result is, bit for bit, what roots_each and a
    fresh grid give for it, read-only, and any other denominator (another frequency, damping or
    sample period; a constant) gets its own."""
    import numpy as np

    from rdht.control import loop as L

    L._TRUE_ROOTS.clear()
    dens = [
        L._trim(np.asarray(L.plant_q(p, dt)[1], float))
        for p, dt in (
            (PlantModel(32.02, 0.0831, 3.25e-3), 1e-3),
            (PlantModel(32.02 * 1.1, 0.0831, 3.25e-3), 1e-3),
            (PlantModel(32.02, 0.09, 3.25e-3), 1e-3),
            (PlantModel(32.02, 0.0831, 3.25e-3), 1e-4),
        )
    ] + [np.ones(1)]
    first = [L._true_roots(d) for d in dens]
    assert (L._TRUE_ROOTS.misses, L._TRUE_ROOTS.hits) == (len(dens), 0)
    again = [L._true_roots(d.copy()) for d in dens]
    assert L._TRUE_ROOTS.hits == len(dens)
    for d, got, kept in zip(dens, first, again, strict=True):
        assert kept is got
        roots, grid = got
        ref = L.roots_each([d[::-1]])[0] if d.size > 1 else np.zeros(0)
        assert roots.tobytes() == ref.tobytes() and roots.dtype == ref.dtype and not roots.flags.writeable
        if d.size == 1:
            assert grid is None
            continue
        points, lo = grid
        ref_points, ref_lo = L._grid_around(1.0 / ref)
        assert points.tobytes() == ref_points.tobytes() and lo == ref_lo and not points.flags.writeable
    assert len({g[0].tobytes() for g in first}) == len(dens)


def test_the_base_grid_formed_in_parts_is_the_grid_of_all_roots_bit_for_bit():
    """The stability test forms its base grid from the loop's roots' points (kept per loop) and
    the true plant's (kept per denominator): the same array as the grid of all roots at once,
    for real and complex roots, a root at 0, and none at all."""
    import numpy as np

    from rdht.control import loop as L

    rng = np.random.default_rng(4)
    for _ in range(50):
        n_own, n_true = int(rng.integers(0, 6)), int(rng.integers(0, 4))
        radius = 1.0 - 10.0 ** rng.uniform(-6, -0.1, n_own + n_true)
        roots = radius * np.exp(1j * rng.uniform(-np.pi, np.pi, radius.size))
        real = rng.uniform(size=roots.size) < 0.3  # real roots, either sign
        roots[real] = radius[real] * rng.choice([-1.0, 1.0], size=int(real.sum()))
        if roots.size and rng.uniform() < 0.2:
            roots[0] = 0.0
        own, true = roots[:n_own], roots[n_own:]
        whole = L._base_grid(np.concatenate([own, true]))
        assert L._grid_of(L._grid_around(own), L._grid_around(true)).tobytes() == whole.tobytes()
        assert L._grid_of(L._grid_around(own.real)).tobytes() == L._base_grid(own.real).tobytes()
