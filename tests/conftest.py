import contextlib
import gc
import glob
import importlib.metadata
import json
import math
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time

# One BLAS thread per process, set before numpy is first imported (here, for the controller, the
# xdist workers it starts and every subprocess of a test): xdist already runs one worker per
# core, and a second BLAS thread per worker only oversubscribes the cores (the eigenvalue
# problems of the stability tests slow down many times over on a busy machine).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

# A machine that sets PYTHONDONTWRITEBYTECODE makes every process of a run (each xdist worker,
# the numba warm-up, each console-script subprocess of a test) compile src/ from source again,
# and pytest rewrite the assertions of every test module again, in every process of every run.
# The suite writes bytecode as a default Python does, which is sound: a cached file is used only
# while its source's mtime and size match the stamp it was written with (pytest's rewritten
# modules likewise, under a pytest-specific name), each is written to a temporary name and
# renamed (processes writing one side by side are safe), a failed write is ignored (a read-only
# install), and it goes only into __pycache__ folders beside imported modules (src/, tests/,
# which git ignores; no test imports a module from its tmp_path). Set here, before rdht and the
# test modules are imported, and removed from the environment every later process inherits.
sys.dont_write_bytecode = False
os.environ.pop("PYTHONDONTWRITEBYTECODE", None)

import module_schedule  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402

from rdht.ident import excitation  # noqa: E402
from rdht.model.plant import PlantModel  # noqa: E402

# Several tests stop real processes with SIGINT, as a user's Ctrl-C does. A suite started in the
# background of a non-interactive shell (or under nohup) inherits SIGINT ignored, and an ignored
# signal stays ignored across exec: every child would then ignore the Ctrl-C under test. A handler
# (not SIG_IGN) here makes each child start with the default disposition, as in a terminal.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

settings.register_profile("ci", max_examples=60, deadline=None, derandomize=True)
settings.load_profile("ci")

ZETA_T = math.sqrt(2.0) / 2.0

#: short runs through every numba-compiled entry point, in two parts compiled by two processes
#: side by side (the controller kernel and its reset and prime taps with the closed-loop
#: simulator; the twin's batch run, open and closed loop, with side A alone and with both sides,
#: and its per-sample sense/advance), so that each is compiled into numba's on-disk cache once
_WARM_NUMBA = (
    """
import numpy as np
from rdht.control import analysis
from rdht.control.controller import TorqueController
from rdht.model.plant import PlantModel

plant = PlantModel.from_table1(150)
ctl = TorqueController.design(plant, 25.0, 0.7071)
ctl.step(1.0, 0.0)
ctl.reset()
ctl.prime(0.5)
analysis.simulate_loop(ctl, plant, np.ones(50))
""",
    """
import numpy as np
from rdht.control.controller import TorqueController
from rdht.model.plant import PlantModel
from rdht.twin.bench import Bench, clamped
from rdht.twin.live import LiveTwin

ctl = TorqueController.design(PlantModel.from_table1(150), 25.0, 0.7071, design_only=True)
bench = Bench.with_hose(1.5, noise=False)
bench.chirp(0.0, 100.0, 0.05, 0.5)
bench.run(clamped(bench.params), controller=ctl, setpoint=np.ones(50), settle_s=0.01)
noisy = Bench.with_hose(1.5)  # the noise drawn inside the compiled loop: physics.run_drawing
noisy.run(clamped(noisy.params), controller=ctl, setpoint=np.ones(50), settle_s=0.01)
noisy.run(clamped(noisy.params), commands=np.ones(50), settle_s=0.01)
# into the pressure floor (14.6 Nm): the loop with both sides, from the tick where they part
bench.run(clamped(bench.params), commands=np.full(100, 19.0), settle_s=0.01)
noisy.run(clamped(noisy.params), commands=np.full(100, 19.0), settle_s=0.01)
LiveTwin(settle_s=0.01).tick(0.0)
""",
)


def _package_copies() -> list[pathlib.Path]:
    """The source folders of the rdht copies the suite runs: src/ (imported in process) and the
    installed distribution (run by the console-script tests), when that is a separate copy.

    Every distribution named rdht on the path is looked at: an install from this tree leaves
    its egg-info in src/, which is found first and locates src/ itself."""
    src = pathlib.Path(__file__).resolve().parents[1] / "src"
    copies = [src]
    for dist in importlib.metadata.distributions(name="rdht"):
        installed = pathlib.Path(dist.locate_file("rdht/__init__.py"))
        root = installed.resolve().parents[1] if installed.is_file() else None
        if root is not None and root not in copies and installed.resolve().parent != (src / "rdht").resolve():
            copies.append(root)
    return copies


def _same_sources(root: pathlib.Path, other: pathlib.Path) -> bool:
    """Whether the package under ``other`` holds exactly the Python sources of the one under
    ``root`` (a non-editable install of this tree: its numba cache can be this tree's)."""
    mine = {p.relative_to(root) for p in (root / "rdht").rglob("*.py")}
    theirs = {p.relative_to(other) for p in (other / "rdht").rglob("*.py")}
    return mine == theirs and all((root / p).read_bytes() == (other / p).read_bytes() for p in mine)


def _share_numba_cache(root: pathlib.Path, other: pathlib.Path) -> None:
    """Copy numba's cache files beside the package under ``root`` to the same places under
    ``other``, whose sources are the same bytes.

    numba names a cache entry by module, function and line, and keys it by the sha256 of the
    module's source and the function's bytecode, not by the file's path: an entry compiled for
    one copy is valid for the other, and one that is not is recompiled on demand. The index goes
    last and by rename, so a reader never sees an index naming data not yet copied."""
    for index in (root / "rdht").rglob("__pycache__/*.nbi"):
        target = other / index.parent.relative_to(root)
        dest = target / index.name
        if dest.is_file() and dest.read_bytes() == index.read_bytes():
            continue
        target.mkdir(exist_ok=True)
        base = index.name.removesuffix(".nbi")
        for f in [*index.parent.glob(f"{glob.escape(base)}.*.nbc"), index]:
            part = target / f"{f.name}.{os.getpid()}.part"
            shutil.copyfile(f, part)
            os.replace(part, target / f.name)


_WARM_STAMP = "numba-warm-up.json"


def _cache_state(root: pathlib.Path) -> str:
    """What numba's on-disk cache beside the package under ``root`` was made from and holds:
    the interpreter, numba's version, the ``NUMBA_*`` settings, and the modification time and
    size of every source and every cache file of the package (as JSON).

    numba keys a cache entry by its module's source stamp (modification time and size) and
    writes an index file when it adds one: while this state is the one a completed warm-up left,
    the warm-up's functions are in the cache, and compiling them again would only load them."""
    pkg = root / "rdht"
    files = sorted(p for p in pkg.rglob("*") if p.suffix in (".py", ".nbi", ".nbc") and p.is_file())
    state = {
        "python": sys.version,
        "executable": sys.executable,
        "numba": importlib.metadata.version("numba"),
        "env": sorted((k, v) for k, v in os.environ.items() if k.startswith("NUMBA_")),
        "files": [[str(p.relative_to(pkg)), p.stat().st_mtime_ns, p.stat().st_size] for p in files],
    }
    return json.dumps(state, sort_keys=True)


def _stamp_path(root: pathlib.Path) -> pathlib.Path:
    return root / "rdht" / "__pycache__" / _WARM_STAMP


def _is_warm(root: pathlib.Path) -> bool:
    """Whether a completed warm-up left the cache of ``root`` as it is now (never with
    ``NUMBA_CACHE_DIR``: the cache is then elsewhere, and not looked at)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return False
    try:
        return _stamp_path(root).read_text() == _cache_state(root)
    except OSError:
        return False


def _stamp_warm(root: pathlib.Path) -> None:
    """Record the state a completed warm-up of ``root`` left (to a temporary name, renamed)."""
    path = _stamp_path(root)
    part = path.with_name(f"{path.name}.{os.getpid()}.part")
    with contextlib.suppress(OSError):  # a read-only tree: the next session warms up again
        part.write_text(_cache_state(root))
        os.replace(part, path)


#: set by the process that starts a warm-up, for the xdist workers it starts: the file the warm-up
#: writes when it is over (numba's cache then holds what it compiled, or the tests compile on
#: demand); read and removed from the environment at import, so that no test's process inherits it
_WARM_ENV = "RDHT_TEST_NUMBA_WARM_UP_DONE"
_WARMING_MARKER = os.environ.pop(_WARM_ENV, None)


class _NumbaWarmUp:
    """The warm-up's processes, started before the tests are collected (see
    :func:`pytest_sessionstart`) and awaited by a thread, which then writes ``marker``. A copy
    whose cache is as a completed warm-up of the same sources left it is not warmed up again."""

    def __init__(self):
        self.cwd = tempfile.TemporaryDirectory()  # a neutral folder: no src/ on the path by accident
        self.marker = pathlib.Path(self.cwd.name) / "done"
        self.procs: list[subprocess.Popen] = []
        self.shared: list[tuple[pathlib.Path, pathlib.Path]] = []
        copies = _package_copies()
        warm = copies[:1]
        for other in copies[1:]:
            if os.environ.get("NUMBA_CACHE_DIR") or not _same_sources(copies[0], other):
                warm.append(other)  # its cache is elsewhere or not the same code: compiled itself
            else:
                self.shared.append((copies[0], other))
        self.warmed = [root for root in warm if not _is_warm(root)]
        for root in self.warmed:
            env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])}
            for code in _WARM_NUMBA:
                self.procs.append(
                    subprocess.Popen(
                        [sys.executable, "-c", code],
                        cwd=self.cwd.name,
                        env=env,
                        stdout=subprocess.DEVNULL,
                        stderr=subprocess.DEVNULL,
                    )
                )
        self.thread = threading.Thread(target=self._finish, name="numba-warm-up", daemon=True)
        if self.procs:
            self.thread.start()
        else:
            self._finish()

    def _finish(self, timeout_s: float = 600.0) -> None:
        """Wait for every process (killed after ``timeout_s``), share the cache, write the marker."""
        try:
            for proc in self.procs:
                try:
                    proc.wait(timeout=timeout_s)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
            if all(proc.returncode == 0 for proc in self.procs):
                for root in self.warmed:
                    _stamp_warm(root)
                for root, other in self.shared:
                    with contextlib.suppress(OSError):  # a read-only install: its tests compile on demand
                        _share_numba_cache(root, other)
        finally:  # whatever went wrong, the workers' gates open (they would otherwise wait it out)
            self.marker.touch()

    def close(self) -> None:
        """Wait for the thread, then remove the neutral folder (and the marker in it)."""
        if self.thread.is_alive():
            self.thread.join()
        self.cwd.cleanup()


class _CompileGate:
    """Holds back every numba compilation (or load from the cache) and every process start in this
    process until the file ``marker`` exists, then gets out of the way.

    numba's dispatcher calls its ``_compile_for_args`` whenever a compiled function is called with
    types it holds no machine code for; a call it holds code for never reaches the gate. So a test
    that calls no compiled function runs while the warm-up compiles, and one that does waits there,
    for the cache the warm-up fills, instead of compiling the same functions beside it; a process a
    test starts (a console script, a worker of the adaptation) might compile, and waits likewise
    before it starts. Waiting is all the gate does: past it, everything runs exactly as without it."""

    def __init__(self, marker: str, timeout_s: float = 600.0):
        import multiprocessing.process

        from numba.core.dispatcher import Dispatcher

        self.marker, self.timeout_s, self.lock, self.open = pathlib.Path(marker), timeout_s, threading.Lock(), False
        self.held = [
            (Dispatcher, "_compile_for_args"),
            (subprocess.Popen, "__init__"),
            (multiprocessing.process.BaseProcess, "start"),
        ]
        self.saved = [(owner, name, vars(owner).get(name), getattr(owner, name)) for owner, name in self.held]
        for owner, name, _, original in self.saved:
            setattr(owner, name, self._holding(original))

    def _holding(self, original):
        def held(*args, **kws):
            self.wait()
            return original(*args, **kws)

        return held

    def wait(self) -> None:
        """Poll for the marker (given up after ``timeout_s``), then restore what was held."""
        with self.lock:
            if self.open:
                return
            end = time.monotonic() + self.timeout_s
            while not self.marker.exists() and time.monotonic() < end:
                time.sleep(0.01)
            for owner, name, own, _ in self.saved:
                if own is None:
                    delattr(owner, name)  # inherited: the base class's again
                else:
                    setattr(owner, name, own)
            self.open = True


_WARM_UP: list[_NumbaWarmUp] = []
_GATE: list[_CompileGate] = []
if _WARMING_MARKER is not None and not pathlib.Path(_WARMING_MARKER).exists():
    _GATE.append(_CompileGate(_WARMING_MARKER))  # an xdist worker of a session that warms up


def pytest_sessionstart(session):
    """Fill numba's on-disk cache, for each copy of the package, while the tests are collected
    and the first of them run.

    On a fresh clone the cache is empty: each xdist worker, and the first console-script
    subprocesses, would otherwise compile the same functions at the same time. Here the
    controller process (or the only process without xdist) starts the compilation of src/ in
    two subprocesses and returns; the workers collect meanwhile, take the modules that call no
    compiled code first (:mod:`module_schedule`), and hold back the first compilation of each
    process until the warm-up is over (:class:`_CompileGate`). The installed copy, when it is
    the same code, gets src/'s cache files (:func:`_share_numba_cache`); a different copy is
    compiled beside src/. A cache a completed warm-up filled, of the same sources, interpreter
    and numba, is not warmed up again (:func:`_cache_state`): that would cost the processes their
    imports and the collection half the cores. A failure here fails no test: the tests compile
    on demand as before, and report any real error themselves.
    """
    config = session.config
    if hasattr(config, "workerinput") or config.option.collectonly or os.environ.get("NUMBA_DISABLE_JIT") == "1":
        return
    warm_up = _NumbaWarmUp()
    _WARM_UP.append(warm_up)
    if not warm_up.procs:
        return
    if config.pluginmanager.getplugin("dsession") is not None:
        os.environ[_WARM_ENV] = str(warm_up.marker)  # for the workers xdist starts next
    else:
        _GATE.append(_CompileGate(str(warm_up.marker)))  # the tests of this process


def _await_warm_up() -> None:
    while _WARM_UP:
        _WARM_UP.pop().close()


def pytest_collection_finish(session):
    """The tests are collected (in each xdist worker, or the only process): what collection left
    alive is moved out of the garbage collector's sight.

    Everything alive now (the imported modules, the test items and their parameters) lives
    until the session ends, so the collector only re-traverses it: a full collection of that
    heap (numpy, scipy, numba, matplotlib, ...) is a noticeable pause, paid at every automatic
    full collection during the tests and five times over at pytest's exit. The garbage is
    collected first, so only live objects are frozen; objects created later are collected as
    before."""
    gc.collect()
    gc.freeze()


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(session, config, items):
    """In an xdist worker: the modules in the order the workers are to take them, heaviest
    first (:mod:`module_schedule`; xdist hands the units out in this order under
    ``--no-loadscope-reorder``), those marked ``nojit`` first while the warm-up runs. Every worker
    orders the same collection the same way (each knows of the warm-up from the environment it
    was started with, not from its progress), so their collections stay identical. Without xdist
    the order of collection is kept. First among the hooks, so that an order asked for on the
    command line (``--failed-first``) still applies."""
    if not hasattr(config, "workerinput"):
        return
    first = module_schedule.read_no_jit() if _WARMING_MARKER is not None else frozenset()
    order = module_schedule.heaviest_first([item.nodeid for item in items], module_schedule.read_costs(), first)
    items[:] = [items[i] for i in order]


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_node_collection_finished(node, ids):
    """With xdist: the workers are started, and have the warm-up's marker from their environment."""
    os.environ.pop(_WARM_ENV, None)


def pytest_sessionfinish(session):
    """The session waits for its warm-up (a session shorter than the compilation too)."""
    _await_warm_up()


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


def plant_file(convention="sampled"):
    """A plant.json's contents (:class:`rdht.model.plantfile.PlantFile`) for Table I's 150 cm
    plant with a 3.25 ms delay in ``convention``, sampled at 1 kHz, with a good fit."""
    from rdht.model.plantfile import PlantFile

    return PlantFile(
        plant=PlantModel(32.02, 0.0831, 3.25e-3),
        convention=convention,
        sample_period_s=1e-3,
        std={"freq_hz": 0.01, "zeta": 1e-4, "delay_s": 1e-6, "gain": 1e-3},
        fit={"band_hz": [1.0, 100.0], "residual_std": 0.01, "fit_quality": "good", "reasons": [], "n_points": 1000},
        source={"path": "log.csv", "input": "T_d", "output": "T_p", "sha256": "0" * 64},
    )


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
