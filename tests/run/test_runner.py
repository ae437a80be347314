"""rdht run, in process: wire protocol, bookkeeping, setpoints, the per-sample twin, the
runner's command guard and log (the cross-process paths are in tests/run/test_udp_device.py)."""

import json
import math
import os
import re
import signal
import struct

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from rdht.cli import main
from rdht.ident.excitation import chirp
from rdht.ident.io import read_log
from rdht.run import protocol
from rdht.run.bookkeeping import SequenceTracker
from rdht.run.log import COLUMNS, RunLog
from rdht.run.runner import EXIT_ERROR, EXIT_SIGHUP, EXIT_SIGINT, EXIT_SIGTERM, FLAG_GUARD, OpenLoop, Runner, parse_io
from rdht.run.setpoints import parse_setpoint
from rdht.run.stats import Histogram, percentiles
from rdht.twin.bench import Bench, clamped
from rdht.twin.live import LiveTwin
from rdht.twin.params import paper_bench


# -- protocol: the wire struct formats, byte for byte ---------------------------------------------
def test_measurement_bytes_are_the_contract():
    data = protocol.pack_measurement(7, 0.007, 1.25, float("nan"))
    assert len(data) == 32
    assert data[:20] == struct.pack("<4sIddd", b"RDHM", 7, 0.007, 1.25, 0.0)[:20]
    m = protocol.unpack_measurement(data)
    assert (m.seq, m.t_device_s, m.T_p_nm) == (7, 0.007, 1.25) and math.isnan(m.T_o_nm)
    assert protocol.unpack_measurement(data[:-1]) is None
    assert protocol.unpack_measurement(b"XDHM" + data[4:]) is None


def test_command_bytes_are_the_contract():
    data = protocol.pack_command(2**32 + 5, -3.5, 2)  # seq wraps modulo 2**32
    assert data == struct.pack("<4sIdI", b"RDHC", 5, -3.5, 2)
    assert len(data) == 20
    assert protocol.unpack_command(data) == (5, -3.5, 2)
    assert protocol.unpack_command(data + b"\0") is None
    assert protocol.unpack_command(b"RDHM" + data[4:]) is None


def test_seq_not_older_wraps():
    assert protocol.seq_newer_or_equal(3, 3)
    assert protocol.seq_newer_or_equal(1, 2**32 - 2)
    assert not protocol.seq_newer_or_equal(2**32 - 2, 1)


# -- bookkeeping ---------------------------------------------------------------------------------
def test_tracker_classifies_and_counts():
    t = SequenceTracker(max_jump=20)
    got = [t.advance(s) for s in (10, 11, 11, 9, 14, 14 + 21, 15, 35)]
    assert got == [1, 1, 0, 0, 3, 0, 1, 20]
    assert (t.duplicate, t.out_of_order, t.implausible, t.lost, t.accepted) == (1, 1, 1, 2 + 19, 5)


def test_tracker_across_the_wrap():
    t = SequenceTracker(max_jump=5)
    assert [t.advance(s) for s in (2**32 - 2, 2**32 - 1, 0, 2, 2**32 - 1)] == [1, 1, 1, 2, 0]
    assert t.lost == 1 and t.out_of_order == 1


@given(st.lists(st.integers(0, 2**32 - 1), min_size=1, max_size=60), st.integers(1, 50))
def test_tracker_accounts_for_every_datagram(seqs, max_jump):
    # every seq is accepted or counted once; accepted advances sum to the span covered
    t = SequenceTracker(max_jump)
    adv = [t.advance(s) for s in seqs]
    assert t.accepted + t.duplicate + t.out_of_order + t.implausible == len(seqs)
    assert sum(adv) == t.accepted + t.lost
    assert all(0 <= a <= max_jump for a in adv)
    assert (t.last - t.first) % 2**32 == sum(adv) - 1


def test_tracker_validates():
    with pytest.raises(ValueError, match="max_jump must be an integer >= 1"):
        SequenceTracker(0)


# -- setpoints -----------------------------------------------------------------------------------
def test_setpoint_forms():
    dt = 1e-3
    s = parse_setpoint("step:2.5@0.1", 0.2, dt).values
    assert s.size == 200 and s[99] == 0.0 and s[100] == 2.5 and s[-1] == 2.5
    assert np.all(parse_setpoint("step:-1", 0.01, dt).values == -1.0)
    t = np.arange(500) * dt
    np.testing.assert_allclose(
        parse_setpoint("sine:10:2:0.5", 0.5, dt).values, 0.5 + 2 * np.sin(2 * np.pi * 10 * t), rtol=0, atol=1e-12
    )
    np.testing.assert_array_equal(
        parse_setpoint("chirp:1:50:0.5:0.2", 0.5, dt).values, chirp(1, 50, 0.5, 0.5, bias=0.2).value
    )


def test_setpoint_file(tmp_path):
    p = tmp_path / "sp.csv"
    p.write_text("t,T_d\n0,0\n0.01,1\n0.02,3\n")
    sp = parse_setpoint(f"file:{p}", None, 1e-3)
    assert sp.values.size == 21 and sp.values[5] == pytest.approx(0.5) and sp.values[15] == pytest.approx(2.0)
    q = tmp_path / "per_sample.csv"
    q.write_text("setpoint,other\n1\n2\n3\n".replace("\n1", "\n1,0").replace("\n2", "\n2,0").replace("\n3", "\n3,0"))
    assert parse_setpoint(f"file:{q}", 0.002, 1e-3).values.tolist() == [1.0, 2.0]
    with pytest.raises(ValueError, match=r"covers 0\.021 s, the run asks for 1 s"):
        parse_setpoint(f"file:{p}", 1.0, 1e-3)
    r = tmp_path / "two.csv"
    r.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="needs a column 'setpoint' or exactly one column"):
        parse_setpoint(f"file:{r}", None, 1e-3)


@pytest.mark.parametrize(
    "spec, match",
    [
        ("ramp:1", "unknown kind 'ramp'"),
        ("step", "is not one of"),
        ("step:x", "AMPL must be a number, got 'x'"),
        ("step:1@-2", "T0 must be >= 0 s"),
        ("step:nan", "AMPL must be finite"),
        ("sine:600:1", r"FREQ_HZ must lie in \[0, 500\) Hz"),
        ("sine:1", "the form is sine:FREQ_HZ:AMPL"),
        ("chirp:1:2", "the form is chirp:F0:F1:AMPL"),
        ("chirp:1:700:1", "f1_hz must be below the Nyquist"),
    ],
)
def test_setpoint_errors(spec, match):
    with pytest.raises(ValueError, match=match):
        parse_setpoint(spec, 1.0, 1e-3)


def test_setpoint_duration_errors():
    with pytest.raises(ValueError, match="needs a duration"):
        parse_setpoint("step:1", None, 1e-3)
    with pytest.raises(ValueError, match="duration must be a finite number of seconds > 0"):
        parse_setpoint("step:1", -1.0, 1e-3)


def test_parse_io():
    assert parse_io("udp:127.0.0.1:5005") == parse_io("udp:127.0.0.1:5005")
    u = parse_io("udp:localhost:0")
    assert (u.kind, u.host, u.port) == ("udp", "localhost", 0)
    assert parse_io("twin").hose_cm == 150.0 and parse_io("twin:200").hose_cm == 200.0
    for text, match in [
        ("udp:5005", "the form is udp:HOST:PORT"),
        ("udp:h:x", "PORT must be an integer"),
        ("udp:h:70000", "PORT must lie in 0-65535"),
        ("twin:-3", "HOSE_CM must be a finite length"),
        ("twin:a", "HOSE_CM must be a number"),
        ("serial:/dev/tty", "is not udp:HOST:PORT or twin"),
    ]:
        with pytest.raises(ValueError, match=match):
            parse_io(text)


# -- the per-sample twin -------------------------------------------------------------------------
def test_live_twin_is_the_bench_tick_by_tick():
    # same physics, same seeded sensor errors and noise stream: equal to the last bit
    u = chirp(0, 100, 0.6, 0.5).value
    ref = Bench(paper_bench(1.5), seed=4).run(clamped(), commands=u)
    twin = LiveTwin(paper_bench(1.5), seed=4)
    y = np.array([twin.tick(c) for c in u])
    np.testing.assert_array_equal(y[:, 0], ref["T_p"])
    np.testing.assert_array_equal(y[:, 1], ref["T_o"])
    with pytest.raises(ValueError, match="settle_s must be a finite number >= 0"):
        LiveTwin(settle_s=-1.0)


# -- the runner on the twin, in process ----------------------------------------------------------
class _Broken:
    """A control law gone wrong: NaN, then far beyond any limit, then fine."""

    closed_loop = True
    dt = 1e-3
    torque_limit = 2.0
    safe_output = 0.0

    def __init__(self):
        self.k = 0

    def step(self, setpoint, measurement):
        self.k += 1
        return (math.nan, 1e30, -math.inf, 1.5)[self.k % 4]

    def fault(self):
        return 0


def test_runner_never_sends_a_bad_command(tmp_path):
    sp = parse_setpoint("step:1", 0.04, 1e-3)
    log = tmp_path / "run.csv"
    stats = Runner(_Broken(), sp, LiveTwin(settle_s=0.0), log_path=log, rt_priority=0, status=False).run()
    assert stats["stop"]["reason"] == "completed" and stats["counts"]["samples"] == 40
    d = np.genfromtxt(log, delimiter=",", names=True)
    assert np.all(np.isfinite(d["command"])) and np.all(np.abs(d["command"]) <= 2.0)
    guarded = (d["fault"].astype(int) & FLAG_GUARD) != 0
    assert guarded.sum() == 30 == stats["counts"]["guarded"]
    assert np.all(d["command"][guarded] == 0.0) and np.all(d["command"][~guarded] == 1.5)


def test_open_loop_refuses_a_setpoint_beyond_the_limit():
    sp = parse_setpoint("sine:5:3", 0.1, 1e-3)
    with pytest.raises(ValueError, match="reaches 3 Nm, beyond the torque limit 2 Nm"):
        Runner(OpenLoop(2.0, 1e-3), sp, LiveTwin(settle_s=0.0), rt_priority=0)
    with pytest.raises(ValueError, match="watchdog_s must be a finite number > 0"):
        Runner(OpenLoop(5.0, 1e-3), sp, LiveTwin(settle_s=0.0), watchdog_s=0.0)
    with pytest.raises(ValueError, match="torque_limit must be a finite number > 0"):
        OpenLoop(-1.0, 1e-3)


def test_log_spills_chunks_and_reads_back(tmp_path):
    path = tmp_path / "log.csv"
    log = RunLog(path, chunk_rows=7)
    for k in range(23):
        log.row(k * 1e-3, k, 1.0, 0.5 * k, math.nan, -0.25 * k, k % 3, 10.0 + k)
    assert log.data().shape == (23, len(COLUMNS))
    assert log.close() == 23
    r = read_log(path, ["command", "T_p", "seq", "latency_us"])
    np.testing.assert_allclose(r["T_p"], 0.5 * np.arange(23))
    np.testing.assert_allclose(r["command"], -0.25 * np.arange(23))
    assert r.fs_hz == pytest.approx(1000.0)
    assert path.read_text().splitlines()[0] == ",".join(COLUMNS)
    units = json.loads((tmp_path / "log.csv.units.json").read_text())
    assert units["units"] == {
        "t": "s",
        "seq": "1",
        "setpoint": "Nm",
        "T_p": "Nm",
        "T_o": "Nm",
        "command": "Nm",
        "fault": "1",
        "latency_us": "us",
    }


def test_percentiles():
    p = percentiles([1.0, 2.0, math.nan, 3.0, 4.0])
    assert p["p50"] == 2.5 and p["max"] == 4.0
    assert percentiles([math.nan]) is None


def test_histogram_percentiles_match_numpy_to_its_resolution():
    x = np.random.default_rng(1).lognormal(3.0, 0.8, 20000)  # a latency-like tail, us
    x[5] = 25000.0  # beyond the range: last bin, exact max
    h = Histogram(resolution_us=0.1, range_us=20000.0)
    for v in x:
        h.add(float(v))
    p = h.percentiles()
    ref = np.percentile(x, [50, 99, 99.9])
    # one bin (0.1 us) plus the gap between neighbouring order statistics at p99.9
    np.testing.assert_allclose([p["p50"], p["p99"], p["p99.9"]], ref, rtol=0.01, atol=0.1)
    assert p["max"] == 25000.0 and Histogram().percentiles() is None


# -- stops in process: a signal or an error in the middle of a run -------------------------------
class _Stopper:
    """A law that raises ``what`` (a signal number or an exception) at sample ``at``."""

    closed_loop = False
    dt = 1e-3
    torque_limit = 5.0
    safe_output = 0.0

    def __init__(self, what, at):
        self.what, self.at, self.k = what, at, 0

    def step(self, setpoint, measurement):
        self.k += 1
        if self.k == self.at:
            if isinstance(self.what, int):
                os.kill(os.getpid(), self.what)
            else:
                raise self.what
        return setpoint

    def fault(self):
        return 0


@pytest.mark.parametrize(
    "what, reason, code",
    [
        (signal.SIGTERM, "sigterm", EXIT_SIGTERM),
        (signal.SIGINT, "sigint", EXIT_SIGINT),
        (signal.SIGHUP, "sighup", EXIT_SIGHUP),
        (RuntimeError("boom"), "error", EXIT_ERROR),
    ],
)
def test_stops_write_the_log_and_say_why(tmp_path, what, reason, code):
    log = tmp_path / "run.csv"
    before = signal.getsignal(signal.SIGTERM)
    stats = Runner(
        _Stopper(what, 30),
        parse_setpoint("step:1", 5.0, 1e-3),
        LiveTwin(settle_s=0.0),
        log_path=log,
        rt_priority=0,
        status=False,
    ).run()
    assert signal.getsignal(signal.SIGTERM) is before  # handlers restored
    assert (stats["stop"]["reason"], stats["stop"]["exit_code"]) == (reason, code)
    rows = read_log(log, ["seq", "command", "T_p"])
    # the sample that raised the signal completes; the one that raised an error does not
    assert rows["seq"].size == stats["counts"]["samples"] == (30 if reason != "error" else 29)
    assert stats["final_command"]["command_nm"] == 0.0
    if reason == "error":
        assert "boom" in stats["stop"]["message"] and isinstance(stats["stop"]["error"], RuntimeError)


# -- the CLI's own checks ------------------------------------------------------------------------
@pytest.mark.parametrize(
    "argv, match",
    [
        (["run", "--io", "twin", "--setpoint", "step:1", "--duration", "1"], "give a controller file"),
        (
            ["run", "c.json", "--open-loop", "--io", "twin", "--setpoint", "step:1", "--duration", "1"],
            "--open-loop sends the setpoint as the motor command and takes no controller file",
        ),
        (["run", "--open-loop", "--io", "serial:x", "--setpoint", "step:1", "--duration", "1"], "--io: io 'serial:x'"),
        (["run", "--open-loop", "--io", "twin", "--setpoint", "step:1"], "--duration is needed"),
        (
            ["run", "--open-loop", "--io", "twin", "--setpoint", "pulse:1", "--duration", "1"],
            "--setpoint: setpoint 'pulse:1'",
        ),
        (
            ["run", "--open-loop", "--io", "twin", "--setpoint", "step:1", "--duration", "1", "--watchdog-ms", "0"],
            "--watchdog-ms must be > 0",
        ),
        (
            ["run", "--open-loop", "--io", "twin", "--setpoint", "step:1", "--duration", "-1"],
            "--duration must be > 0 s",
        ),
        (
            ["run", "--open-loop", "--io", "twin", "--setpoint", "step:1", "--duration", "1", "--rt-priority", "120"],
            "--rt-priority must lie in 0-99",
        ),
        (
            ["run", "--open-loop", "--io", "twin", "--setpoint", "step:1", "--duration", "1", "--torque-limit", "0"],
            "--torque-limit must be > 0 Nm",
        ),
        (
            ["run", "--open-loop", "--io", "twin", "--setpoint", "step:30", "--duration", "1"],
            "reaches 30 Nm, beyond the torque limit 19.6 Nm",
        ),
        (
            ["run", "--open-loop", "--io", "twin", "--setpoint", "step:1", "--duration", "1", "--log", "x.txt"],
            "--log x.txt: the file name must end in .csv",
        ),
        (
            [
                "run",
                "--open-loop",
                "--io",
                "twin",
                "--setpoint",
                "step:1",
                "--duration",
                "1",
                "--stats-json",
                "/no/dir/s.json",
            ],
            "--stats-json /no/dir/s.json: directory /no/dir does not exist",
        ),
        (["run", "missing.json", "--io", "twin", "--setpoint", "step:1", "--duration", "1"], "missing.json"),
        (["serve-twin", "--port", "0"], "--port must lie in 1-65535"),
        (["serve-twin", "--port", "5000", "--drop", "1"], r"--drop must be a probability in \[0, 1\)"),
        (["serve-twin", "--port", "5000", "--hose-cm", "-1"], "--hose-cm must be > 0"),
        (["serve-twin", "--port", "5000", "--duration", "0"], "--duration must be > 0 s"),
        (["serve-twin", "--port", "5000", "--progress-every", "-1"], "--progress-every must be >= 0 ticks"),
        (["serve-twin", "--port", "5000", "--rt-priority", "100"], "--rt-priority must lie in 0-99"),
        (
            ["serve-twin", "--port", "5000", "--record-last", "r.txt"],
            "--record-last r.txt: the file name must end in .json",
        ),
    ],
)
def test_cli_flag_errors(argv, match, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("rdht: error: ") and err.count("\n") == 1
    assert re.search(match, err), err
    assert not list(tmp_path.iterdir())  # nothing written


def test_status_line_only_when_asked_or_on_a_terminal(capsys):
    sp = parse_setpoint("step:0.1", 0.3, 1e-3)
    Runner(OpenLoop(5.0, 1e-3), sp, LiveTwin(settle_s=0.0), rt_priority=0, status=True).run()
    err = capsys.readouterr().err
    assert "\r t " in err and "samples 251" in err
    Runner(OpenLoop(5.0, 1e-3), sp, LiveTwin(settle_s=0.0), rt_priority=0).run()  # stderr is not a TTY here
    assert "\r" not in capsys.readouterr().err


def test_cli_port_in_use_is_a_one_line_error(capsys):
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        assert (
            main(["run", "--open-loop", "--io", f"udp:127.0.0.1:{port}", "--setpoint", "step:1", "--duration", "1"])
            == 2
        )
    err = capsys.readouterr().err
    assert err.startswith(f"rdht: error: cannot bind udp:127.0.0.1:{port} (") and err.count("\n") == 1
