"""The host's slow spells, seen by the twin's kernel and by three references in the same rounds:
why ``bench_twin``'s real-time factor swings between runs on a shared machine. No target.

Each round times, one after the other (CPU time, a few ms each): the compiled kernel
(``physics.run_drawing``, a 5 s closed-loop chirp at 1.5 m, noise drawn in the loop, as
``bench_twin``'s "compiled loop with its noise draws" row), a pure-Python ``sum(range(2 *
10**5))``, ``bench_twin``'s fixed compiled chain of dependent multiply-adds and a fixed compiled
loop of 120 periodic branches. The rows give the four medians over the rounds, then the rounds
where the kernel took at least 1.3x its fastest decile (the slow ones), their share and, for
each of the four, its median in them over its median in the others. A run spent wholly in a
spell has few slow rounds, its fastest decile being slow too: its four medians tell it, beside
another run's. A slowdown that the unchanged references share, round by round, is the host's,
not the twin's code: the spells slow branchy code (CPython, the branchy loop, the twin) and
leave a tight dependent chain as it is.

    python benchmarks/bench_twin_spells.py [--rounds 400]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from _load import Row, cpu_load, print_rows
from bench_twin import BRANCHY, CHAIN
from bench_twin_kernel import closed_loop_inputs, kernel_cpu_s

SLOW = 1.3  # a round is slow at >= 1.3x the kernel's fastest decile (the spells are 1.5-1.8x)


def _rounds(n_rounds: int) -> np.ndarray:
    """(kernel s per tick, Python reference s, chain s per step, branchy reference s per
    iteration) of ``n_rounds`` rounds."""
    from rdht.twin import Bench, clamped, physics

    ns: dict = {}
    exec(CHAIN, ns)  # bench_twin's reference chain, the same source
    exec(BRANCHY, ns)  # and its branchy reference
    chain, branchy = ns["_chain"], ns["_branchy"]
    bench = Bench.with_hose(1.5, seed=0)
    cond = clamped(bench.params)
    p = physics.pack(bench.params, cond.mass_kg, cond.damping_n_s_m, cond.stiffness_n_m)
    inputs = closed_loop_inputs(5.0)  # bench_twin_kernel's closed loop, 5 s of it
    n = inputs["sp"].size
    log = np.zeros((physics.N_CHANNELS, n)).T

    def kernel() -> float:
        return kernel_cpu_s(physics, p, bench._noise_std(), inputs, log) / n

    def timed(fn, *args) -> float:
        c = time.thread_time()
        fn(*args)
        return time.thread_time() - c

    kernel(), chain(10), branchy(10)
    steps, iters = 500_000, 20_000
    return np.array(
        [
            (kernel(), timed(sum, range(200_000)), timed(chain, steps) / steps, timed(branchy, iters) / iters)
            for _ in range(n_rounds)
        ]
    )


def _split(r: np.ndarray) -> tuple[float, np.ndarray, float]:
    """(share of slow rounds, slow-over-fast median ratio of each column, correlation of the
    kernel's time with the Python reference's across rounds)."""
    slow = r[:, 0] >= SLOW * np.percentile(r[:, 0], 10)
    corr = float(np.corrcoef(r[:, 0], r[:, 1])[0, 1])
    if not slow.any():
        return 0.0, np.full(r.shape[1], np.nan), corr
    return float(slow.mean()), np.median(r[slow], axis=0) / np.median(r[~slow], axis=0), corr


def main(rounds: int = 400, n_load: int = 2) -> list[Row]:
    """The rows: the kernel's time, the slow rounds' share and each measure's slow/fast ratio,
    idle and with ``n_load`` busy processes."""
    r_i = _rounds(rounds)
    with cpu_load(n_load):
        r_l = _rounds(rounds)
    (f_i, q_i, c_i), (f_l, q_l, c_l) = _split(r_i), _split(r_l)

    def one(v: float) -> np.ndarray:
        return np.array([] if math.isnan(v) else [v])

    return [
        Row(
            "compiled kernel with its noise draws, per tick (CPU), over the rounds",
            "ns",
            r_i[:, 0],
            r_l[:, 0],
            scale=1e9,
        ),
        Row("pure-Python sum(range(2*10**5)), per round (CPU)", "ms", r_i[:, 1], r_l[:, 1], scale=1e3),
        Row("fixed compiled chain, per multiply-add pair (CPU)", "ns", r_i[:, 2], r_l[:, 2], scale=1e9),
        Row("fixed compiled branchy loop, per iteration of 120 branches (CPU)", "ns", r_i[:, 3], r_l[:, 3], scale=1e9),
        Row(
            f"rounds where the kernel took >= {SLOW:g}x its fastest decile (share)", "%", one(100 * f_i), one(100 * f_l)
        ),
        Row("  the kernel in those rounds / in the others", "x", one(q_i[0]), one(q_l[0])),
        Row("  pure-Python sum(range(2*10**5)) in those rounds / in the others", "x", one(q_i[1]), one(q_l[1])),
        Row("  fixed compiled chain in those rounds / in the others", "x", one(q_i[2]), one(q_l[2])),
        Row("  fixed compiled branchy loop in those rounds / in the others", "x", one(q_i[3]), one(q_l[3])),
        Row("correlation of the kernel's time with the Python reference's, round by round", "", one(c_i), one(c_l)),
    ]


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=400, help="rounds idle and loaded (default 400)")
    args = ap.parse_args()
    if args.rounds < 10:  # a decile and a split need rounds to stand on
        ap.error(f"--rounds must be at least 10, got {args.rounds}")
    print_rows("the host's slow spells: the twin's kernel and three references, round by round", main(args.rounds))
