"""Cost of the twin's hose wall and segment rule per hose length: the compiled twin alone (open
loop, no noise, ``physics.run`` on prepared arrays) for the paper bench (a standard-linear-solid
wall, 7 line segments per metre and at least 10) against the twin before it (a wall without
loss, 7 per metre and at least 2: ``line_segments_min = 2``), at 1, 1.5 and 2 m, interleaved
call by call in the same process, idle and with busy background processes. The ratio is CPU
time (``time.thread_time``), which other processes on a shared machine do not inflate; the
segments and substeps per sample (``physics.pack``) of each are in the row names.

    python benchmarks/bench_twin_lengths.py
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np
from _load import Row, cpu_load, print_rows

from rdht.ident.excitation import chirp
from rdht.twin import paper_bench, physics

HOSES_M = (1.0, 1.5, 2.0)
SECONDS = 20.0  # of a 0-100 Hz chirp per call


def previous(params):
    """``params`` as the twin before its standard-linear-solid wall: no wall loss, at least 2
    segments (the friction factor does not change the run time)."""
    t = replace(params.transmission, hose_wall_loss_s=0.0, hose_wall_relaxation_s=0.0, line_segments_min=2)
    return replace(params, transmission=t)


def _runner(params, sp):
    """A call that runs the compiled twin alone on ``sp`` and returns its CPU seconds."""
    p = physics.pack(params, math.inf, 0.0, 0.0)
    zeros3, ref = np.zeros((sp.size, 3)), np.zeros(sp.size + 1)
    log = np.zeros((physics.N_CHANNELS, sp.size)).T
    state = np.zeros(64)

    def call() -> float:
        x, ring = physics.initial_state(p)
        c0 = time.thread_time()
        physics.run(p, x, ring, 0, sp, sp, ref, zeros3, False, state, log)
        return time.thread_time() - c0

    return call, int(p[physics.P.n_seg]), int(p[physics.P.n_sub])


def _paired(a, b, repeat: int) -> tuple[np.ndarray, np.ndarray]:
    a(), b()  # compile and warm
    ta, tb = np.empty(repeat), np.empty(repeat)
    for i in range(repeat):
        tb[i] = b()
        ta[i] = a()
    return ta, tb


def main(repeat: int = 7, n_load: int = 2) -> list[Row]:
    """Per hose length: CPU ns per 1 kHz tick of the paper bench and of the previous twin, and
    their ratio, idle and loaded."""
    sp = chirp(0.0, 100.0, SECONDS, 0.5).value
    per_tick = SECONDS * 1000
    rows = []
    for hose_m in HOSES_M:
        new, n_new, s_new = _runner(paper_bench(hose_m), sp)
        old, n_old, s_old = _runner(previous(paper_bench(hose_m)), sp)
        a_i, b_i = _paired(new, old, repeat)
        with cpu_load(n_load):
            a_l, b_l = _paired(new, old, repeat)
        rows += [
            Row(
                f"{hose_m:g} m, previous twin ({n_old} segments, {s_old} substeps)",
                "ns",
                b_i,
                b_l,
                scale=1e9 / per_tick,
            ),
            Row(
                f"{hose_m:g} m, paper bench ({n_new} segments, {s_new} substeps)", "ns", a_i, a_l, scale=1e9 / per_tick
            ),
            Row(f"{hose_m:g} m, paper bench / previous (CPU time)", "x", a_i / b_i, a_l / b_l),
        ]
    return rows


if __name__ == "__main__":
    print_rows("twin alone, open loop, CPU per 1 kHz tick, by hose length", main())
