"""rdht reproduce stopped by a real SIGINT or SIGTERM: the old results stay whole, the scratch
folder goes."""

import os
import signal
import subprocess
import sys
import time

SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _start(folder):
    """A ``rdht reproduce --quick`` process writing into ``folder/res``, which holds an old run."""
    out = folder / "res"
    out.mkdir(parents=True)
    (out / "metrics.json").write_text("from the old run")
    (out / "report.md").write_text("from the old run")
    return subprocess.Popen(
        [sys.executable, "-m", "rdht", "reproduce", "--quick", "--no-progress", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=dict(os.environ),
    )


def test_reproduce_interrupted_by_a_real_signal(tmp_path):
    # one process per signal, started together: each pays its interpreter's start-up (the
    # imports) while the other does, and each is signalled once it is inside its experiments
    folders = {sig: tmp_path / sig.name for sig in SIGNALS}
    procs = {sig: _start(folder) for sig, folder in folders.items()}
    waiting = set(SIGNALS)
    deadline = time.monotonic() + 60
    while waiting and time.monotonic() < deadline:
        for sig in sorted(waiting):
            if [p for p in os.listdir(folders[sig]) if p.startswith(".res.new-")]:
                waiting.discard(sig)
                time.sleep(0.3)  # inside the experiments
                procs[sig].send_signal(sig)
        time.sleep(0.02)
    for sig in waiting:  # never saw its scratch folder: signalled anyway, and the checks say so
        procs[sig].send_signal(sig)
    for sig, proc in procs.items():
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 128 + sig, (sig.name, err)
        assert err.strip() == f"rdht: interrupted ({sig.name}); nothing half-written was left", err
        assert sorted(os.listdir(folders[sig])) == ["res"]  # the scratch folder is gone
        assert {p.name: p.read_text() for p in (folders[sig] / "res").iterdir()} == {
            "metrics.json": "from the old run",
            "report.md": "from the old run",
        }
