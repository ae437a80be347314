"""The twin's time integration: converged at its default substeps, and the kernel's
bookkeeping (the lines' views made once per run, side A stepped alone while side B mirrors it,
the noise drawn in blocks) equal to stepping tick by tick and to numpy's stream."""

import json
import math
import os
import subprocess
import sys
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


def _clear_of_the_floor(n):
    """An open-loop command that keeps both sides clear of the pressure floor: 0.5 Nm at 30 Hz."""
    return 0.5 * np.sin(2 * np.pi * 30.0 * np.arange(n) * 1e-3)


def _watch_loops(monkeypatch):
    """The calls of the twin's loop (physics._run) a run makes, watched: a list that fills with
    (first tick, b_own, next tick) per call."""
    loops, run_loop = [], physics._run

    def spy(*args):
        out = run_loop(*args)
        loops.append((args[4], args[-1], out[0]))
        return out

    monkeypatch.setattr(physics, "_run", spy)
    return loops


def _into_the_floor(n):
    """An open-loop command that drives one side to the pressure floor after 0.5 s: 0.5 Nm at
    5 Hz, then 18 Nm (the floor is 2 A_e r p0 = 14.6 Nm on the default bench)."""
    t = np.arange(n) * 1e-3
    return np.where(t > 0.5, 18.0, 0.5) * np.sin(2 * np.pi * 5.0 * t)


@pytest.mark.parametrize(
    "n, floor",
    [
        (1, False),
        (physics._NOISE_BLOCK - 1, False),
        (physics._NOISE_BLOCK, False),
        (2 * physics._NOISE_BLOCK + 1, False),
        (700, True),
    ],
)
def test_noise_drawn_in_blocks_is_numpys_stream_at_every_block_boundary(n, floor):
    """run_drawing draws the noise a block of ticks at a time: for runs shorter than a block,
    of exactly one and ending one tick into a block, the log is the one physics.run gives
    with numpy's bulk draws, bit for bit, and the generator is left where the bulk draw
    leaves it (a partial last block draws only the ticks that remain); and so for a run that
    drives a side into the floor in its third block (the loop with both sides goes on from
    the tick where the sides part, with the block drawn)."""
    p = physics.pack(paper_bench(1.5), math.inf, 0.0, 0.0, (1.01, 0.99), (300.0, -200.0))
    cmd = _into_the_floor(n) if floor else _clear_of_the_floor(n)
    std, ref, no_ctl = np.array([2000.0, 2000.0, 0.05]), np.zeros(n + 1), np.zeros(1)
    bulk, drawn = np.random.default_rng(5), np.random.default_rng(5)
    z = bulk.standard_normal((n, 3)) * std
    want = _open_loop_log(p, n, lambda x, ring, log: physics.run(p, x, ring, 0, cmd, cmd, ref, z, False, no_ctl, log))
    got = _open_loop_log(
        p, n, lambda x, ring, log: physics.run_drawing(p, x, ring, 0, cmd, cmd, ref, drawn, std, False, no_ctl, log)
    )
    np.testing.assert_array_equal(got, want)
    assert drawn.integers(0, 2**62, 5).tolist() == bulk.integers(0, 2**62, 5).tolist()
    if floor:  # the floor is reached inside the third block
        assert 2 * physics._NOISE_BLOCK < np.flatnonzero(want[:, physics.C_PB] == 0.0)[0] < n


_WALLS = {"standard linear solid": 1.3e-3, "Kelvin-Voigt": 0.0}


def _bench_with_wall(wall):
    base = paper_bench(1.5)
    return replace(base, transmission=replace(base.transmission, hose_wall_relaxation_s=_WALLS[wall]))


@pytest.mark.parametrize("wall", _WALLS)
@pytest.mark.parametrize("case", ["clear", "floor", "nan"])
def test_a_run_its_ticks_as_runs_and_advance_compute_the_same_bits(wall, case):
    """Every way of stepping the twin takes the same tick (side A alone while side B mirrors it,
    both sides from where they part): one run, one run per tick (Bench's loop with a controller
    outside numba) and advance() give the same state and log bit for bit, for either hose wall,
    on a command that stays clear of the pressure floor, on one that drives a side into it
    (where the sides part and a difference of one rounding would grow to newton-metres), and
    with a tip reference that is not a number for one tick (a state that is not a number
    mirrors nothing: the sides part there too)."""
    p = physics.pack(_bench_with_wall(wall), math.inf, 0.0, 0.0)
    assert (p[physics.P.wall_e] > 0.0) == (_WALLS[wall] > 0.0)
    n = 800
    cmd = _into_the_floor(n) if case == "floor" else _clear_of_the_floor(n)
    z3, ref, no_ctl = np.zeros((n, 3)), np.zeros(n + 1), np.zeros(1)
    if case == "nan":
        ref[100] = np.nan
    x1, ring1 = physics.initial_state(p)
    log1 = np.zeros((n, physics.N_CHANNELS))
    physics.run(p, x1, ring1, 0, cmd, cmd, ref, z3, False, no_ctl, log1)
    x2, ring2 = physics.initial_state(p)
    log2 = np.zeros((n, physics.N_CHANNELS))
    for k in range(n):
        one = slice(k, k + 1)
        physics.run(p, x2, ring2, k, cmd[one], cmd[one], ref[k : k + 2], z3[one], False, no_ctl, log2[one])
    x3, ring3 = physics.initial_state(p)
    out, t_p = np.zeros(physics.N_CHANNELS), np.zeros(n)
    for k in range(n):
        physics.sense(p, x3, ref[k], (ref[k + 1] - ref[k]) / 1e-3, np.zeros(3), out)
        t_p[k] = out[physics.C_TP_TRUE]
        ring3[k % ring3.size] = cmd[k]
        physics.advance(p, x3, ring3, ref[k], ref[k + 1])
    np.testing.assert_array_equal(log2, log1)
    np.testing.assert_array_equal(x2, x1)
    np.testing.assert_array_equal(t_p, log1[:, physics.C_TP_TRUE])
    np.testing.assert_array_equal(x3, x1)
    if case == "nan":  # the run went on, not a number from the tick on (the readings quantised)
        assert np.isnan(x1).any() and np.isnan(log1[100:, physics.C_TP_TRUE]).all()
    else:  # the floor reached, or not
        assert (log1[:, physics.C_PB].min() == 0.0) == (case == "floor")


@pytest.mark.parametrize("wall", _WALLS)
def test_side_a_alone_is_both_sides_to_rounding_and_parts_from_b_at_the_floor(wall, monkeypatch):
    """The mirrored step against stepping both sides every tick (physics._step_both): clear of
    the floor the run steps side A alone to its end (one call of the loop, with ``b_own`` None)
    and agrees with both sides to rounding (the compiler contracts side A's pass differently
    with B's beside it: a few 1e-15 Nm are seen; 1e-12 Nm is far below anything physical), and
    ends with B's state written as A's negated; into the floor (side B's first, and with the
    command negated side A's: a node's gauge pressure reaching +p0 or -p0) the mirrored loop
    hands a tick to the loop with both sides (the tick where a node reaches the preload's
    magnitude, which the both-sides reference crosses there too), the two agree to rounding up
    to and through it and 20 ticks after (the twin at the floor then amplifies a rounding
    difference, as it does any perturbation), and B's state is its own."""
    p = physics.pack(_bench_with_wall(wall), math.inf, 0.0, 0.0)
    step = physics._wall(p)
    n_seg = int(p[physics.P.n_seg])
    qa, _, qb, _ = physics.line_offsets(n_seg)
    m = qb - qa  # a side's flows, node volumes and wall states
    p0 = p[physics.P.p0]
    loops = _watch_loops(monkeypatch)
    n = 800
    for floor, cmd in ((False, _clear_of_the_floor(n)), (True, _into_the_floor(n)), (True, -_into_the_floor(n))):
        loops.clear()
        x1, ring1 = physics.initial_state(p)
        log = np.zeros((n, physics.N_CHANNELS))
        physics.run(p, x1, ring1, 0, cmd, cmd, np.zeros(n + 1), np.zeros((n, 3)), False, np.zeros(1), log)
        x2, ring2 = physics.initial_state(p)
        want, reached, out = np.zeros(n), n, np.zeros(physics.N_CHANNELS)
        for k in range(n):
            physics.sense(p, x2, 0.0, 0.0, np.zeros(3), out)
            want[k] = out[physics.C_TP_TRUE]
            ring2[k % ring2.size] = cmd[k]
            physics._step_both(p, x2, ring2, 0.0, 0.0, step)
            if reached == n and not _within_preload(x2, p, n_seg, p0):
                reached = k
        got = log[:, physics.C_TP_TRUE]
        b_mirrors_a = np.array_equal(x1[qb : qb + m], -x1[qa : qa + m])
        if not floor:
            assert loops == [(0, None, n)]
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
            np.testing.assert_allclose(x1, x2, rtol=1e-12, atol=1e-18)
            assert b_mirrors_a
        else:
            (first, mirrored, parted), (resumed, both, end) = loops
            assert (first, mirrored, both, end) == (0, None, True, n) and resumed == parted
            assert abs(parted - reached) <= 1  # where the reference's own state reaches the floor
            k = parted + 20
            np.testing.assert_allclose(got[:k], want[:k], rtol=0, atol=1e-12)
            assert not b_mirrors_a
        assert np.max(np.abs(want)) > 0.3  # the run did move the bench


def _within_preload(x, p, n_seg, p0):
    """Whether every node of both sides of the state ``x`` has a gauge pressure of magnitude below
    the preload (volume over compliance, plus the hose wall's relaxation pressure; the end nodes'
    loss terms, which need the inflow, left out: an approximation, within a tick of the kernel's
    own test)."""
    d = physics.state_by_name(p, x)
    return bool(np.all(np.abs(d["p_A"] - p0) < p0)) and bool(np.all(np.abs(d["p_B"] - p0) < p0))


@pytest.mark.parametrize("wall", _WALLS)
def test_a_closed_loop_into_the_floor_parts_the_same_as_tick_by_tick(wall, monkeypatch):
    """A closed loop (the controller's kernel in the twin's loop, the noise drawn in it) whose
    setpoint drives a side into the pressure floor: the mirrored loop hands the parting tick to
    the loop with both sides, measured and commanded once (the controller not stepped twice),
    and one run gives the same log, state and controller state, bit for bit, as a run per
    tick."""
    from rdht.control.controller import TorqueController
    from rdht.model.plant import PlantModel

    p = physics.pack(_bench_with_wall(wall), math.inf, 0.0, 0.0)
    ctl = TorqueController.design(PlantModel(freq_hz=32.77, zeta=0.0889, delay_s=3.09e-3), 25.0, math.sqrt(0.5))
    n = 900
    t = np.arange(n) * 1e-3
    sp = np.where(t > 0.6, 18.0, 0.5) * np.sin(2 * np.pi * 5.0 * t)
    std, ref = np.array([2000.0, 2000.0, 0.05]), np.zeros(n + 1)
    loops = _watch_loops(monkeypatch)
    x1, ring1 = physics.initial_state(p)
    s1, log1 = ctl.state.copy(), np.zeros((n, physics.N_CHANNELS))
    physics.run_drawing(p, x1, ring1, 0, sp, sp, ref, np.random.default_rng(7), std, True, s1, log1)
    (first, mirrored, parted), (resumed, both, end) = loops
    assert (first, mirrored, both, end) == (0, None, True, n) and resumed == parted > 600
    x2, ring2 = physics.initial_state(p)
    s2, log2, rng2 = ctl.state.copy(), np.zeros((n, physics.N_CHANNELS)), np.random.default_rng(7)
    for k in range(n):
        one = slice(k, k + 1)
        physics.run_drawing(p, x2, ring2, k, sp[one], sp[one], ref[k : k + 2], rng2, std, True, s2, log2[one])
    np.testing.assert_array_equal(log2, log1)
    np.testing.assert_array_equal(x2, x1)
    np.testing.assert_array_equal(s2, s1)
    assert min(log1[:, physics.C_PA].min(), log1[:, physics.C_PB].min()) == 0.0  # the floor reached


# the mirrored tick's decision against its definition, in pure Python (numba disabled, so the
# pass's own functions can be watched): random states of side A with node pressures around the
# preload's magnitude and B mirroring them, one tick each (every tenth with a reference that is
# not a number, so a NaN arises inside the tick), the pressures of the mirrored attempt recorded
_ORACLE = """
import json, math, sys
from dataclasses import replace
import numpy as np
from rdht.twin import paper_bench, physics
base = paper_bench(1.5)
wall = replace(base.transmission, hose_wall_relaxation_s=float(sys.argv[1]))
p = physics.pack(replace(base, transmission=wall), math.inf, 0.0, 0.0)
n, p0 = int(p[physics.P.n_seg]), p[physics.P.p0]
qa, va, qb, vb = physics.line_offsets(n)
c = np.full(n + 1, p[physics.P.c_int])
c[0], c[-1] = p[physics.P.c_prox], p[physics.P.c_dist]
seen, both = [], []
floor, step_both = physics._floor, physics._step_both
physics._floor = lambda g, f, span, b_own: (seen.append(g) if b_own is None else None, floor(g, f, span, b_own))[1]
physics._step_both = lambda *a: (both.append(1), step_both(*a))[1]
rng = np.random.default_rng(11)
res = {"mismatch": [], "parted": 0, "kept": 0, "mid_tick": 0, "nan": 0}
for trial in range(300):
    x, ring = physics.initial_state(p)
    x[va : va + n + 1] = rng.uniform(-1.0, 1.0, n + 1) * rng.uniform(0.5, 1.2) * p0 * c
    x[qb : qb + qb - qa] = -x[qa:qb]
    seen.clear(), both.clear()
    physics.advance(p, x, ring, 0.0, np.nan if trial % 10 == 9 else 0.0)
    reach = ~(np.abs(np.array(seen)) < p0)
    want = bool(reach.any())
    if want != bool(both):
        res["mismatch"].append(trial)
    res["parted" if want else "kept"] += 1
    res["mid_tick"] += bool(want and not reach[-(n + 1) :].any())
    res["nan"] += bool(np.isnan(seen).any())
print(json.dumps(res))
"""


@pytest.mark.parametrize("wall", _WALLS)
def test_a_mirrored_tick_parts_exactly_where_a_node_of_side_a_reaches_the_preload(wall):
    """A tick of side A alone is handed to both sides if and only if a node's gauge pressure
    reached the preload's magnitude (or was not a number) in any of its substeps: over 300
    random states, some of them reaching it only before the tick's last substep (a node that
    swings past and back within the tick), some with a NaN from inside the tick; the span kept
    over the substeps and the flows' NaN test are what decide it."""
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run(
        [sys.executable, "-c", _ORACLE, str(_WALLS[wall])], env=env, capture_output=True, text=True, check=True
    )
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["mismatch"] == []
    assert min(res["parted"], res["kept"]) > 40 and res["mid_tick"] > 20 and res["nan"] == 30
