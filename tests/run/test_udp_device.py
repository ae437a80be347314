"""rdht run against a device on 127.0.0.1: rdht serve-twin as a second real process beside the
runner's, or a scripted device (the test itself) beside a runner in this process; real signals,
logs read back after the stop. The runner is bound to its device: a second sender is counted
and never answered, the safe stop goes to the device, a forged command does not move the
device nor lock the runner out, and what queued before the loop is not answered late. A stopped
run keeps its log and statistics: a second signal while they are written is noted and changes
nothing. The scenarios start together (they mostly wait on the clock), each run as long as
the checks that read it need, and the tests check their results; no timing is asserted except
that the watchdog trips within its span by the runner's own account and within seconds of
wall clock."""

import json
import math
import os
import signal
import socket
import struct
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from udp_harness import (
    CONNECT_TIMEOUT,
    Emulator,
    ScriptedDevice,
    command,
    finish,
    free_udp_port,
    measurement,
    nothing_received,
    run_in_process,
    start_runner,
    write_ctl,
)

from rdht.ident.io import read_log
from rdht.run.runner import EXIT_NO_DEVICE, EXIT_SIGINT, EXIT_WATCHDOG, FLAG_LOST, FLAG_STOP

# samples after the forged command and before SIGINT: some 3000 log rows, which take tens of ms
# to write (the window in which the second signals are sent, a few ms apart)
SIGINT_TICKS = 2600
WAIT_S = 60.0  # a bound on each wait below, not a measurement


def _bound_socket():
    """A second host on 127.0.0.1."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    return sock


def _closed(sock):
    """Close ``sock`` (once its sender has ended); whether it received nothing."""
    quiet = nothing_received(sock)
    sock.close()
    return quiet


# -- scenarios with two processes (each in its own thread, all at once) ---------------------------
def scenario_step(tmp, ctl):
    """The device first (it binds, then sends into the void while the runner starts up), then a
    2 s step run; meanwhile another socket sends junk and one well-formed measurement whose seq
    is 5 ahead of the device's."""
    port = free_udp_port()
    emu = Emulator(tmp, "step", port).started()
    emu.wait_ticks(100)  # sending before the runner exists
    run, _port, log, stats = start_runner(
        tmp,
        "step",
        str(ctl),
        "--setpoint",
        "step:1.0@0.5",
        "--duration",
        "2",
        "--watchdog-ms",
        "2000",
        *CONNECT_TIMEOUT,
        io=f"udp:127.0.0.1:{port}",
    )
    # the loop listens; 300 ticks later real measurements were answered: the first
    # measurement's sender is the device
    tick = emu.wait_ticks(emu.tick + 300)
    other = _bound_socket()
    # "tick N" is printed after measurement N-1 was sent: the device's seq + 5 from a second host
    other.sendto(measurement(tick - 1 + 5, 0.0), ("127.0.0.1", port))
    sent = {"ahead": 1, "size": 0, "magic": 0, "jump": 0}
    for i in range(5):
        other.sendto(b"RDHM" + bytes(10), ("127.0.0.1", port))  # wrong size
        other.sendto(struct.pack("<4sIddd", b"JUNK", 1, 0.0, 0.0, 0.0), ("127.0.0.1", port))  # wrong magic
        # right size and magic, seq implausibly far ahead of the device's
        other.sendto(measurement(1_000_000_000 + i, 50.0), ("127.0.0.1", port))
        for key in ("size", "magic", "jump"):
            sent[key] += 1
        time.sleep(0.05)
    rc, out, err = finish(run)
    record = emu.stop()  # after its next ticks took the safe command in
    return {
        "rc": rc,
        "out": out,
        "err": err,
        "stats": json.loads(stats.read_text()),
        "log": log,
        "record": record,
        "sent": sent,
        "other_received_nothing": _closed(other),
    }


def scenario_drop_then_kill(tmp, ctl):
    """5 % of the datagrams dropped both ways for some 1500 samples, then the emulator is killed."""
    port = free_udp_port()
    emu = Emulator(tmp, "drop", port, "--drop", "0.05", "--seed", "3")
    run, _port, log, stats = start_runner(
        tmp,
        "drop",
        str(ctl),
        "--setpoint",
        "step:1.0@0.3",
        "--duration",
        "60",
        "--watchdog-ms",
        "200",
        *CONNECT_TIMEOUT,
        io=f"udp:127.0.0.1:{port}",
    )
    emu.started()
    emu.wait_ticks(emu.tick + 1500)  # the loop listens: ticks from here on are its samples
    emu.proc.kill()
    t_kill = time.monotonic()
    rc, _out, err = finish(run)
    wall = time.monotonic() - t_kill
    emu.wait()
    return {"rc": rc, "err": err, "wall_s": wall, "stats": json.loads(stats.read_text()), "log": log}


def _second_signals_while_writing(proc, directory):
    """SIGINT and SIGTERM in turn, sent as soon as a temporary file of the log, its sidecar or
    the statistics appears in ``directory`` (they are being written), and again while one is
    there; the names of the signals so sent."""
    sent = []
    turn = [signal.SIGINT, signal.SIGTERM]
    t0 = time.monotonic()
    while proc.poll() is None and time.monotonic() - t0 < WAIT_S:
        if any(".tmp." in name for name in os.listdir(directory)):
            sig = turn[len(sent) % 2]
            proc.send_signal(sig)
            sent.append(signal.Signals(sig).name.lower())
            time.sleep(0.002)
        else:
            time.sleep(0.0002)
    return sent


def scenario_sigint(tmp, ctl):
    """SIGINT in the middle of a run, some 3000 samples in, after a forged command reached the
    device: one datagram with seq = the device's current + 2**31 - 1 and 12 Nm; then second
    signals while the log and statistics are written."""
    port = free_udp_port()
    emu = Emulator(tmp, "int", port)
    own = tmp / "int"  # the runner's files alone: the temporary ones are watched for
    own.mkdir()
    run, _port, log, stats = start_runner(
        own,
        "int",
        str(ctl),
        "--setpoint",
        "sine:2:1:0.5",
        "--duration",
        "60",
        "--watchdog-ms",
        "2000",
        *CONNECT_TIMEOUT,
        io=f"udp:127.0.0.1:{port}",
    )
    emu_addr = emu.started().address
    tick = emu.wait_ticks(emu.tick + 400)
    # "tick N" is printed after measurement N-1 was sent: the device applied up to N-2 by then
    forged = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    forged.sendto(command(tick - 2 + 2**31 - 1, 12.0), emu_addr)
    forged.close()
    emu.wait_ticks(tick + SIGINT_TICKS)  # the runner's next commands, on the device or not
    run.send_signal(signal.SIGINT)
    sent = _second_signals_while_writing(run, own)
    rc, _out, err = finish(run)
    record = emu.stop()  # after its next ticks took the safe command in
    return {
        "rc": rc,
        "err": err,
        "stats": json.loads(stats.read_text()) if stats.exists() else None,
        "log": log,
        "record": record,
        "sent_during_write": sent,
        "files": sorted(os.listdir(own)),
    }


# -- scenarios with the runner in this process and the test as the device ------------------------
def _udp_argv(ctl, log, stats, *args):
    return ["run", str(ctl), "--io", "udp:127.0.0.1:0", "--log", str(log), "--stats-json", str(stats), *args]


def _lockstep(argv, stats, dev, other, device):
    """The run in this process with ``device(port)`` (returning its answers and the safe stop's
    command) as the device; the sockets closed after it, and whether ``other`` received nothing."""
    rc, err, (answers, final) = run_in_process(argv, device)
    dev.close()
    return {
        "rc": rc,
        "err": err,
        "answers": answers,
        "final": final,
        "stats": json.loads(stats.read_text()),
        "other_received_nothing": _closed(other),
    }


def scenario_scripted(tmp, ctl):
    """The test is the device: every kind of bad datagram, in lockstep, answers checked; a
    second socket sends the measurement the device would send 5 samples later."""
    log, stats = tmp / "script.csv", tmp / "script.json"
    argv = _udp_argv(ctl, log, stats, "--setpoint", "step:1.0", "--duration", "0.03", "--watchdog-ms", "5000")
    argv += ["--rt-priority", "0", *CONNECT_TIMEOUT]
    dev, other = ScriptedDevice(), _bound_socket()

    def device(port):
        dev.dest = dest = ("127.0.0.1", port)
        answers = []
        for s in (0, 1, 2):
            dev.meas(s)
            answers.append(dev.answer())
        other.sendto(measurement(2 + 5, 0.0), dest)  # a second host, seq+5
        dev.meas(2)  # duplicate
        dev.meas(1)  # out of order
        dev.sock.sendto(b"\x00" * 7, dest)  # wrong size
        dev.sock.sendto(struct.pack("<4sIddd", b"RDHX", 3, 0.0, 0.0, 0.0), dest)  # wrong magic
        dev.sock.sendto(measurement(2 + 10_000, 0.0), dest)  # seq jump
        dev.meas(3)
        answers.append(dev.answer())  # the next answer is seq 3: nothing above was answered
        dev.meas(5)  # seq 4 lost
        answers.append(dev.answer())
        dev.meas(6, tp=math.nan)  # non-finite measurement: the fault path
        answers.append(dev.answer())
        for s in range(7, 30):
            dev.meas(s)
            answers.append(dev.answer())
        return answers, dev.answer()  # and the safe stop's one extra command

    return {**_lockstep(argv, stats, dev, other, device), "log": log}


def scenario_device_given(tmp, ctl):
    """``--device``: another socket sends first and is ignored; the device runs in lockstep."""
    dev = ScriptedDevice()
    host, dport = dev.address
    argv = _udp_argv(ctl, tmp / "given.csv", tmp / "given.json", "--setpoint", "step:1.0", "--duration", "0.02")
    argv += ["--watchdog-ms", "5000", "--rt-priority", "0", "--device", f"{host}:{dport}", *CONNECT_TIMEOUT]
    other = _bound_socket()

    def device(port):
        dev.dest = ("127.0.0.1", port)
        other.sendto(measurement(100, 0.0), dev.dest)  # first, but not the device
        answers = []
        for s in range(20):
            dev.meas(s)
            answers.append(dev.answer())
        return answers, dev.answer()

    return {**_lockstep(argv, tmp / "given.json", dev, other, device), "device": f"{host}:{dport}"}


def scenario_device_silent(tmp, ctl):
    """``--device`` that never sends while another socket does: the connect timeout stops it."""
    dev = ScriptedDevice()
    host, dport = dev.address
    log, stats = tmp / "silent.csv", tmp / "silent.json"
    argv = _udp_argv(ctl, log, stats, "--setpoint", "step:1.0", "--duration", "1", "--rt-priority", "0")
    argv += ["--device", f"{host}:{dport}", "--connect-timeout", "1.5"]
    other = _bound_socket()

    def device(port):
        for s in range(3):
            other.sendto(measurement(s, 0.0), ("127.0.0.1", port))

    rc, err, _ = run_in_process(argv, device)
    quiet = nothing_received(other) and nothing_received(dev.sock)
    dev.close()
    other.close()
    return {"rc": rc, "err": err, "stats": json.loads(stats.read_text()), "log": log, "quiet": quiet}


PROCESSES = {
    "step": scenario_step,
    "drop": scenario_drop_then_kill,
    "sigint": scenario_sigint,
}
IN_PROCESS = {
    "scripted": scenario_scripted,
    "given": scenario_device_given,
    "silent": scenario_device_silent,
}


def _outcome(f, *args):
    try:
        return f(*args)
    except Exception as exc:  # reported by the test of that scenario
        return exc


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("udp")
    ctl = write_ctl(tmp / "ctl.json")
    with ThreadPoolExecutor(len(PROCESSES)) as ex:
        futures = {name: ex.submit(_outcome, f, tmp, ctl) for name, f in PROCESSES.items()}
        # meanwhile the in-process runs, one after the other in the main thread (the runner's
        # signal handlers are the main thread's)
        out = {name: _outcome(f, tmp, ctl) for name, f in IN_PROCESS.items()}
        out.update({name: fut.result() for name, fut in futures.items()})
    return out


def get(results, name):
    r = results[name]
    if isinstance(r, Exception):
        raise r
    return r


def _wire_clean(record):
    # every command the emulator received was finite and within the limit
    assert record["commands_invalid"] == 0 and record["malformed"] == 0


# -- the device's stream -------------------------------------------------------------------------
def test_step_run_tracks_the_setpoint(results):
    r = get(results, "step")
    assert r["rc"] == 0, r["err"]
    c = r["stats"]["counts"]
    assert c["samples"] == 2000
    log = read_log(r["log"], ["setpoint", "T_p", "command", "seq"])
    tail = log.t_s >= 1.0
    # integral action: the measured torque settles on the setpoint; 1 % covers the sensor
    # noise averaged over the last second (the twin's noise is ~0.01 Nm per sample)
    assert np.mean(log["T_p"][tail]) == pytest.approx(1.0, rel=0.01)
    assert np.all(np.abs(log["command"]) < 19.6)
    _wire_clean(r["record"])
    assert r["record"]["last_command"]["command_nm"] == 0.0  # the safe stop


def test_a_second_sender_is_counted_and_never_disturbs_the_device(results):
    r = get(results, "step")
    c = r["stats"]["counts"]
    # every datagram of the other socket counted as foreign, none answered, none taken for
    # the device's: its stream has no gap, no duplicate, nothing out of order (no drops here)
    assert c["foreign"] == sum(r["sent"].values())
    assert (c["out_of_order"], c["duplicate"], c["malformed"], c["lost"]) == (0, 0, 0, 0)
    assert c["answered"] == c["samples"] == 2000
    assert r["other_received_nothing"]
    # and the safe stop reached the device, for its last measurement
    assert r["record"]["last_command"] == r["stats"]["final_command"]
    assert r["stats"]["final_command"]["fault"] == FLAG_STOP


def test_dropped_packets_are_counted_and_the_loop_stays_stable(results):
    r = get(results, "drop")
    c = r["stats"]["counts"]
    assert c["samples"] > 1000, r["err"]
    # 5 % of the measurements dropped: the runner's loss is ~5 % of its samples (binomial
    # spread over >500 samples is below 1 %; 2-9 % is far outside chance)
    assert 0.02 < c["lost"] / c["samples"] < 0.09
    d = np.genfromtxt(r["log"], delimiter=",", names=True)
    lost = (d["fault"].astype(int) & FLAG_LOST) != 0
    assert lost.sum() == c["lost"]
    assert np.all(np.isnan(d["command"][lost])) and np.all(np.isfinite(d["command"][~lost]))
    assert np.all(np.abs(d["command"][~lost]) <= 19.6)
    # stable: it settles on the setpoint (2 % over the run's second half, after the step's
    # transient) and the torque never runs away
    tail = (d["t"] >= 0.5 * d["t"][-1]) & (d["t"] > 0.6) & ~lost
    assert tail.sum() > 200
    assert np.mean(d["T_p"][tail]) == pytest.approx(1.0, rel=0.02)
    assert np.max(np.abs(d["T_p"][~lost])) < 2.0


def test_killing_the_emulator_trips_the_watchdog(results):
    r = get(results, "drop")
    assert r["rc"] == EXIT_WATCHDOG, r["err"]
    stop = r["stats"]["stop"]
    assert stop["reason"] == "watchdog"
    # by the runner's own clock it tripped after the 200 ms span, not before, and not much later
    assert 200.0 <= stop["silence_ms"] < 200.0 + 500.0
    # and the process ended within seconds of the kill, log and statistics written: a bound
    # that catches a runner which never notices (on a loaded 2-core machine this exit can
    # take several seconds of wall clock after the trip itself, which is timed above)
    assert r["wall_s"] < 30.0
    rows = read_log(r["log"], ["seq", "setpoint"])
    assert rows["seq"].size == r["stats"]["counts"]["samples"]


def test_sigint_leaves_a_complete_log_and_sends_the_safe_command(results):
    r = get(results, "sigint")
    assert r["rc"] == EXIT_SIGINT, r["err"]
    stats = r["stats"]
    assert stats["stop"]["reason"] == "sigint"
    log = read_log(r["log"], ["seq", "setpoint", "T_p", "command", "fault", "latency_us"])
    n = stats["counts"]["samples"]
    assert log["seq"].size == n > 100
    final = stats["final_command"]
    assert final == {"seq": int(log["seq"][-1]), "command_nm": 0.0, "fault": FLAG_STOP}
    last = r["record"]["last_command"]
    assert last == final  # the emulator's last command is the safe one, for the last sample
    assert r["record"]["last_applied"] == {"seq": final["seq"], "command_nm": 0.0}
    assert np.any(np.abs(log["command"]) > 0.2)  # (it was pushing before)
    _wire_clean(r["record"])


def test_a_forged_command_is_not_applied_and_locks_nothing_out(results):
    r = get(results, "sigint")
    rec = r["record"]
    # the forged seq is one the device never sent: not applied, and no command of the
    # runner's was refused after it (on loopback without drops they arrive in order)
    assert rec["commands_unsolicited"] == 1
    assert rec["max_abs_applied_nm"] < 12.0
    assert rec["commands_stale"] == 0
    assert rec["commands_applied"] == rec["commands_received"] - 1
    # the runner's commands after the forgery, the safe stop among them, were applied
    assert rec["last_applied"] == {"seq": r["stats"]["final_command"]["seq"], "command_nm": 0.0}


def test_bad_datagrams_are_counted_and_never_crash_the_loop(results):
    r = get(results, "scripted")
    assert r["rc"] == 0, r["err"]
    seqs = [a[0] for a in r["answers"]]
    assert seqs == [0, 1, 2, 3, 5, 6, *list(range(7, 30))]
    for _seq, u, _fault in r["answers"]:
        assert math.isfinite(u) and abs(u) <= 19.6
    seq6 = r["answers"][5]
    assert seq6[1] == 0.0 and seq6[2] & 2  # non-finite measurement: safe output, fault flag 2
    assert r["final"] == (29, 0.0, FLAG_STOP)
    c = r["stats"]["counts"]
    assert (c["duplicate"], c["out_of_order"], c["malformed"], c["malformed_seq_jump"], c["lost"]) == (1, 1, 3, 1, 1)
    assert c["fault_samples"] == 1 and c["samples"] == 30 and c["answered"] == 29
    d = np.genfromtxt(r["log"], delimiter=",", names=True)
    assert d["seq"].tolist() == list(range(30))
    assert int(d["fault"][4]) & FLAG_LOST and math.isnan(d["T_p"][4]) and math.isnan(d["command"][4])


def test_the_runner_locks_onto_the_first_sender_and_stops_to_it(results):
    r = get(results, "scripted")
    # the other socket's seq+5 was neither answered nor taken as the device's (the device's
    # seq 3 was answered next, above); the safe stop went to the device
    assert r["stats"]["counts"]["foreign"] == 1
    assert r["other_received_nothing"]
    assert r["stats"]["device"].startswith("127.0.0.1:")


def test_a_given_device_is_the_only_one_answered(results):
    r = get(results, "given")
    assert r["rc"] == 0, r["err"]
    assert [a[0] for a in r["answers"]] == list(range(20))
    assert r["final"] == (19, 0.0, FLAG_STOP)
    assert r["stats"]["device"] == r["device"]
    assert r["stats"]["counts"]["foreign"] == 1 and r["stats"]["counts"]["samples"] == 20
    assert r["other_received_nothing"]


def test_a_silent_device_ends_the_run_at_the_connect_timeout(results):
    r = get(results, "silent")
    assert r["rc"] == EXIT_NO_DEVICE, r["err"]
    stats = r["stats"]
    assert stats["stop"]["reason"] == "connect_timeout" and stats["connect_timeout_s"] == 1.5
    assert stats["counts"]["foreign"] == 3 and stats["counts"]["samples"] == 0
    assert stats["final_command"] is None and r["quiet"]  # nothing to stop, nothing sent
    assert r["log"].read_text().splitlines() == ["t,seq,setpoint,T_p,T_o,command,fault,latency_us"]


def test_what_queued_before_the_loop_is_not_answered_late(results):
    r = get(results, "step")  # the device was sending before the runner started
    assert r["rc"] == 0, r["err"]
    rec = r["record"]
    # ticks from sending a measurement to receiving its command, for every command of the run;
    # the first must be as prompt as the run's typical one (a burst of answers to what queued
    # during start-up would make it the oldest of all)
    ages = {int(a): n for a, n in rec["command_age_ticks"].items()}
    first = rec["first_command_age_ticks"]
    ages[first] -= 1
    median = np.median(np.repeat(list(ages), list(ages.values())))
    assert first <= median + 1, (first, rec["command_age_ticks"], r["stats"]["counts"]["discarded_at_start"])
    # the device was sending while the runner started (at the least its garbage collection
    # between binding and the loop takes longer than a sample period): those were discarded
    assert r["stats"]["counts"]["discarded_at_start"] >= 1
    assert rec["commands_stale"] == 0 and rec["commands_unsolicited"] == 0


# -- a second signal while the files are written -------------------------------------------------
@pytest.mark.parametrize("second", ["sigint", "sigterm"])
def test_a_second_signal_while_the_log_is_written_loses_nothing(results, second):
    r = get(results, "sigint")
    assert second in r["sent_during_write"], f"the log was written before the test could send {second}"
    # the first signal decides the stop; the second was noted while finishing and ignored
    assert r["rc"] == EXIT_SIGINT, r["err"]
    stats = r["stats"]
    assert stats["stop"]["reason"] == "sigint"
    assert second in stats["stop"]["signals_while_finishing"]
    # the log, its sidecar and the statistics, complete; no temporary file left
    assert r["files"] == ["int.csv", "int.csv.units.json", "int.json"]
    rows = read_log(r["log"], ["seq", "command"])
    assert rows["seq"].size == stats["counts"]["samples"] > 1000
    # every sample's row, in order (a lost sample has its row too): the device's seqs, one by one
    np.testing.assert_array_equal(rows["seq"], rows["seq"][0] + np.arange(rows["seq"].size))
