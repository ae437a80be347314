"""rdht run at the edges of its inputs: waits too long to count in nanoseconds, and other
values a user can type that must end in a one-line error (exit 2), never in a traceback; the
safe stop on a link that loses datagrams."""

import errno
import json
import re
import socket
import struct
import threading
import time

import numpy as np
import pytest
from fake_law import FakeLaw
from udp_harness import measurement

from rdht.cli import main
from rdht.ident.excitation import write_columns
from rdht.run.log import RunLog
from rdht.run.protocol import COMMAND_WINDOW_S, CommandGate
from rdht.run.runner import EXIT_NO_DEVICE, FLAG_STOP, MAX_WAIT_S, STOP_COPIES, OpenLoop, Runner, UdpLink
from rdht.run.setpoints import parse_setpoint
from rdht.run.stats import format_summary
from rdht.twin.live import LiveTwin

_OL = ["run", "--open-loop", "--setpoint", "step:1", "--duration", "0.1", "--rt-priority", "0"]


@pytest.mark.parametrize(
    "flag, value, match",
    [
        # 1e300 s is finite, but not in nanoseconds: the runner computed int(inf) and crashed
        ("--connect-timeout", "1e300", "--connect-timeout must be at most"),
        ("--watchdog-ms", "1e308", "--watchdog-ms must be at most"),
    ],
)
def test_a_huge_wait_is_a_one_line_error(flag, value, match, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main([*_OL, "--io", "udp:127.0.0.1:0", flag, value]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rdht: error: ") and err.count("\n") == 1, err
    assert re.search(re.escape(match), err), err
    assert not list(tmp_path.iterdir())


def test_the_longest_wait_is_accepted_and_one_beyond_is_refused():
    sp = parse_setpoint("step:1", 0.01, 1e-3)
    for kw in ("connect_timeout_s", "watchdog_s"):
        Runner(OpenLoop(5.0, 1e-3), sp, LiveTwin(settle_s=0.0), rt_priority=0, **{kw: MAX_WAIT_S})
        with pytest.raises(ValueError, match=f"{kw} must be at most"):
            Runner(OpenLoop(5.0, 1e-3), sp, LiveTwin(settle_s=0.0), rt_priority=0, **{kw: MAX_WAIT_S * 2})


# -- the safe stop on a lossy link ---------------------------------------------------------------
def _lockstep_device(port, stride, out):
    """A device: sends seq 0, ``stride``, 2 ``stride``, ... (every 50 ms until the runner's loop
    answers the first, what queued before the loop being discarded), then in lockstep, its seq
    advancing by ``stride`` (2: every other measurement lost), until the safe stop comes; keeps
    every datagram, the stop's copies too (all that came by the end of the run)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    seq = 0
    try:
        sock.settimeout(0.05)
        while not out["got"]:
            sock.sendto(measurement(seq, 0.0), ("127.0.0.1", port))
            seq += stride
            try:
                out["got"].append(struct.unpack("<4sIdI", sock.recvfrom(64)[0]))
            except TimeoutError:
                if seq > 400 * stride:  # 20 s: a bound, not a measurement
                    return
        sock.settimeout(2.0)  # then lockstep until the runner stops
        while out["got"][-1][3] != FLAG_STOP:
            sock.sendto(measurement(out["got"][-1][1] + stride, 0.0), ("127.0.0.1", port))
            out["got"].append(struct.unpack("<4sIdI", sock.recvfrom(64)[0]))
        # the stop's copies are sent one after the other, without a measurement between: once
        # the run has returned, every datagram it sent is queued here (loopback delivers a
        # datagram within its sendto), any copy beyond them too
        out["done"].wait(20.0)  # a bound, not a measurement
        sock.setblocking(False)
        while True:
            out["got"].append(struct.unpack("<4sIdI", sock.recvfrom(64)[0]))
    except (TimeoutError, OSError):
        pass
    finally:
        sock.close()


def _run_against(device, device_args, law, sp, link, **runner_kwargs):
    """Run ``law`` over ``link`` against ``device(port, *device_args, out)`` in a thread (it
    appends what it receives to ``out["got"]``); the statistics and ``out``. The link is
    closed afterwards, ``out["done"]`` set, and the thread is given a bounded time to end."""
    out = {"got": [], "done": threading.Event()}
    th = threading.Thread(target=device, args=(link.address[1], *device_args, out), daemon=True)
    try:
        th.start()
        stats = Runner(law, sp, link, rt_priority=0, status=False, connect_timeout_s=30.0, **runner_kwargs).run()
    finally:
        link.close()
        out["done"].set()
    th.join(30.0)
    return stats, out


def test_the_safe_stop_survives_the_loss_of_one_datagram():
    # one datagram lost (UDP: serve-twin --drop models it) left the device holding the last
    # command for good: the stop is sent more than once, all copies the same (the device
    # applies a command for the seq it already applied again, so a copy changes nothing)
    n = 20
    sp = parse_setpoint("step:3", n * 1e-3, 1e-3)
    stats, out = _run_against(_lockstep_device, (1,), OpenLoop(5.0, 1e-3), sp, UdpLink("127.0.0.1", 0), watchdog_s=5.0)
    assert stats["stop"]["reason"] == "completed" and stats["counts"]["samples"] == n
    answers = [g for g in out["got"] if g[3] != FLAG_STOP]
    stops = [g for g in out["got"] if g[3] == FLAG_STOP]
    assert len(answers) == n and all(a[2] == 3.0 for a in answers)  # it was pushing
    assert len(stops) == STOP_COPIES >= 2
    assert set(stops) == {(b"RDHC", answers[-1][1], 0.0, FLAG_STOP)}
    assert stats["final_command"] == {"seq": answers[-1][1], "command_nm": 0.0, "fault": FLAG_STOP}


# -- a log that cannot be written ------------------------------------------------------------------
class _AtTheLimit(FakeLaw):
    """A closed-loop law held at its limit: the saturation stop."""

    def step(self, setpoint, measurement):
        return 2.0


def _no_space(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device", "run.csv")


@pytest.mark.parametrize("law, reason, code", [(OpenLoop(5.0, 1e-3), "completed", 4), (_AtTheLimit(), "saturation", 5)])
def test_a_log_that_cannot_be_written_keeps_the_stop_and_the_statistics(tmp_path, monkeypatch, law, reason, code):
    # the OSError of the log went up through the CLI as exit 2 ("bad input"): no statistics,
    # no summary, and a saturation stop (exit 5) was reported as a user error
    monkeypatch.setattr(RunLog, "close", _no_space)
    stats_path = tmp_path / "s.json"
    sp = parse_setpoint("step:1", 0.2, 1e-3)
    # what is written after the stop is the question, not the clock: the twin without it
    twin = LiveTwin(settle_s=0.0)
    runner = Runner(law, sp, twin, log_path=tmp_path / "run.csv", stats_path=stats_path, rt_priority=0, real_time=False)
    stats = runner.run()
    on_disk = json.loads(stats_path.read_text())
    for s in (stats, on_disk):
        assert (s["stop"]["reason"], s["stop"]["exit_code"]) == (reason, code)
        assert s["stop"]["output_errors"] == ["run.csv: No space left on device"]
        assert s["log"] is None


def test_the_cli_reports_the_stop_when_the_log_cannot_be_written(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(RunLog, "close", _no_space)
    monkeypatch.chdir(tmp_path)
    argv = [*_OL, "--io", "twin", "--log", "run.csv", "--stats-json", "s.json"]
    assert main(argv) == 4  # an error during the run, not a user error
    cap = capsys.readouterr()
    assert cap.out.startswith("stop: completed (exit 4)")
    assert "rdht run: error: could not write run.csv: No space left on device" in cap.err
    assert "log: run.csv" not in cap.out
    assert json.loads((tmp_path / "s.json").read_text())["stop"]["exit_code"] == 4


# -- a device the runner cannot send to ----------------------------------------------------------
class _NoSend:
    """The link's socket, but every send fails (a firewall's EPERM, a route gone)."""

    def __init__(self, sock):
        self._sock = sock

    def __getattr__(self, name):
        return getattr(self._sock, name)

    def sendto(self, data, addr):
        raise PermissionError(errno.EPERM, "Operation not permitted")


def test_a_safe_stop_that_could_not_be_sent_is_not_a_completed_run(capsys):
    # every command and the safe stop failed to go out, and the run said "completed (exit 0)":
    # the device held whatever it had, and nothing said so but a count in the JSON
    link = UdpLink("127.0.0.1", 0)
    link.sock = _NoSend(link.sock)
    n = 20
    sp = parse_setpoint("step:1", n * 1e-3, 1e-3)
    stats, _ = _run_against(_blind_device, (n + 10,), OpenLoop(5.0, 1e-3), sp, link, watchdog_s=5.0)
    assert stats["counts"]["samples"] == n
    assert stats["counts"]["send_errors"] == n + STOP_COPIES
    assert stats["stop"]["reason"] == "completed" and stats["stop"]["exit_code"] == 4
    assert "the safe stop could not be sent" in stats["stop"]["message"]
    assert any("send errors 23" in line for line in format_summary(stats))


def _blind_device(port, n, out):
    """A device that sends measurements 2 ms apart (the first ones may be discarded as queued
    before the loop) until the run has ended, and expects nothing back."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for s in range(n * 50):  # until the runner has taken n (a bound, 5 s at most)
            if out["done"].is_set():
                break
            sock.sendto(measurement(s, 0.0), ("127.0.0.1", port))
            time.sleep(0.002)
    except OSError:
        pass
    finally:
        sock.close()


# -- a watchdog as long as the device's command window -------------------------------------------
@pytest.mark.parametrize(
    "watchdog_ms, warned", [("20", False), ("49", False), ("50", True), ("100", True), ("500", True)]
)
def test_a_watchdog_the_device_window_does_not_outlast_is_warned_about(watchdog_ms, warned, capsys):
    # after a watchdog trip the safe stop carries the seq of a measurement at least the watchdog
    # old: a device with the protocol's window (serve-twin's default) never applies it, and the
    # run gave no hint of it. Warned from half the window on: the margin the default keeps
    # (the trip comes after the watchdog span, and the stop reaches the device later still)
    argv = [*_OL, "--io", "udp:127.0.0.1:0", "--connect-timeout", "0.05", "--watchdog-ms", watchdog_ms]
    assert main(argv) == EXIT_NO_DEVICE
    err = capsys.readouterr().err
    assert ("is not under half the protocol's command window" in err) == warned, err
    if float(watchdog_ms) >= COMMAND_WINDOW_S * 1e3:
        # the window's own check: the safe stop's seq is as old as the watchdog, in ticks
        gate = CommandGate(round(COMMAND_WINDOW_S / 1e-3))
        assert gate.accept(0, round(float(watchdog_ms))) == "unsolicited"


# -- outputs and the setpoint file's sidecar -----------------------------------------------------
def test_the_statistics_do_not_overwrite_the_setpoint_files_units(tmp_path, monkeypatch, capsys):
    # the setpoint CSV's units sidecar belongs to that input (rdht identify protects a log's
    # the same way): --stats-json replaced it
    monkeypatch.chdir(tmp_path)
    write_columns("sp.csv", {"t": np.arange(100) * 1e-3, "setpoint": np.ones(100)})
    before = (tmp_path / "sp.csv.units.json").read_text()
    argv = ["run", "--open-loop", "--io", "twin", "--setpoint", "file:sp.csv", "--rt-priority", "0"]
    assert main([*argv, "--stats-json", "sp.csv.units.json"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rdht: error: --stats-json sp.csv.units.json is the setpoint file's units sidecar")
    assert (tmp_path / "sp.csv.units.json").read_text() == before


def test_an_ipv6_listening_address_is_printed_as_udp_io_takes_it(capsys):
    # "listening on udp:::1:PORT" could not be given back to --io or serve-twin
    try:
        link = UdpLink("::1", 0)
    except OSError:
        pytest.skip("no IPv6 loopback here")
    try:
        sp = parse_setpoint("step:1", 0.01, 1e-3)
        stats = Runner(OpenLoop(5.0, 1e-3), sp, link, rt_priority=0, status=False, connect_timeout_s=0.05).run()
    finally:
        link.close()
    assert stats["stop"]["exit_code"] == EXIT_NO_DEVICE
    assert f"listening on udp:[::1]:{link.address[1]}, waiting" in capsys.readouterr().err


# -- saturation on a link that loses samples -----------------------------------------------------
def test_a_lost_sample_after_a_command_at_the_limit_is_time_at_the_limit():
    # the device holds the last command while samples are lost: at the limit, that is time at
    # the limit. Only the answered samples counted, so with every other sample lost the device
    # sat at the limit for twice --max-saturation-ms before the stop
    sp = parse_setpoint("step:0", 0.5, 1e-3)
    stats, _ = _run_against(_lockstep_device, (2,), _AtTheLimit(), sp, UdpLink("127.0.0.1", 0))
    c = stats["counts"]
    assert stats["stop"]["reason"] == "saturation"
    assert c["lost"] == c["answered"] - 1  # every other sample, from the first answered on
    # 50 samples at the limit (the default 50 ms): the stop comes with the first answer at or
    # after them, the 51st row (the rows alternate answered, lost, starting answered)
    assert c["samples"] == 51 and c["saturated"] == c["answered"] == 26
