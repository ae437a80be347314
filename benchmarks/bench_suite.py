"""The test suite (``python -m pytest -q``) as a subprocess, wall-clock, idle and with two
busy background processes, against a baseline in the same run: pytest collecting the suite
without running it (``--collect-only``: interpreter, imports, collection). Target: <= 60 s on
2 cores. Reported here, never asserted in the tests.

    python benchmarks/bench_suite.py
"""

from __future__ import annotations

import os

from _load import Row, print_rows, process_rows, wall_s

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _wall(args) -> float:
    return wall_s(["-m", "pytest", "-q", "-p", "no:cacheprovider", *args], cwd=ROOT, check=False)


def main(repeat: int = 1, n_load: int = 2) -> list[Row]:
    return process_rows(
        lambda: _wall([]),
        lambda: _wall(["--collect-only"]),
        ("pytest --collect-only", "python -m pytest -q (whole suite)"),
        60.0,
        repeat,
        n_load,
    )


if __name__ == "__main__":
    print_rows("test suite", main())
