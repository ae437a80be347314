"""Shared helpers of the benchmarks: CPU-bound background load, repeated timings, ranges.

Every benchmark reports idle AND loaded figures side by side::

    from _load import cpu_load, timings, Row, print_rows

    idle = timings(work, repeat=7)
    with cpu_load(n=2):                # two busy processes, started and stopped here
        loaded = timings(work, repeat=7)

``cpu_load`` starts ``n`` child processes that spin in pure Python (no BLAS, no I/O) and
terminates them on exit, also on an exception; each child also exits by itself when its parent
disappears or after ``max_s`` seconds, so a killed benchmark leaves nothing spinning.
"""

from __future__ import annotations

import subprocess
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

_SPIN = r"""
import os, sys, time
parent, end = os.getppid(), time.monotonic() + float(sys.argv[1])
n = 0
while True:
    n += 1
    if n % 200000 == 0 and (os.getppid() != parent or time.monotonic() > end):
        break
"""


@contextmanager
def cpu_load(n: int = 2, max_s: float = 900.0):
    """Run the body with ``n`` CPU-bound background processes (stopped on exit)."""
    procs = [subprocess.Popen([sys.executable, "-c", _SPIN, str(max_s)]) for _ in range(n)]
    try:
        time.sleep(0.3)  # let them start spinning before anything is timed
        yield procs
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def timings(fn, repeat: int = 7, warmup: int = 1) -> np.ndarray:
    """Wall-clock seconds of ``repeat`` calls of ``fn()`` after ``warmup`` untimed calls."""
    for _ in range(warmup):
        fn()
    out = np.empty(repeat)
    for i in range(repeat):
        t0 = time.perf_counter()
        fn()
        out[i] = time.perf_counter() - t0
    return out


def paired(fn, baseline, repeat: int = 7, warmup: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Timings of ``fn`` and ``baseline`` interleaved call by call, so that each ratio
    fn/baseline compares two runs made under the same momentary load."""
    for _ in range(warmup):
        baseline()
        fn()
    a, b = np.empty(repeat), np.empty(repeat)
    for i in range(repeat):
        t0 = time.perf_counter()
        baseline()
        t1 = time.perf_counter()
        fn()
        t2 = time.perf_counter()
        b[i], a[i] = t1 - t0, t2 - t1
    return a, b


def wall_s(argv, cwd=None, check: bool = True, stderr=subprocess.DEVNULL) -> float:
    """Wall-clock seconds of ``python argv...`` as a fresh process (its stdout discarded)."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, *argv], cwd=cwd, check=check, stdout=subprocess.DEVNULL, stderr=stderr)
    return time.perf_counter() - t0


def process_rows(run, baseline, labels: tuple[str, str], target_s: float, repeat: int = 1, n_load: int = 2) -> list:
    """The two rows of a fresh-process benchmark: the wall times in seconds that ``baseline()``
    and ``run()`` return (``repeat`` of each in turn), idle and with ``n_load`` busy processes,
    ``labels`` naming (baseline, run); ``run`` is checked against ``target_s``."""

    def series():
        b = np.array([baseline() for _ in range(repeat)])
        r = np.array([run() for _ in range(repeat)])
        return r, b

    r_i, b_i = series()
    with cpu_load(n_load):
        r_l, b_l = series()
    return [
        Row(f"baseline: {labels[0]}", "s", b_i, b_l),
        check(Row(labels[1], "s", r_i, r_l, target=f"<= {target_s:g} s"), target_s),
    ]


def _num(v: float) -> str:
    a = abs(v)
    if a == 0:
        return "0"
    if a >= 100:
        return f"{v:.0f}"
    if a >= 10:
        return f"{v:.1f}"
    if a >= 0.01:
        return f"{v:.3g}"
    return f"{v:.2e}"


def span(x, scale: float = 1.0) -> str:
    """ "median [p10-p90]" of the samples ``x`` (times ``scale``)."""
    x = np.asarray(x, float) * scale
    if x.size == 0:
        return "-"
    lo, med, hi = np.percentile(x, [10, 50, 90])
    if x.size == 1:
        return _num(med)
    return f"{_num(med)} [{_num(lo)}-{_num(hi)}]"


@dataclass
class Row:
    """One line of a benchmark table: a quantity measured idle and under load."""

    name: str
    unit: str  # "s", "ms", "x" (a ratio), ...
    idle: np.ndarray
    loaded: np.ndarray
    target: str = ""
    ok: bool | None = None  # target met under load (median), None when there is no target
    note: str = ""
    scale: float = 1.0
    extra: dict = field(default_factory=dict)


def check(row: Row, limit: float, smaller_is_better: bool = True) -> Row:
    """Set ``row.ok`` from the loaded median against ``limit`` (in the row's displayed unit)."""
    med = float(np.median(np.asarray(row.loaded) * row.scale))
    row.ok = med <= limit if smaller_is_better else med >= limit
    return row


def print_rows(title: str, rows: list[Row], n_load: int = 2) -> None:
    """The table: idle and loaded side by side, median [p10-p90] over the repeats."""
    print(f"{title}  (median [p10-p90] over repeats)")
    w = max([44] + [len(r.name) + 2 for r in rows])
    head = f"  {'':<{w}}{'idle':>26}{f'loaded ({n_load} busy procs)':>28}  target"
    print(head)
    for r in rows:
        verdict = "" if r.ok is None else ("  ok" if r.ok else "  MISSED")
        unit = f" {r.unit}" if r.unit else ""
        idle = span(r.idle, r.scale) + (unit if np.size(r.idle) else "")
        loaded = span(r.loaded, r.scale) + (unit if np.size(r.loaded) else "")
        print(f"  {r.name:<{w}}{idle:>26}{loaded:>28}  {r.target}{verdict}")
        if r.note:
            print(f"      {r.note}")
