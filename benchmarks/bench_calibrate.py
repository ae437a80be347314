"""Time of ``rdht twin calibrate`` on five 20 s logs (three clamped chirps, a static test, a
backdrive test) made by a twin with hidden parameters, against the budget of 2 minutes. The
fit replays the logs on the twin (one replay per trial point, one per parameter for each
Jacobian), so its time is the twin's speed times the replays; both are reported, with the
process's CPU time (which other processes on a shared machine do not inflate). One run (a
calibration is long); no loaded run.

    python benchmarks/bench_calibrate.py
"""

from __future__ import annotations

import time

import numpy as np
from _load import Row, print_rows

from rdht.twin import fitlogs as F
from rdht.twin import paper_bench

HIDDEN = {
    "transmission.input_coulomb_friction_nm": 0.2,
    "transmission.input_side_stiffness_n_m": 4.0e5,
    "transmission.hose_friction_factor": 14.0,
}


def main() -> list[Row]:
    """Time one calibration from five 20 s logs of a bench with hidden parameters."""
    truth = F.with_values(paper_bench(1.5), HIDDEN)
    logs = F.run_tests(truth, seed=1, duration_s=20.0)
    F.replay(truth, logs[0])  # compile / load the twin outside the timing
    w0, c0 = time.perf_counter(), time.process_time()
    cal = F.calibrate(logs, paper_bench(1.5))
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    total = Row("calibration of five 20 s logs, wall clock", "s", np.array([wall]), np.array([]), target="<= 120 s")
    total.ok = wall <= 120.0
    return [
        total,
        Row("the same, CPU time of the process", "s", np.array([cpu]), np.array([])),
        Row("replays of the five logs", "", np.array([float(cal.nfev)]), np.array([])),
        Row(
            "wall time per replay of the five logs (100 s simulated)",
            "ms",
            np.array([wall / cal.nfev]),
            np.array([]),
            scale=1e3,
        ),
    ]


if __name__ == "__main__":
    print_rows("rdht twin calibrate: five 20 s logs", main())
