"""rdht reproduce stopped by a real SIGINT or SIGTERM: the old results stay whole, the scratch
folder goes."""

import os
import signal
import subprocess
import sys
import time

import pytest


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_reproduce_interrupted_by_a_real_signal(tmp_path, sig):
    out = tmp_path / "res"
    out.mkdir()
    (out / "metrics.json").write_text("from the old run")
    (out / "report.md").write_text("from the old run")
    env = dict(os.environ)
    proc = subprocess.Popen(
        [sys.executable, "-m", "rdht", "reproduce", "--quick", "--no-progress", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    deadline = time.monotonic() + 60
    while not [p for p in os.listdir(tmp_path) if p.startswith(".res.new-")] and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(0.3)  # inside the experiments
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig, err
    assert err.strip() == f"rdht: interrupted ({signal.Signals(sig).name}); nothing half-written was left", err
    assert sorted(os.listdir(tmp_path)) == ["res"]  # the scratch folder is gone
    assert {p.name: p.read_text() for p in out.iterdir()} == {
        "metrics.json": "from the old run",
        "report.md": "from the old run",
    }
