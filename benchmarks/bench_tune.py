"""``rdht tune`` (with its robustness report) as a user runs it: a fresh process, timed
wall-clock, idle and with two busy background processes; baseline in the same run: a bare
``python -c "import numpy"`` process (the interpreter + numpy floor no command can beat), and
for comparison the two heavy imports ``rdht tune`` no longer makes (tests/cli/test_tune_import_cost.py
checks it): numba (the controller's compiled kernel is built on first use, and a design-only
controller never uses it) and scipy.signal (the disturbance step of the side-by-side table is
an FFT of the loop's transfer function, not ``lfilter``).
Then where the time goes, measured in one child process: imports, the first call (lazy
imports; the controller is design-only, so no compiled kernel is loaded), a warm call, and for
comparison the construction of a controller that runs (numba imported, its cached kernel
loaded).
Target: <= 0.5 s loaded. Then the edges of the accepted input range (:data:`EDGES`: a 9.9 s
plant delay, a 1 us sample period, structure auto), each <= 5 s loaded ("any accepted input
finishes in a few seconds"). rdht is byte-compiled first (:func:`compile_bytecode`), as an
installed package is. The measured numbers are the README speed table's.

    python benchmarks/bench_tune.py
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
from _load import Row, check, cpu_load, print_rows, wall_s

TUNE = [
    "-m",
    "rdht",
    "tune",
    "--freq-hz",
    "32.77",
    "--zeta",
    "0.0889",
    "--delay-ms",
    "3.09",
    "--target-freq-hz",
    "25",
    "--target-zeta",
    "0.7071",
]

BREAKDOWN = r"""
import argparse, contextlib, io, json, time
t0 = time.perf_counter()
import rdht  # the package (its names are loaded on first use)
t1 = time.perf_counter()
from rdht.cli import build_parser
parser = build_parser()  # imports every subcommand module
t2 = time.perf_counter()
args = parser.parse_args(ARGS)
with contextlib.redirect_stdout(io.StringIO()):
    t3 = time.perf_counter(); args.func(args); t4 = time.perf_counter(); args.func(args); t5 = time.perf_counter()
from rdht.control.controller import TorqueController
from rdht.model.plant import PlantModel
t6 = time.perf_counter()
TorqueController.design(PlantModel(32.77, 0.0889, 2.59e-3), 25.0, 0.7071)  # one that runs: numba, kernel loaded
t7 = time.perf_counter()
print(json.dumps({"import_rdht_s": t1 - t0, "build_parser_s": t2 - t1, "first_call_s": t4 - t3,
                  "warm_call_s": t5 - t4, "runtime_ctl_s": t7 - t6}))
""".replace("ARGS", repr(TUNE[2:]))


def compile_bytecode() -> None:
    """Byte-compile the rdht being measured, as ``pip install`` does. Where
    PYTHONDONTWRITEBYTECODE is set (this machine's sessions set it) a source checkout has no
    .pyc, and every fresh process would compile rdht's modules from source (~60 ms here), a
    cost the installed package never pays (numpy and scipy, installed, are not compiled)."""
    import compileall

    import rdht

    compileall.compile_dir(os.path.dirname(rdht.__file__), quiet=1)


def _wall(argv) -> float:
    return wall_s(argv, stderr=None)


FLOORS = {"base": "import numpy", "numba": "import numpy, numba", "signal": "import numpy, scipy.signal"}

#: the edges of the accepted input range: a plant delay of 9.9 s (9900 samples at 1 ms, within
#: the delay line's 10,000), a 1 us sample period (the shortest accepted: 3750 delay samples and
#: a disturbance step of 1.5 M samples), and structure auto (up to 24 candidate F) on both
_PLANT = ["tune", "--freq-hz", "32.02", "--zeta", "0.0831", "--target-freq-hz", "25", "--target-zeta", "0.7071"]
EDGES = {
    "delay 9.9 s": ["-m", "rdht", *_PLANT, "--delay-ms", "9900"],
    "delay 9.9 s, --structure auto": ["-m", "rdht", *_PLANT, "--delay-ms", "9900", "--structure", "auto"],
    "--dt-ms 0.001": ["-m", "rdht", *_PLANT, "--delay-ms", "3.75", "--dt-ms", "0.001"],
    "--structure auto": ["-m", "rdht", *_PLANT, "--delay-ms", "3.75", "--structure", "auto"],
}
#: "any accepted input finishes in a few seconds"
EDGE_TARGET_S = 5.0


def _edges(repeat):
    """Wall times (s) of the edge cases, interleaved with the baseline."""
    out = {k: np.empty(repeat) for k in ("base", *EDGES)}
    for i in range(repeat):
        out["base"][i] = _wall(["-c", FLOORS["base"]])
        for k, argv in EDGES.items():
            out[k][i] = _wall(argv)
    return out


def _series(repeat):
    """Wall times (s) of rdht tune and of each floor, interleaved."""
    out = {k: np.empty(repeat) for k in ("tune", *FLOORS)}
    for i in range(repeat):
        for k, code in FLOORS.items():
            out[k][i] = _wall(["-c", code])
        out["tune"][i] = _wall(TUNE)
    return out


def _breakdown(repeat):
    runs = [
        json.loads(subprocess.run([sys.executable, "-c", BREAKDOWN], check=True, capture_output=True, text=True).stdout)
        for _ in range(repeat)
    ]
    return {k: np.array([r[k] for r in runs]) for k in runs[0]}


def main(repeat: int = 5, n_load: int = 2) -> list[Row]:
    """The rows of the table: ``rdht tune``'s wall time cold and warm, idle and under load."""
    compile_bytecode()
    _wall(TUNE)  # numba cache filled, files in the page cache: "warm"
    s_i = _series(repeat)
    k_i = _breakdown(3)
    with cpu_load(n_load):
        s_l = _series(repeat)
        k_l = _breakdown(3)
    rows = [
        Row("baseline: python -c 'import numpy'", "s", s_i["base"], s_l["base"]),
        Row("floor: python -c 'import numpy, numba'", "s", s_i["numba"], s_l["numba"]),
        Row("floor: python -c 'import numpy, scipy.signal'", "s", s_i["signal"], s_l["signal"]),
        check(Row("rdht tune (fresh process, wall)", "s", s_i["tune"], s_l["tune"], target="<= 0.5 s"), 0.5),
        Row("rdht tune / baseline", "x", s_i["tune"] / s_i["base"], s_l["tune"] / s_l["base"]),
    ]
    labels = {
        "import_rdht_s": "  of which: import rdht",
        "build_parser_s": "  build_parser (all subcommands)",
        "first_call_s": "  first tune call (lazy imports, no kernel)",
        "warm_call_s": "  warm tune call (the math)",
        "runtime_ctl_s": "  for comparison: a controller that runs (numba + cached kernel)",
    }
    rows += [Row(labels[k], "ms", k_i[k], k_l[k], scale=1e3) for k in labels]
    e_i = _edges(max(1, repeat // 2))
    with cpu_load(n_load):
        e_l = _edges(max(1, repeat // 2))
    for k in EDGES:
        rows.append(
            check(Row(f"rdht tune, {k} (wall)", "s", e_i[k], e_l[k], target=f"<= {EDGE_TARGET_S:g} s"), EDGE_TARGET_S)
        )
        rows.append(Row(f"  {k} / baseline", "x", e_i[k] / e_i["base"], e_l[k] / e_l["base"]))
    return rows


if __name__ == "__main__":
    print_rows("rdht tune", main())
