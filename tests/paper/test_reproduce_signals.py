"""A fresh interpreter with the report's modules: importing them, and drawing and saving a figure
with them, leaves the user's matplotlib backend alone and pyplot unimported; and two
``rdht reproduce --quick`` processes forked from it, stopped by a real SIGINT and a real SIGTERM
inside their experiments, leave the old results whole and their scratch folders gone.

The interpreter imports the report's modules once for both checks (its start-up is most of what
each check costs); each reproduce run is a process of its own, forked from it after the backend
check, running ``rdht.cli.main`` as ``python -m rdht`` does and signalled by its process id. In a
module of its own so that xdist's ``--dist loadscope`` can run it beside the reproduce run of
``test_reproduce.py`` instead of after it."""

import contextlib
import json
import os
import signal
import subprocess
import sys
import time

import pytest

SIGNALS = (signal.SIGINT, signal.SIGTERM)

# argv: the figure's path, then per run its output folder and the file its stderr goes to.
# Prints three JSON lines: the backend check, the runs' process ids, their exit codes.
_INTERPRETER = """
import json, os, sys, traceback
import matplotlib
matplotlib.use("svg")
import rdht.paper.reproduce, rdht.paper.plots as P
fig = P.new_figure((2, 2))
fig.subplots().plot([0, 1])
fig.tight_layout()
P.save(fig, sys.argv[1])
print(json.dumps([matplotlib.get_backend(), "matplotlib.pyplot" in sys.modules]), flush=True)
from rdht.cli import main
runs = list(zip(sys.argv[2::2], sys.argv[3::2]))
pids = []
for out, err in runs:
    pid = os.fork()
    if pid == 0:
        os.dup2(os.open(err, os.O_WRONLY | os.O_CREAT | os.O_TRUNC), 2)
        os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
        try:
            code = main(["reproduce", "--quick", "--no-progress", "--out", out])
        except BaseException:
            traceback.print_exc()
            code = 1
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    pids.append(pid)
print(json.dumps(pids), flush=True)
print(json.dumps([os.waitstatus_to_exitcode(os.waitpid(p, 0)[1]) for p in pids]), flush=True)
"""


def _line(proc) -> object:
    """The interpreter's next JSON line (its stderr when it ended without one)."""
    line = proc.stdout.readline()
    if not line:
        proc.wait(timeout=60)
        pytest.fail(f"the interpreter ended with {proc.returncode}: {proc.stderr.read()[-2000:]}")
    return json.loads(line)


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    """The backend check, the exit codes and stderr of the runs, and the folders they wrote into
    (each ``folder/res`` holding an old run)."""
    tmp = tmp_path_factory.mktemp("fresh")
    folders = {sig: tmp / sig.name for sig in SIGNALS}
    argv = []
    for sig, folder in folders.items():
        out = folder / "res"
        out.mkdir(parents=True)
        (out / "metrics.json").write_text("from the old run")
        (out / "report.md").write_text("from the old run")
        argv += [str(out), str(tmp / f"{sig.name}.stderr")]
    proc = subprocess.Popen(
        [sys.executable, "-c", _INTERPRETER, str(tmp / "x.png"), *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "MPLBACKEND": ""},
    )
    pids, codes = {}, None
    try:
        backend = _line(proc)
        pids = dict(zip(SIGNALS, _line(proc), strict=True))
        # both runs started together: each is signalled once it is inside its experiments
        waiting = set(SIGNALS)
        deadline = time.monotonic() + 60
        while waiting and time.monotonic() < deadline:
            for sig in sorted(waiting):
                if [p for p in os.listdir(folders[sig]) if p.startswith(".res.new-")]:
                    waiting.discard(sig)
                    time.sleep(0.3)  # inside the experiments
                    os.kill(pids[sig], sig)
            time.sleep(0.02)
        for sig in waiting:  # never saw its scratch folder: signalled anyway, and the checks say so
            os.kill(pids[sig], sig)
        codes = dict(zip(SIGNALS, _line(proc), strict=True))
        assert proc.wait(timeout=60) == 0, proc.stderr.read()
    finally:
        # failed before the runs ended: none of them outlives the test (killed before the
        # interpreter that would reap them, so each id is still its run's)
        if codes is None:
            for pid in pids.values():
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
        proc.stderr.close()
    errs = {sig: (tmp / f"{sig.name}.stderr").read_text() for sig in SIGNALS}
    return {"backend": backend, "figure": tmp / "x.png", "codes": codes, "stderr": errs, "folders": folders}


def test_import_leaves_the_matplotlib_backend_alone(fresh):
    # matplotlib is loaded by the first figure, not by the import: one is drawn, so that the
    # check covers what the figures do to the backend and not only what importing does
    assert fresh["backend"] == ["svg", False]
    assert fresh["figure"].stat().st_size > 0


def test_reproduce_interrupted_by_a_real_signal(fresh):
    for sig, folder in fresh["folders"].items():
        err = fresh["stderr"][sig]
        assert fresh["codes"][sig] == 128 + sig, (sig.name, err)
        assert err.strip() == f"rdht: interrupted ({sig.name}); nothing half-written was left", err
        assert sorted(os.listdir(folder)) == ["res"]  # the scratch folder is gone
        assert {p.name: p.read_text() for p in (folder / "res").iterdir()} == {
            "metrics.json": "from the old run",
            "report.md": "from the old run",
        }
