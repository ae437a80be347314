"""Where the test suite's CPU time goes: the README's test command (``python -m pytest``) run under
py-spy, which samples every Python process of the run (the xdist workers, the numba warm-up, the
console scripts and emulators the tests start), then the samples summed by what they were
doing, by kind of process and by test module.

The suite is CPU-bound on this machine's two cores, so its wall time is at least its CPU time
over the cores: this is the measurement that says how far a target of wall time is from the work
the tests do. What py-spy does not see (the C compiler, cmake, Chromium) and idle cores are
the gap between the CPU seconds sampled here and the cores times the wall time, shown beside.

    pip install '.[test,profile]'
    python benchmarks/suite_profile.py --cold        # an empty numba cache, as on a fresh clone
    python benchmarks/suite_profile.py -- tests/twin # any pytest arguments after --

A sample is "numba (compiling, loading)" when numba's dispatcher, compiler or LLVM is on its
stack (on an empty cache mostly compiling; in a process that finds the cache filled, loading it
and numba's first-use set-up), "importing" when an import is, "matplotlib" when matplotlib is,
else "running" (the tests' own work, including the compiled code numba runs: py-spy sees it as
the Python frame that called it). py-spy samples each thread ``--rate`` times a second and keeps
the samples of threads that were running, so samples / rate is CPU seconds.
"""

from __future__ import annotations

import argparse
import collections
import os
import pathlib
import re
import shutil
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]

#: (category, whether a frame puts a sample in it), first match wins
CATEGORIES = (
    ("numba (compiling, loading)", lambda f: "numba/core/" in f or "llvmlite/" in f),
    ("importing", lambda f: "_find_and_load " in f),
    ("matplotlib", lambda f: "matplotlib/" in f),
)
_PROCESS = re.compile(r"^process (\d+):(.*)$", re.S)
_TEST_FILE = re.compile(r"\((test_\w+\.py):\d+\)")


def records(raw: str) -> list[tuple[list[str], int]]:
    """py-spy's raw output as (frames, samples) pairs. A record is ``frame;frame;... count`` on one
    line, except that a process's command line, which heads its stack as ``process PID:"cmd"``, may
    hold newlines: a record starts at each line that starts with ``process``."""
    out = []
    for rec in re.split(r"\n(?=process \d+:)", raw.strip()):
        if not rec.strip():
            continue
        stack, _, count = rec.rpartition(" ")
        out.append((stack.split(";"), int(count)))
    return out


def category(frames: list[str]) -> str:
    """What a sample was doing (:data:`CATEGORIES`, else ``running``)."""
    for name, hit in CATEGORIES:
        if any(hit(f) for f in frames):
            return name
    return "running"


def process_kind(frames: list[str]) -> tuple[str, str]:
    """(kind, pid) of the innermost process on a sample's stack: the pytest controller, an xdist
    worker (execnet's loop below it: its command line, ``-c "import sys;exec(...)"``, holds the
    separator of frames; see :func:`summarise` for its other threads), the numba warm-up (tests/conftest.py's scripts), a console script
    (``rdht <command>``), or another process a test started (its command's first 50 characters)."""
    at = [i for i, f in enumerate(frames) if _PROCESS.match(f)]
    if not at:
        return "?", "?"
    m = _PROCESS.match(frames[at[-1]])
    pid, cmd = m.group(1), m.group(2).replace("\\n", "\n")
    below = frames[at[-1] + 1 :]
    if len(at) == 1:
        kind = "pytest (controller)"
    elif any("execnet/" in f for f in below):
        kind = "xdist worker"
    elif "from rdht" in cmd and ("simulate_loop(" in cmd or "LiveTwin(settle_s" in cmd):
        kind = "numba warm-up"
    else:
        m = re.search(r"(?:-m rdht(?:\.cli)?|/bin/rdht) (\S+)", cmd)
        kind = f"rdht {m.group(1)}" if m else "other: " + " ".join(cmd.strip('"').split())[:50]
    return kind, pid


def test_module(frames: list[str]) -> str | None:
    """The test file whose code is on a sample's stack (outermost), or None (collection, the
    warm-up, a process of its own)."""
    for f in frames:
        m = _TEST_FILE.search(f)
        if m:
            return m.group(1)
    return None


def summarise(recs: list[tuple[list[str], int]], rate_hz: float) -> dict:
    """Seconds by category, by kind of process (with the number of processes), and by test
    module (with their categories)."""
    by_cat, by_kind, pids, by_test = collections.Counter(), collections.Counter(), collections.defaultdict(set), {}
    kinds = [process_kind(frames) for frames, _ in recs]
    # a worker's other threads (a test's server, a reader of a process's output) have no execnet
    # loop below them: a process is a worker when any of its samples shows it one
    workers = {pid for kind, pid in kinds if kind == "xdist worker"}
    for (frames, n), (kind, pid) in zip(recs, kinds, strict=True):
        c = category(frames)
        kind = "xdist worker" if pid in workers else kind
        by_cat[c] += n
        by_kind[kind] += n
        pids[kind].add(pid)
        t = test_module(frames)
        if t is not None:
            by_test.setdefault(t, collections.Counter())[c] += n
    s = 1.0 / rate_hz
    return {
        "total_s": sum(by_cat.values()) * s,
        "category_s": {k: v * s for k, v in by_cat.most_common()},
        "process_s": {k: (v * s, len(pids[k])) for k, v in by_kind.most_common()},
        "test_s": {
            k: (sum(c.values()) * s, {a: b * s for a, b in c.most_common()})
            for k, c in sorted(by_test.items(), key=lambda kv: -sum(kv[1].values()))
        },
    }


def clear_numba_cache() -> int:
    """Remove numba's cache files beside src/rdht and beside the installed rdht (a fresh clone's
    state); the number of files removed."""
    import importlib.util

    roots = {ROOT / "src" / "rdht"}
    spec = importlib.util.find_spec("rdht")
    if spec is not None and spec.origin:
        roots.add(pathlib.Path(spec.origin).parent)
    removed = 0
    for root in roots:
        for path in [*root.rglob("*.nbi"), *root.rglob("*.nbc")]:
            path.unlink()
            removed += 1
        warm = root / "__pycache__" / "numba-warm-up.json"  # the suite's record of a completed warm-up
        if warm.exists():
            warm.unlink()
    return removed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cold", action="store_true", help="empty numba's cache first (a fresh clone's state)")
    ap.add_argument("--rate", type=float, default=40.0, help="samples per CPU second and process (default 40)")
    ap.add_argument("--top", type=int, default=25, help="test modules listed (default 25)")
    ap.add_argument("pytest_args", nargs="*", help="arguments for pytest, after --")
    args = ap.parse_args()
    spy = shutil.which("py-spy")
    if spy is None:
        ap.error("py-spy is not installed: pip install '.[profile]'")
    if args.cold:
        print(f"numba cache emptied: {clear_numba_cache()} files")
    with tempfile.TemporaryDirectory() as tmp:
        raw = pathlib.Path(tmp) / "suite.raw"
        argv = [spy, "record", "--subprocesses", "--nonblocking", "--rate", f"{args.rate:g}", "--format", "raw"]
        argv += ["-o", str(raw), "--", sys.executable, "-m", "pytest", "-p", "no:cacheprovider", *args.pytest_args]
        t0 = time.perf_counter()
        proc = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, check=False)
        wall = time.perf_counter() - t0
        if not raw.exists():
            sys.exit(f"py-spy wrote no samples (exit {proc.returncode}): {proc.stderr.strip()[-500:]}")
        summary = summarise(records(raw.read_text(errors="replace")), args.rate)
    tail = [ln for ln in proc.stdout.splitlines() if " passed" in ln or " failed" in ln]
    print("pytest: " + (tail[-1].strip("= ") if tail else f"no summary (exit {proc.returncode})"))
    cores = os.cpu_count() or 1
    total = summary["total_s"]
    print(f"wall {wall:.1f} s under py-spy; CPU sampled {total:.1f} s = {total / cores:.1f} s of wall on {cores} cores")
    print(
        f"  the rest of {cores} x wall ({cores * wall - total:.1f} s): unsampled processes (cc, cmake, Chromium) and idle cores"
    )
    print("\nCPU by what it was doing")
    for k, v in summary["category_s"].items():
        print(f"  {v:8.1f} s  {100 * v / total:5.1f} %  {k}")
    print("\nCPU by process (processes)")
    for k, (v, n) in summary["process_s"].items():
        print(f"  {v:8.1f} s  {n:4d}  {k}")
    print(f"\nCPU by test module (the {args.top} heaviest; a test's own processes are listed above, not here)")
    for k, (v, cats) in list(summary["test_s"].items())[: args.top]:
        parts = ", ".join(f"{a} {b:.1f}" for a, b in cats.items())
        print(f"  {v:8.1f} s  {k}  ({parts})")


if __name__ == "__main__":
    main()
