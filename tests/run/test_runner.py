"""The runner (rdht.run.runner) on the twin, in process: the I/O spec, the command guard, and
stops by a signal or an error that write the log and say why (the cross-process paths are in
tests/run/test_udp_device.py)."""

import math
import os
import signal

import numpy as np
import pytest
from fake_law import FakeLaw

from rdht.ident.io import read_log
from rdht.run.runner import EXIT_ERROR, EXIT_SIGHUP, EXIT_SIGINT, EXIT_SIGTERM, FLAG_GUARD, OpenLoop, Runner, parse_io
from rdht.run.setpoints import parse_setpoint
from rdht.twin.live import LiveTwin


class _Broken(FakeLaw):
    """A control law gone wrong: NaN, then far beyond any limit, then fine."""

    def __init__(self):
        self.k = 0

    def step(self, setpoint, measurement):
        self.k += 1
        return (math.nan, 1e30, -math.inf, 1.5)[self.k % 4]


class _Stopper(FakeLaw):
    """A law that raises ``what`` (a signal number or an exception) at sample ``at``."""

    closed_loop = False
    torque_limit = 5.0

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


def test_a_twin_run_without_the_clock_is_the_paced_run_in_simulated_time(tmp_path):
    # the tests that check what a twin run computes (its commands, stops, counts, status
    # lines) run it without the clock: here the two give the same samples, commands and log
    # but the latency column, which times this machine, for a closed loop through a step with
    # sensor noise (the seeded twin is deterministic)
    from rdht.control.controller import TorqueController
    from rdht.model.plant import PlantModel
    from rdht.run.runner import ClosedLoop

    sp = parse_setpoint("step:1@0.05", 0.25, 1e-3)
    ctl = TorqueController.design(PlantModel.from_table1(150), 25.0, 0.7071)
    runs = {}
    for real_time in (True, False):
        ctl.reset()
        log = tmp_path / f"run_{real_time}.csv"
        stats = Runner(
            ClosedLoop(ctl), sp, LiveTwin(seed=3), log_path=log, rt_priority=0, status=False, real_time=real_time
        ).run()
        runs[real_time] = stats, np.genfromtxt(log, delimiter=",", names=True)
    (paced, paced_log), (unpaced, unpaced_log) = runs[True], runs[False]
    assert paced["counts"] == {**unpaced["counts"], "late_answers": paced["counts"]["late_answers"]}
    assert unpaced["counts"]["late_answers"] == 0 and unpaced["period_jitter_us"] is None
    assert set(paced["period_jitter_us"]) == {"p50", "p99", "p99.9", "max"}
    assert paced["stop"] == unpaced["stop"] == {"reason": "completed", "exit_code": 0, "message": ""}
    for name in paced_log.dtype.names:
        if name != "latency_us":
            np.testing.assert_array_equal(unpaced_log[name], paced_log[name], err_msg=name)
    assert np.ptp(paced_log["T_p"]) > 0.5  # the loop moved
    # the paced run kept the clock: 250 periods cannot pass in less (a bound, not a timing)
    assert paced["wall_s"] >= 0.25


def test_a_udp_run_keeps_its_devices_clock():
    from rdht.run.runner import UdpLink

    link = UdpLink("127.0.0.1", 0)
    try:
        with pytest.raises(ValueError, match="real_time must be True for a UDP link"):
            Runner(OpenLoop(5.0, 1e-3), parse_setpoint("step:1", 0.01, 1e-3), link, real_time=False)
    finally:
        link.close()
