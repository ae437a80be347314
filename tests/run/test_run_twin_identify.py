"""rdht run --io twin end to end: an open-loop chirp run in real time on the twin, its log read
by rdht identify, and the identified plant compared with the offline twin's."""

import json

import numpy as np
import pytest

from rdht.cli import main
from rdht.ident.excitation import chirp, write_columns
from rdht.twin.bench import Bench, clamped
from rdht.twin.params import paper_bench

# the shortest record rdht identify takes for a band from 2 Hz (two periods of its lowest
# frequency): the two fits compared below see the same noise either way, and agree to a few
# hundredths of the bounds at this length as at any longer one
DURATION_S = 2.0
BAND = ["2", "80"]


def _identify(path, input_col, capsys):
    assert main(["identify", str(path), "--input", input_col, "--output", "T_p", "--band", *BAND, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_open_loop_chirp_through_the_twin_identifies_the_twin(tmp_path, capsys):
    # in this process: what crosses a boundary here is the log file, read back by rdht identify
    # (the runner's console script and exit codes are tests/run/test_udp_device.py's)
    log = tmp_path / "run.csv"
    argv = ["run", "--open-loop", "--io", "twin:150", "--setpoint", "chirp:1:100:0.5", "--duration", str(DURATION_S)]
    argv += ["--seed", "5", "--log", str(log), "--stats-json", str(tmp_path / "stats.json"), "--rt-priority", "0"]
    assert main(argv) == 0, capsys.readouterr().err
    capsys.readouterr()
    run = _identify(log, "command", capsys)

    # the same chirp on the offline twin (same seed): the run's device applies each command one
    # tick later, so its T_p is the bench driven by the commands shifted by one sample
    u = chirp(1, 100, DURATION_S, 0.5).value
    d = np.genfromtxt(log, delimiter=",", names=True)
    np.testing.assert_allclose(d["command"], u, rtol=1e-8, atol=1e-9)  # %.9g in the log
    shifted = Bench(paper_bench(1.5), seed=5).run(clamped(), commands=np.r_[0.0, u[:-1]])
    np.testing.assert_allclose(d["T_p"], shifted["T_p"], rtol=1e-8, atol=1e-9)

    ref = Bench(paper_bench(1.5), seed=5).run(clamped(), commands=u)
    path = tmp_path / "offline.csv"
    write_columns(path, {"t": ref.t_s, "T_d": u, "T_p": ref["T_p"]})
    off = _identify(path, "T_d", capsys)
    # the link's one-tick delay lands in the identified delay and nothing else changes. Both
    # records share the noise realisation and differ only by the shift (and its edge sample),
    # so the fits agree far better than their standard errors (~0.15 % in w, ~1 % in zeta,
    # ~0.06 ms in tau); the bounds are a few of those errors
    assert run["freq_hz"] == pytest.approx(off["freq_hz"], rel=0.005)
    assert run["zeta"] == pytest.approx(off["zeta"], rel=0.02)
    assert run["delay_ms"] - off["delay_ms"] == pytest.approx(1.0, abs=0.1)
    assert run["model"] == "sampled"

    stats = json.loads((tmp_path / "stats.json").read_text())
    assert stats["mode"] == "open_loop" and stats["io"] == "twin:150"
    assert stats["counts"]["samples"] == d["t"].size == int(DURATION_S * 1000)
    assert set(stats["period_jitter_us"]) == {"p50", "p99", "p99.9", "max"}
    assert stats["realtime"] == {
        "sched_fifo": False,
        "priority": 0,
        "mlockall": False,
        "gc_disabled": True,
        "refused": [],
    }
