"""Write ``tests/module_costs.txt``: the seconds of test time of each test module, from which the
suite's xdist workers take the heaviest modules first (``tests/module_schedule.py``), and which
modules need no numba-compiled code (marked ``nojit``: taken first while the cache is filled).

The seconds are pytest's ``--durations=0`` listing (setup, call and teardown of every test)
summed per module, from one run of the suite in one process (``-n 0``: no second worker
competing for the cores, so the costs compare the modules with one another). Modules below
``--min-seconds`` are left out (they cost 0 to the schedule; they fill the gaps at the end).
The same run, with :class:`JitProbe` as a plugin, records which modules call a compiled
function or start a process (which might); the others are marked ``nojit``.

    python benchmarks/suite_costs.py                      # runs the suite (-n 0) and writes
    python benchmarks/suite_costs.py --from listing.txt   # from a saved --durations=0 output
                                                          # (no nojit marks)
"""

from __future__ import annotations

import argparse
import json
import multiprocessing.process
import os
import re
import subprocess
import sys
import tempfile
from collections import defaultdict

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(ROOT, "tests", "module_costs.txt")
_LINE = re.compile(r"^\s*(\d+(?:\.\d+)?)s\s+(?:setup|call|teardown)\s+(\S+)")
HEADER = """\
# Seconds of test time per test module (setup + call + teardown, pytest --durations=0),
# heaviest first. The xdist workers take the modules in this order (tests/module_schedule.py);
# a module not listed costs 0. "nojit": calls no numba-compiled function and starts no process
# (taken first while numba's cache is being filled). Written by: python benchmarks/suite_costs.py
"""
_PROBE_ENV = "RDHT_JIT_PROBE_OUT"


class JitProbe:
    """A pytest plugin (``-p suite_costs``, with ``RDHT_JIT_PROBE_OUT`` naming a file): records
    which test modules call a numba-compiled function or start a process, and writes their paths
    to that file (JSON) at the end of the session.

    numba's dispatcher reaches its ``_compile_for_args`` only for types it holds no code for, so
    in one process only the first module to call a function would be seen. At each new module
    the probe therefore drops the code of every function compiled or loaded since the last one
    (``_reset_overloads``): the next call, from any module, is seen again, and loads the code
    from numba's on-disk cache (every rdht function has ``cache=True``), which the run's first
    compilation filled."""

    def __init__(self, out: str):
        from numba.core.dispatcher import Dispatcher

        self.out, self.module, self.touched, self.loaded = out, None, set(), []
        probe = self
        compile_for_args, popen_init = Dispatcher._compile_for_args, subprocess.Popen.__init__
        start = multiprocessing.process.BaseProcess.start

        def _compile_for_args(dispatcher, *args, **kws):
            probe.touch()
            probe.loaded.append(dispatcher)
            return compile_for_args(dispatcher, *args, **kws)

        def _popen_init(popen, *args, **kws):
            probe.touch()
            return popen_init(popen, *args, **kws)

        def _start(process):
            probe.touch()
            return start(process)

        Dispatcher._compile_for_args = _compile_for_args
        subprocess.Popen.__init__ = _popen_init
        multiprocessing.process.BaseProcess.start = _start

    def touch(self) -> None:
        """The module whose test runs needs the compiled code (or might, in its process)."""
        if self.module is not None:
            self.touched.add(self.module)

    @pytest.hookimpl(wrapper=True)
    def pytest_runtest_protocol(self, item, nextitem):
        """Set the module the test belongs to (its fixtures' set-up and tear-down included);
        at a new module, drop the code loaded so far."""
        module = item.nodeid.split("::", 1)[0]
        if module != self.module:
            for dispatcher in self.loaded:
                dispatcher._reset_overloads()
            self.loaded.clear()
        self.module = module
        try:
            return (yield)
        finally:
            if nextitem is None or nextitem.nodeid.split("::", 1)[0] != module:
                self.module = None

    def pytest_sessionfinish(self, session):
        """Write the touched modules."""
        with open(self.out, "w") as fh:
            json.dump(sorted(self.touched), fh)


def pytest_configure(config):
    """As a plugin (``-p suite_costs``): register :class:`JitProbe` when asked to."""
    if os.environ.get(_PROBE_ENV):
        config.pluginmanager.register(JitProbe(os.environ[_PROBE_ENV]), "jit-probe")


def module_seconds(listing: str) -> dict[str, float]:
    """Seconds per module path from the ``--durations=0`` lines of pytest's output."""
    out: dict[str, float] = defaultdict(float)
    for line in listing.splitlines():
        m = _LINE.match(line)
        if m:
            out[m.group(2).split("::", 1)[0]] += float(m.group(1))
    return dict(out)


def costs_text(seconds: dict[str, float], min_seconds: float, no_jit: frozenset[str] = frozenset()) -> str:
    """The costs file: ``SECONDS PATH`` lines, heaviest first, at or above ``min_seconds``, the
    modules of ``no_jit`` marked ``nojit``."""
    rows = sorted(((s, m) for m, s in seconds.items() if s >= min_seconds), key=lambda r: (-r[0], r[1]))
    return HEADER + "".join(f"{s:.2f} {m}{' nojit' if m in no_jit else ''}\n" for s, m in rows)


def run_listing() -> tuple[str, set[str]]:
    """The suite in one process with every duration listed, :class:`JitProbe` watching: its
    output, and the modules that called compiled code or started a process."""
    argv = [sys.executable, "-m", "pytest", "-q", "-n", "0", "-p", "no:cacheprovider", "-p", "suite_costs"]
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "touched.json")
        path = os.pathsep.join(
            p for p in (os.path.dirname(os.path.abspath(__file__)), os.environ.get("PYTHONPATH")) if p
        )
        env = {**os.environ, "PYTHONPATH": path, _PROBE_ENV: out}
        proc = subprocess.run([*argv, "--durations=0"], cwd=ROOT, env=env, capture_output=True, text=True, check=False)
        if proc.returncode not in (0, 1):  # 1: some test failed, its time still counts
            raise SystemExit(f"pytest exited with {proc.returncode}: {proc.stderr[-2000:]}")
        with open(out) as fh:
            return proc.stdout, set(json.load(fh))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--from", dest="listing", help="a saved pytest --durations=0 output instead of a run")
    ap.add_argument("--min-seconds", type=float, default=0.5, help="leave out cheaper modules (default 0.5)")
    ap.add_argument("--out", default=OUT, help="where to write (default tests/module_costs.txt)")
    a = ap.parse_args()
    if a.listing:
        with open(a.listing) as fh:
            listing, touched = fh.read(), None
    else:
        listing, touched = run_listing()
    seconds = module_seconds(listing)
    if not seconds:
        raise SystemExit("no --durations=0 lines in the listing")
    no_jit = frozenset() if touched is None else frozenset(seconds) - touched
    tmp = f"{a.out}.{os.getpid()}.tmp"
    with open(tmp, "w") as fh:
        fh.write(costs_text(seconds, a.min_seconds, no_jit))
    os.replace(tmp, a.out)
    listed = [m for m, s in seconds.items() if s >= a.min_seconds]
    print(f"{a.out}: {len(listed)} modules, {sum(m in no_jit for m in listed)} nojit")


if __name__ == "__main__":
    main()
