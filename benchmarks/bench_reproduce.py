"""Full ``rdht reproduce`` (every figure and table, the default full run) as a fresh process,
warm (a first untimed run fills the numba cache and the page cache), idle and with two busy
background processes. Baseline in the same run: a process that only imports the package
(``python -c "import rdht.paper.reproduce"``). Target: <= 20 s warm.

    python benchmarks/bench_reproduce.py [--repeat N]
"""

from __future__ import annotations

import argparse
import os
import tempfile

from _load import Row, print_rows, process_rows, wall_s


def main(repeat: int = 1, n_load: int = 2) -> list[Row]:
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "results")
        run = ["-m", "rdht", "reproduce", "--out", out, "--no-progress"]
        wall_s(run)  # warm
        return process_rows(
            lambda: wall_s(run),
            lambda: wall_s(["-c", "import rdht.paper.reproduce"]),
            ("import rdht.paper.reproduce", "rdht reproduce (full, warm, wall)"),
            20.0,
            repeat,
            n_load,
        )


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=1)
    print_rows("rdht reproduce", main(ap.parse_args().repeat))
