"""The test suite (``python -m pytest -q``, the README's command) as a subprocess, idle and with
two busy background processes: its wall-clock time, the summed per-test durations pytest reports
(``--durations=0``: setup, call and teardown of every test, the work the workers share) and that
sum per folder of ``tests/``. Baseline in the same run: pytest collecting the suite without
running it (``--collect-only``: interpreter, imports, collection). Targets: wall <= 60 s and
summed durations <= 90 s on 2 cores. Reported here, never asserted in the tests.

    python benchmarks/bench_suite.py                       # the whole suite
    python benchmarks/bench_suite.py -- -n 0 tests/paper   # any pytest arguments after --

Durations below pytest's display threshold (5 ms) are not listed by pytest and not summed.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from collections import defaultdict

import numpy as np
from _load import Row, check, cpu_load, print_rows, wall_s

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
WALL_TARGET_S = 60.0
SUMMED_TARGET_S = 90.0
_DURATION = re.compile(r"^\s*(\d+(?:\.\d+)?)s\s+(?:setup|call|teardown)\s+(\S+)")


def folder_of(nodeid: str) -> str:
    """The folder of ``tests/`` a test id belongs to (``tests/paper``), or its file when it sits
    in ``tests/`` itself (``tests/test_readme.py``)."""
    return "/".join(nodeid.split("::", 1)[0].split("/")[:2])


def summed_durations(output: str) -> dict[str, float]:
    """Seconds per folder from the ``--durations=0`` listing in pytest's ``output``."""
    out: dict[str, float] = defaultdict(float)
    for line in output.splitlines():
        m = _DURATION.match(line)
        if m:
            out[folder_of(m.group(2))] += float(m.group(1))
    return dict(out)


def run_suite(pytest_args=()) -> tuple[float, dict[str, float]]:
    """One run of the suite as a fresh process: (wall seconds, summed durations per folder)."""
    argv = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--durations=0", *pytest_args]
    t0 = time.perf_counter()
    proc = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    if proc.returncode not in (0, 1):  # 1: tests failed, still timed; anything else: no run
        raise RuntimeError(f"pytest exited with {proc.returncode}: {proc.stderr[-2000:]}")
    return wall, summed_durations(proc.stdout)


def main(repeat: int = 1, n_load: int = 2, pytest_args=()) -> list[Row]:
    """The rows: the collect-only baseline, the wall time, the summed durations and the sum per
    folder, each idle and with ``n_load`` busy processes (``repeat`` runs of each)."""

    def series():
        base = np.array(
            [
                wall_s(["-m", "pytest", "-q", "-p", "no:cacheprovider", "--collect-only", *pytest_args], ROOT, False)
                for _ in range(repeat)
            ]
        )
        return base, [run_suite(pytest_args) for _ in range(repeat)]

    b_i, runs_i = series()
    with cpu_load(n_load):
        b_l, runs_l = series()
    folders = sorted({k for _, d in runs_i + runs_l for k in d})

    def col(runs, fn):
        return np.array([fn(wall, d) for wall, d in runs])

    rows = [
        Row("baseline: pytest --collect-only", "s", b_i, b_l),
        check(
            Row(
                "python -m pytest -q: wall",
                "s",
                col(runs_i, lambda w, d: w),
                col(runs_l, lambda w, d: w),
                target=f"<= {WALL_TARGET_S:g} s",
            ),
            WALL_TARGET_S,
        ),
        check(
            Row(
                "summed per-test durations",
                "s",
                col(runs_i, lambda w, d: sum(d.values())),
                col(runs_l, lambda w, d: sum(d.values())),
                target=f"<= {SUMMED_TARGET_S:g} s",
            ),
            SUMMED_TARGET_S,
        ),
    ]
    for name in folders:
        rows.append(
            Row(
                f"  summed durations, {name}",
                "s",
                col(runs_i, lambda w, d, name=name: d.get(name, 0.0)),
                col(runs_l, lambda w, d, name=name: d.get(name, 0.0)),
            )
        )
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("pytest_args", nargs="*", help="after --: arguments for pytest (default: the whole suite)")
    a = ap.parse_args()
    print_rows("test suite", main(a.repeat, pytest_args=a.pytest_args))
