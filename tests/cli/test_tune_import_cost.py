"""What ``rdht tune`` imports (structurally: no timing here; the wall times are
benchmarks/bench_tune.py's), and the scipy-free computations that let it import neither scipy
nor numba agree with the scipy ones they replace on that path."""

from __future__ import annotations

import json
import os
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


def _imported(argv) -> tuple[set[str], subprocess.CompletedProcess]:
    """Top-level names of every module a fresh ``python -X importtime ARGV`` process imports
    (importtime lists each module once, when it is first imported), and the process."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    out = subprocess.run(
        [sys.executable, "-X", "importtime", *argv], capture_output=True, text=True, check=True, env=env
    )
    names = set()
    for line in out.stderr.splitlines():
        if line.startswith("import time:") and line.count("|") == 2:
            names.add(line.rsplit("|", 1)[1].strip().split(".")[0])
    return names, out


@pytest.mark.parametrize(
    "extra",
    [[], ["--json"], ["--structure", "filtered_smith", "--json"], ["--save", "CTL"]],
    ids=["text", "json", "filtered_smith", "save"],
)
def test_rdht_tune_imports_neither_scipy_nor_numba(tmp_path, extra):
    extra = [str(tmp_path / "ctl.json") if a == "CTL" else a for a in extra]
    names, out = _imported(["-m", "rdht", "tune", *TUNE, *extra])
    assert "rdht" in names and "numpy" in names  # the check sees the imports at all
    assert not names & set(HEAVY), f"rdht tune imported {sorted(names & set(HEAVY))}"
    if "--json" in extra:
        want = extra[extra.index("--structure") + 1] if "--structure" in extra else "smith"
        assert json.loads(out.stdout)["structure"] == want
    else:
        assert "delay-free loop C*P_p0: phase margin" in out.stdout


@pytest.mark.parametrize("target", ["c", "st", "fmu"])
def test_rdht_export_imports_neither_scipy_nor_numba(tmp_path, target):
    """Export reads ctl.json and generates code from the coefficients: no compiled kernel."""
    ctl = tmp_path / "ctl.json"
    subprocess.run(
        [sys.executable, "-m", "rdht", "tune", *TUNE, "--structure", "filtered_smith", "--save", str(ctl)],
        check=True,
        capture_output=True,
        env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)},
    )
    names, _ = _imported(["-m", "rdht", "export", str(ctl), "--target", target, "--out", str(tmp_path / "out")])
    assert "rdht" in names and "numpy" in names
    assert not names & set(HEAVY), f"rdht export imported {sorted(names & set(HEAVY))}"
    assert any((tmp_path / "out").iterdir())


def test_a_controller_that_runs_still_loads_numba_and_its_kernel():
    """The lazy kernel is only lazy for design: the runtime controller compiles (or loads from
    numba's cache) before its first step, as before."""
    code = (
        "import sys\n"
        "from rdht.control.controller import TorqueController\n"
        "from rdht.model.plant import PlantModel\n"
        "p = PlantModel.from_table1(150)\n"
        "TorqueController.design(p, 25.0, 0.7071, design_only=True)\n"
        "print('numba' in sys.modules)\n"
        "c = TorqueController.design(p, 25.0, 0.7071)\n"
        "from rdht.control import kernel\n"
        "print('numba' in sys.modules, len(kernel.step.signatures))\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    assert out.stdout.split("\n")[:2] == ["False", "True 1"]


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
