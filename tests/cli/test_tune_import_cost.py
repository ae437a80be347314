"""What ``rdht tune`` imports (structurally: no timing here; the wall times are
benchmarks/bench_tune.py's), and the scipy-free computations that let it import neither scipy
nor numba agree with the scipy ones they replace on that path."""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys

import numpy as np
import pytest
from conftest import tune_argv

from rdht.control import structures
from rdht.control.tuning import tune_discrete
from rdht.model.plant import PlantModel

TUNE = tune_argv(freq_hz="32.77", zeta="0.0889", delay_ms="3.09")[1:]  # after "rdht tune" (bench_tune's)
HEAVY = ("scipy", "numba", "matplotlib")


# One fresh process runs every command whose check is the same (it imports no scipy, numba or
# matplotlib), one after the other through rdht.cli.main, with a marker line on stderr before
# each: every module -X importtime lists is attributed to the command that imported it first,
# and a command passes only if no heavy module was imported before its end (so an earlier
# command cannot hide one it would import itself).
_COMMANDS = {
    "tune:text": ["tune", *TUNE],
    "tune:json": ["tune", *TUNE, "--json"],
    "tune:filtered_smith": ["tune", *TUNE, "--structure", "filtered_smith", "--json"],
    "tune:save": ["tune", *TUNE, "--save", "{tmp}/ctl.json"],
    # export reads ctl.json and generates code from the coefficients: no compiled kernel
    "export:ctl": ["tune", *TUNE, "--structure", "filtered_smith", "--save", "{tmp}/fs.json"],
    **{
        f"export:{t}": ["export", "{tmp}/fs.json", "--target", t, "--out", f"{{tmp}}/out_{t}"]
        for t in ("c", "st", "fmu")
    },
}
_MARK = "rdht-test: command "
_SCRIPT = f"""
import contextlib, io, json, sys
from rdht.cli import main
results = {{}}
for name, argv in json.loads(sys.argv[1]).items():
    print({_MARK!r} + name, file=sys.stderr, flush=True)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = main(argv)
    results[name] = {{"rc": rc, "stdout": out.getvalue()}}
print({_MARK!r} + "end", file=sys.stderr, flush=True)
# then, in the same process, a controller that runs: its design still needs no numba, its
# first step does (the compiled kernel, loaded from numba's cache or compiled)
from rdht.control.controller import TorqueController
from rdht.model.plant import PlantModel
plant = PlantModel.from_table1(150)
TorqueController.design(plant, 25.0, 0.7071, design_only=True)
runtime = ["numba" in sys.modules]
TorqueController.design(plant, 25.0, 0.7071)
from rdht.control import kernel
runtime += ["numba" in sys.modules, len(kernel.step.signatures)]
print(json.dumps({{"commands": results, "runtime": runtime}}))
"""


@pytest.fixture(scope="module")
def imports(tmp_path_factory):
    """({command: (top-level names imported by the end of that command, its exit code, its
    stdout)}, the folder they wrote in, [numba imported after a design-only design, numba
    imported after a runtime design, the kernel's compiled signatures]) from one fresh
    ``python -X importtime`` process running them all in turn, then the two designs."""
    tmp = tmp_path_factory.mktemp("imports")
    commands = {k: [a.format(tmp=tmp) for a in argv] for k, argv in _COMMANDS.items()}
    # the FMU's C compiler is a stand-in that writes the (empty) library where cc would: what is
    # checked here is what rdht imports, which does not depend on what the compiler does in its
    # own process (the compiled FMU, simulated, is tests/export's)
    cc = shlex.join(["sh", "-c", 'while [ "$1" != -o ]; do shift; done; : > "$2"'])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path), "CC": cc}
    out = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", _SCRIPT, json.dumps(commands)],
        capture_output=True,
        text=True,
        check=True,
        env=env,
    )
    printed = json.loads(out.stdout)
    results = printed["commands"]
    names, by_end = set(), {}
    current = None
    for line in out.stderr.splitlines():
        if line.startswith(_MARK):
            if current is not None:
                by_end[current] = set(names)
            current = line[len(_MARK) :]
        elif line.startswith("import time:") and line.count("|") == 2:
            names.add(line.rsplit("|", 1)[1].strip().split(".")[0])
    assert current == "end" and set(by_end) == set(commands), out.stderr[-2000:]
    return {k: (by_end[k], results[k]["rc"], results[k]["stdout"]) for k in commands}, tmp, printed["runtime"]


@pytest.mark.parametrize("variant", ["text", "json", "filtered_smith", "save"])
def test_rdht_tune_imports_neither_scipy_nor_numba(imports, variant):
    by_command, _, _ = imports
    names, rc, stdout = by_command[f"tune:{variant}"]
    assert rc == 0
    assert "rdht" in names and "numpy" in names  # the check sees the imports at all
    assert not names & set(HEAVY), f"rdht tune imported {sorted(names & set(HEAVY))}"
    if variant in ("json", "filtered_smith"):
        want = "filtered_smith" if variant == "filtered_smith" else "smith"
        assert json.loads(stdout)["structure"] == want
    elif variant == "text":
        assert "delay-free loop C*P_p0: phase margin" in stdout


@pytest.mark.parametrize("target", ["c", "st", "fmu"])
def test_rdht_export_imports_neither_scipy_nor_numba(imports, target):
    """Export reads ctl.json and generates code from the coefficients: no compiled kernel."""
    by_command, tmp, _ = imports
    assert by_command["export:ctl"][1] == 0
    names, rc, _ = by_command[f"export:{target}"]
    assert rc == 0
    assert "rdht" in names and "numpy" in names
    assert not names & set(HEAVY), f"rdht export imported {sorted(names & set(HEAVY))}"
    assert any((tmp / f"out_{target}").iterdir())


def test_a_controller_that_runs_still_loads_numba_and_its_kernel(imports):
    """The lazy kernel is only lazy for design: the runtime controller compiles (or loads from
    numba's cache) before its first step, as before (in the fixture's fresh process, after the
    commands, which imported no numba)."""
    *_, runtime = imports
    assert runtime == [False, True, 1]


def _exact_step(num, den, n):
    """Unit-step response of num/den (ascending q) by the difference equation in 40-digit
    arithmetic, from the same float coefficients: the reference both float methods approach."""
    import mpmath

    with mpmath.workdps(40):
        b = [mpmath.mpf(float(x)) for x in num]
        a = [mpmath.mpf(float(x)) for x in den]
        y = []
        for k in range(n):
            acc = mpmath.fsum(b[: k + 1])  # sum_j b_j x[k - j] with x = 1
            acc -= mpmath.fsum(a[j] * y[k - j] for j in range(1, min(k + 1, len(a))))
            y.append(acc / a[0])
        return np.array([float(v) for v in y])


@pytest.mark.parametrize("structure", ["smith", "filtered_smith"])
@pytest.mark.parametrize(
    "plant", [PlantModel(32.77, 0.0889, 2.59e-3), PlantModel(30.0, 0.02, 5e-3), PlantModel(20.0, 0.3, 1e-3)]
)
def test_the_fft_step_response_agrees_with_lfilter(plant, structure):
    """summarize's disturbance step (LoopTransfer.step_response, numpy FFT) against scipy's
    lfilter (LoopTransfer.simulate) and against the exact response of the same coefficients."""
    pid = tune_discrete(plant, min(25.0, 0.75 * plant.freq_hz), 0.7071, 1e-3)
    filt = structures.filter_for(structure, plant, pid)
    lt = structures.loop_transfer(pid, filt, plant.discretize(1e-3), *structures.plant_q(plant, 1e-3))
    n = 1503
    fft = lt.step_response("disturbance", n)
    ref = lt.simulate("disturbance", np.ones(n))
    exact = _exact_step(*lt.disturbance, n)
    scale = np.max(np.abs(exact))
    # the loop's polynomials carry the design's near pole-zero cancellations next to poles of
    # modulus ~0.96-0.996, and filtered_smith's F adds a double pair (D^2) beside the plant's
    # double pair: the response of these float coefficients moves by up to ~2e-5 of its scale
    # between two float evaluation orders (measured: lfilter is off the exact one by up to 8e-6,
    # the FFT by up to 2e-5, on the zeta 0.3 plant; 1e-7 / 5e-7 for smith), far below the
    # report's 0.01 Nm and 1 ms
    assert np.max(np.abs(fft - exact)) < 1e-4 * scale
    assert np.max(np.abs(fft - ref)) < 1e-4 * scale
    # what the report prints is the same
    assert round(float(np.max(np.abs(fft))), 2) == round(float(np.max(np.abs(ref))), 2)


def test_step_response_falls_back_to_lfilter_for_an_unstable_loop():
    lt = structures.LoopTransfer(
        setpoint=(np.array([1.0]), np.array([1.0, -1.01])),  # pole at z = 1.01
        disturbance=(np.array([1.0]), np.array([1.0])),
        setpoint_command=(np.array([1.0]), np.array([1.0])),
        disturbance_command=(np.array([1.0]), np.array([1.0])),
    )
    y = lt.step_response("setpoint", 200)
    assert np.array_equal(y, lt.simulate("setpoint", np.ones(200)))
    assert y[-1] > 100.0  # the growing response, not an aliased one


def test_the_grid_searchs_vectorized_sampled_response_is_the_plants_own():
    """rdht.ident.fit.response over many models at once (the fit's grid search) computes what
    DiscretePlant.frequency_response computes model by model, delays across whole samples."""
    from rdht.ident.fit import response
    from rdht.model.plant import DiscretePlant

    f = np.linspace(1.0, 80.0, 160)
    fn, zeta, tau = np.meshgrid(np.geomspace(0.25, 450.0, 9), np.geomspace(0.004, 8.0, 5), [0.0, 1.5e-3, 3.1e-3])
    fn, zeta, tau = (a.ravel()[:, None] for a in (fn, zeta, tau))
    many = response(f, fn, zeta, tau, 1.0, "sampled", 1e-3)
    one_by_one = np.array(
        [
            DiscretePlant.from_plant(PlantModel(a, b, c, 1.0), 1e-3).frequency_response(f)
            for a, b, c in zip(fn.ravel(), zeta.ravel(), tau.ravel(), strict=True)
        ]
    )
    # the same operations in the same order (bit-identical on the machines measured); 1e-13
    # leaves room for a SIMD loop that rounds a complex product differently elsewhere
    np.testing.assert_allclose(many, one_by_one, rtol=1e-13, atol=0)
    assert response(f, 32.0, 0.08, 3.1e-3, 1.0, "sampled", 1e-3).shape == f.shape
