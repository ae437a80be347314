"""Time of ``rdht twin calibrate`` on five 20 s logs (three clamped chirps, a static test, a
backdrive test) made by a twin with hidden parameters, against the budget of 2 minutes, idle
and with two CPU-bound processes beside it. The fit replays the logs on the twin (one replay per
trial point, one per parameter for each Jacobian), so its time is the twin's speed times the
replays; the baseline, timed in the same run, is one replay of the five logs on the prior twin,
and the calibration's time over it says how many such replays the fit cost. Wall and process CPU
time are both reported (other processes on a shared machine inflate the wall time, not the CPU
time). One calibration per condition (a calibration is long).

    python benchmarks/bench_calibrate.py
"""

from __future__ import annotations

import time

import numpy as np
from _load import Row, cpu_load, print_rows

from rdht.twin import fitlogs as F
from rdht.twin import paper_bench

HIDDEN = {
    "transmission.input_coulomb_friction_nm": 0.2,
    "transmission.input_side_stiffness_n_m": 4.0e5,
    "transmission.hose_friction_factor": 14.0,
}
BUDGET_S = 120.0


def _one(logs, prior) -> dict:
    """One calibration and, before it, one replay of every log on the prior twin (the baseline)."""
    w0 = time.perf_counter()
    for log in logs:
        F.replay(prior, log)
    replay_s = time.perf_counter() - w0
    w0, c0 = time.perf_counter(), time.process_time()
    cal = F.calibrate(logs, prior)
    return {
        "wall": time.perf_counter() - w0,
        "cpu": time.process_time() - c0,
        "replay": replay_s,
        "nfev": float(cal.nfev),
    }


def main(n_load: int = 2) -> list[Row]:
    """Time one calibration from five 20 s logs of a bench with hidden parameters, idle and loaded."""
    truth = F.with_values(paper_bench(1.5), HIDDEN)
    prior = paper_bench(1.5)
    logs = F.run_tests(truth, seed=1, duration_s=20.0)
    F.replay(truth, logs[0])  # compile / load the twin outside the timing
    idle = _one(logs, prior)
    with cpu_load(n_load):
        loaded = _one(logs, prior)

    def row(name, key, unit="s", scale=1.0, **kw):
        return Row(name, unit, np.array([idle[key]]), np.array([loaded[key]]), scale=scale, **kw)

    total = row("calibration of five 20 s logs, wall clock", "wall", target=f"<= {BUDGET_S:g} s idle")
    total.ok = idle["wall"] <= BUDGET_S
    ratio = Row(
        "calibration / one replay of the five logs (wall clock)",
        "x",
        np.array([idle["wall"] / idle["replay"]]),
        np.array([loaded["wall"] / loaded["replay"]]),
    )
    return [
        row("baseline: one replay of the five logs on the prior twin, wall clock", "replay"),
        total,
        row("the same, CPU time of the process", "cpu"),
        ratio,
        row("replays of the five logs the fit made", "nfev", unit=""),
    ]


if __name__ == "__main__":
    print_rows("rdht twin calibrate: five 20 s logs", main())
