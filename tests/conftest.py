import importlib.metadata
import math
import os
import pathlib
import signal
import subprocess
import sys
import tempfile

import numpy as np
import pytest
from hypothesis import settings

from rdht.ident import excitation
from rdht.model.plant import PlantModel

# Several tests stop real processes with SIGINT, as a user's Ctrl-C does. A suite started in the
# background of a non-interactive shell (or under nohup) inherits SIGINT ignored, and an ignored
# signal stays ignored across exec: every child would then ignore the Ctrl-C under test. A handler
# (not SIG_IGN) here makes each child start with the default disposition, as in a terminal.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

settings.register_profile("ci", max_examples=60, deadline=None, derandomize=True)
settings.load_profile("ci")

ZETA_T = math.sqrt(2.0) / 2.0

#: one short run through every numba-compiled entry point (the controller kernel and its reset,
#: prime and delay taps, the closed-loop simulator, the twin's batch run, open and closed loop,
#: and its per-sample sense/advance), so that each is compiled into numba's on-disk cache once
_WARM_NUMBA = """
import numpy as np
from rdht.control import analysis
from rdht.control.controller import TorqueController
from rdht.model.plant import PlantModel
from rdht.twin.bench import Bench, clamped
from rdht.twin.live import LiveTwin

plant = PlantModel.from_table1(150)
ctl = TorqueController.design(plant, 25.0, 0.7071)
ctl.step(1.0, 0.0)
ctl.reset()
ctl.prime(0.5)
analysis.simulate_loop(ctl, plant, np.ones(50))
bench = Bench.with_hose(1.5, noise=False)
bench.chirp(0.0, 100.0, 0.05, 0.5)
bench.run(clamped(bench.params), controller=ctl, setpoint=np.ones(50), settle_s=0.01)
LiveTwin(settle_s=0.01).tick(0.0)
"""


def _package_copies() -> list[pathlib.Path]:
    """The source folders of the rdht copies the suite runs: src/ (imported in process) and the
    installed distribution (run by the console-script tests), when that is a separate copy."""
    src = pathlib.Path(__file__).resolve().parents[1] / "src"
    copies = [src]
    try:
        installed = pathlib.Path(importlib.metadata.distribution("rdht").locate_file("rdht/__init__.py"))
    except importlib.metadata.PackageNotFoundError:
        return copies
    if installed.is_file() and installed.resolve().parent != (src / "rdht").resolve():
        copies.append(installed.resolve().parents[1])
    return copies


#: the on-disk cache index of each compiled entry point, beside its module (numba's default place)
_NUMBA_INDEXES = (
    "control/__pycache__/_kernel_generated.step-*.nbi",
    "control/__pycache__/_kernel_generated.reset-*.nbi",
    "control/__pycache__/_kernel_generated.prime-*.nbi",
    "control/__pycache__/kernel._delay_taps-*.nbi",
    "control/__pycache__/analysis._closed_loop-*.nbi",
    "twin/__pycache__/physics.run-*.nbi",
    "twin/__pycache__/physics.sense-*.nbi",
)


def _cache_filled(root: pathlib.Path) -> bool:
    """Whether numba's cache beside the copy under ``root`` holds every entry point (a stale entry
    is recompiled on demand, as without the warm-up)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return False  # elsewhere, under a name derived from the path: warm up, cheap when filled
    return all(any((root / "rdht").glob(pattern)) for pattern in _NUMBA_INDEXES)


def pytest_sessionstart(session):
    """Fill numba's on-disk cache once, for each copy of the package, before any test runs.

    On a fresh clone the cache is empty: each xdist worker, and the first console-script
    subprocesses, would otherwise compile the same functions at the same time. Here the
    controller process (or the only process without xdist) compiles each copy in a subprocess,
    the copies in parallel, and the workers start with a warm cache. A copy whose cache is
    already filled is skipped. A failure here fails no test: the tests compile on
    demand as before, and report any real error themselves.
    """
    config = session.config
    if hasattr(config, "workerinput") or config.option.collectonly or os.environ.get("NUMBA_DISABLE_JIT") == "1":
        return
    with tempfile.TemporaryDirectory() as cwd:  # a neutral folder: no src/ on the path by accident
        procs = []
        for root in (r for r in _package_copies() if not _cache_filled(r)):
            env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])}
            procs.append(
                subprocess.Popen(
                    [sys.executable, "-c", _WARM_NUMBA],
                    cwd=cwd,
                    env=env,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
            )
        for proc in procs:
            try:
                proc.wait(timeout=600)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


@pytest.fixture(scope="session")
def plant150():
    return PlantModel.from_table1(150)


@pytest.fixture(scope="session")
def chirp_log(tmp_path_factory):
    """A 20 s, 0.5 Nm chirp (0-100 Hz) through Table I's 150 cm plant with 0.07 Nm of seeded
    output noise, written as log.csv (t, T_d, T_p): ``(folder, excitation, output, path)``.
    Shared by every test that reads it; none may write into its folder."""
    d = tmp_path_factory.mktemp("logs")
    ex = excitation.chirp(0, 100, 20, 0.5)
    y = PlantModel.from_table1(150).discretize(1e-3).simulate(ex.value)
    y = y + np.random.default_rng(0).normal(size=y.size) * 0.07
    path = d / "log.csv"
    excitation.write_columns(path, {"t": ex.t_s, "T_d": ex.value, "T_p": y})
    return d, ex, y, path


def tune_argv(freq_hz="32.02", zeta="0.0831", delay_ms="3.75", target_freq_hz="25", target_zeta="0.7071") -> list:
    """``rdht tune`` with the model given as flags; by default Table I's 150 cm plant and the
    paper's target (25 Hz, 0.7071)."""
    return [
        "tune",
        "--freq-hz",
        str(freq_hz),
        "--zeta",
        str(zeta),
        "--delay-ms",
        str(delay_ms),
        "--target-freq-hz",
        str(target_freq_hz),
        "--target-zeta",
        str(target_zeta),
    ]


def ctl_as_version_1(d: dict) -> dict:
    """A version 2 ctl.json dict written as rdht 0.2 wrote it (version 1: no ``filter_2``, no
    ``structure_options``, no f2* coefficients)."""
    import copy

    v1 = copy.deepcopy(d)
    v1["version"] = 1
    del v1["filter_2"], v1["structure_options"]
    v1.pop("filter_source", None)  # version 2's mark of an F given explicitly: 0.2 wrote none
    for k in ("f2b0", "f2b1", "f2b2", "f2a1", "f2a2"):
        del v1["coefficients"][k]
    return v1


def one_line_error(capsys, needle: str) -> str:
    """The captured stderr, asserted to be one ``rdht: error:`` line holding ``needle`` and no
    traceback (how the CLI reports a user error)."""
    err = capsys.readouterr().err
    assert err.startswith("rdht: error:") and needle in err, err
    assert err.count("\n") == 1 and "Traceback" not in err
    return err
