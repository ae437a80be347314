"""The 1 kHz loop of ``rdht run``: receive a measurement, step the control law, answer.

Two I/O back ends share one per-sample path:

- ``udp:HOST:PORT``, device-clocked: the runner binds HOST:PORT, waits for measurements
  (:mod:`.protocol`) and answers its device: the address given, or else the first address a
  measurement came from. Datagrams from any other address are counted and ignored, and what
  queued on the socket before the loop started is discarded (counted), so that the first
  answer is as prompt as every other;
- ``twin[:HOSE_CM]``, runner-clocked: the digital twin (:class:`rdht.twin.live.LiveTwin`)
  ticked in real time, behaving as the device does (it applies the last command at its next
  tick, so a dry run has the link's one-tick delay too). Without the clock (``real_time``
  False) the twin is ticked as fast as the loop computes: the same samples, commands and log
  in simulated time, for a run whose timing is not the question.

Lost samples: the controller's discrete time advances once per sample period. For each
sample missing before a newer one, the controller is stepped with the last measurement held
(what a zero-order-hold sensor path would give); that command is not sent (the device holds
the previous one meanwhile). A measurement that is not finite takes the controller's fault
path (safe output). Every command is checked before it goes on the wire: a non-finite or
out-of-limit value is replaced by the safe output and flagged.

Supervision: the command at the torque limit is counted (``saturated``); in closed loop, a
command at the limit for ``max_saturation_s`` in all (a lost sample after a command at the
limit counts: the device holds it), with no stretch as long within the limit in between, stops
the run: a saturated loop is no longer the loop that was designed, and a diverging one ends up
at the limit (bang-bang against both ends or held at one).

Stops: the run's duration, SIGINT, SIGTERM, SIGHUP, the watchdog (no new measurement for the
watchdog span once the first has arrived), no first measurement within ``connect_timeout_s``,
saturation, or an error. Every stop sends one last command to the device (in three copies,
so that one lost datagram does not lose it), the safe output with the ``seq`` of the last
measurement received, and writes the log and the statistics; the signal handlers stay in place
until both are written, so a second signal cannot lose them.
"""

from __future__ import annotations

import json
import math
import select
import signal
import socket
import sys
import time
from dataclasses import dataclass

import numpy as np

from rdht import _files
from rdht._validate import InputError
from rdht.control.controller import MAX_TORQUE_NM
from rdht.control.equations import FAULT_MEASUREMENT

from . import realtime
from .bookkeeping import SequenceTracker
from .log import RunLog
from .protocol import COMMAND, COMMAND_MAGIC, MEASUREMENT, MEASUREMENT_MAGIC, MEASUREMENT_SIZE, SEQ_MODULUS
from .setpoints import Setpoint
from .stats import Histogram

# runner flags, above the controller's fault bits (log column ``fault`` and the wire's ``fault``)
FLAG_LOST = 256  # log only: sample lost, controller stepped on the held measurement, nothing sent
FLAG_GUARD = 512  # command not finite or beyond the limit: replaced by the safe output
FLAG_STOP = 1024  # wire only: the final safe command of a stopped run
#: copies of the final safe command: one lost datagram must not leave the device holding the
#: last command (a device applies a command for the seq it already applied again)
STOP_COPIES = 3

# exit codes
EXIT_COMPLETED = 0
EXIT_WATCHDOG = 3
EXIT_ERROR = 4
EXIT_SATURATION = 5  # the command stayed at the torque limit (saturated or diverging loop)
EXIT_NO_DEVICE = 6  # no measurement from the device within the connect timeout
EXIT_SIGINT = 128 + signal.SIGINT  # 130
EXIT_SIGTERM = 128 + signal.SIGTERM  # 143
EXIT_SIGHUP = 128 + signal.SIGHUP  # 129 (the terminal went away)
_SIGNAL_REASON = {
    signal.SIGINT: ("sigint", EXIT_SIGINT),
    signal.SIGTERM: ("sigterm", EXIT_SIGTERM),
    signal.SIGHUP: ("sighup", EXIT_SIGHUP),
}

_POLL_MAX_MS = 100.0  # longest blind wait: how fast a signal is noticed while waiting
#: longest watchdog or connect timeout, s (about 31 years: "forever" on a bench), so that the
#: loop's deadlines in integer nanoseconds are always computable
MAX_WAIT_S = 1e9


# -- control laws --------------------------------------------------------------------------------
class ClosedLoop:
    """A :class:`rdht.control.controller.TorqueController` as the loop's control law."""

    closed_loop = True

    def __init__(self, controller) -> None:
        self.controller = controller
        self.step = controller.step  # the compiled kernel bound to the controller's array
        self.dt = controller.dt
        self.torque_limit = controller.torque_limit
        self.safe_output = controller.config.safe_output

    def fault(self) -> int:
        """Fault bits of the controller's last sample."""
        return self.controller.fault


class OpenLoop:
    """The setpoint sent as the motor command (identification experiments)."""

    closed_loop = False

    def __init__(self, torque_limit: float, dt: float, safe_output: float = 0.0) -> None:
        if not (torque_limit > 0 and math.isfinite(torque_limit)):
            raise InputError(f"torque_limit must be a finite number > 0, got {torque_limit!r}")
        if torque_limit > MAX_TORQUE_NM:  # the bound a controller's limit has
            raise InputError(f"torque_limit must be <= {MAX_TORQUE_NM:g} Nm, got {torque_limit!r}")
        if not (abs(safe_output) <= torque_limit):
            raise InputError(f"safe_output must lie within +/- torque_limit={torque_limit}, got {safe_output!r}")
        self.dt = float(dt)
        self.torque_limit = float(torque_limit)
        self.safe_output = float(safe_output)
        self._fault = 0

    def step(self, setpoint: float, measurement: float) -> float:
        """The setpoint is the command; a measurement that is not finite raises the measurement fault bit."""
        self._fault = 0 if math.isfinite(measurement) else FAULT_MEASUREMENT
        return setpoint

    def fault(self) -> int:
        """Fault bits of the last sample."""
        return self._fault


# -- I/O back ends -------------------------------------------------------------------------------
@dataclass(frozen=True)
class IoSpec:
    """The I/O back end of a run: ``kind`` ``udp`` (host, port) or ``twin`` (hose length)."""

    kind: str  # "udp" or "twin"
    host: str = ""
    port: int = 0
    hose_cm: float = 150.0

    def __str__(self) -> str:
        return f"udp:{self.host}:{self.port}" if self.kind == "udp" else f"twin:{self.hose_cm:g}"


def parse_io(text: str) -> IoSpec:
    """``udp:HOST:PORT`` or ``twin[:HOSE_CM]``."""
    kind, _, rest = str(text).partition(":")
    if kind == "udp":
        host, p = _host_port(rest, f"io {text!r}", "udp:HOST:PORT", 0)
        return IoSpec("udp", host.strip("[]"), p)
    if kind == "twin":
        hose = 150.0
        if rest:
            try:
                hose = float(rest)
            except ValueError:
                raise InputError(f"io {text!r}: HOSE_CM must be a number of cm, got {rest!r}") from None
            if not (hose > 0 and math.isfinite(hose)):
                raise InputError(f"io {text!r}: HOSE_CM must be a finite length > 0 cm, got {rest!r}")
        return IoSpec("twin", hose_cm=hose)
    raise InputError(f"io {text!r} is not udp:HOST:PORT or twin[:HOSE_CM]")


def _host_port(text: str, what: str, form: str, lowest_port: int) -> tuple[str, int]:
    """``HOST:PORT`` split at its last colon, the port checked to lie in ``lowest_port``-65535;
    ``what`` and ``form`` name the flag's value and its form in the message."""
    host, sep, port = text.rpartition(":")
    if not sep or not host:
        raise InputError(f"{what}: the form is {form}")
    try:
        p = int(port)
    except ValueError:
        raise InputError(f"{what}: PORT must be an integer, got {port!r}") from None
    if not lowest_port <= p <= 65535:
        raise InputError(f"{what}: PORT must lie in {lowest_port}-65535, got {p}")
    return host, p


def parse_device(text: str) -> tuple[str, int]:
    """``HOST:PORT`` of the device (the address its measurements come from)."""
    host, p = _host_port(str(text), f"device {text!r}", "HOST:PORT", 1)
    return host.strip("[]"), p


def _os_error(exc: OSError, path) -> str:
    return f"{exc.filename or path}: {exc.strerror or exc}"


def _format_address(addr) -> str:
    host, port = addr[0], addr[1]
    return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"


class UdpLink:
    """The runner's socket, bound to HOST:PORT (port 0: any free port; see ``address``).

    ``device`` (HOST, PORT), optional: the only address whose datagrams are taken; without
    it, the first address a measurement comes from becomes the device.
    """

    def __init__(self, host: str, port: int, device: tuple[str, int] | None = None) -> None:
        try:
            infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
        except socket.gaierror as exc:  # a host name that does not resolve: the user's input
            raise InputError(f"udp:{host}:{port}: host {host!r} does not resolve ({exc.strerror})") from None
        family, _, _, _, addr = infos[0]
        self.device = None
        if device is not None:
            # resolved in the socket's family, so that it compares equal to recvfrom's address
            try:
                dev = socket.getaddrinfo(device[0], device[1], family=family, type=socket.SOCK_DGRAM)
            except socket.gaierror as exc:
                raise InputError(
                    f"device {device[0]}:{device[1]}: host {device[0]!r} does not resolve "
                    f"for a socket bound to {host} ({exc.strerror})"
                ) from None
            self.device = dev[0][4]
        self.sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            self.sock.bind(addr)
        except OSError as exc:
            self.sock.close()
            raise OSError(f"cannot bind udp:{host}:{port} ({exc.strerror or exc})") from None
        self.sock.setblocking(False)
        self.poll = select.poll()
        self.poll.register(self.sock, select.POLLIN)
        self.address = self.sock.getsockname()[:2]

    def close(self) -> None:
        """Close the socket and its poller."""
        self.sock.close()


# -- the runner ----------------------------------------------------------------------------------
class _SampleBody:
    """The per-sample path both I/O back ends share: step the law, guard the command, keep the
    saturation supervision, log the sample and time it. Plain attributes, nothing allocated
    per sample; :meth:`close` adds its counts to the runner's."""

    def __init__(self, runner: Runner) -> None:
        law = runner.law
        self.runner = runner
        self.step, self.law_fault, self.guard = law.step, law.fault, runner._guard
        self.lim = law.torque_limit
        self.sp = runner.setpoint.values.tolist()  # Python floats: no numpy scalar per sample
        self.row = runner.log.row
        self.lat, self.comp = runner.latency.add, runner.compute.add
        self.dt = runner.dt
        self.sat_max = runner.max_saturated
        self.clock = time.perf_counter_ns
        self.faults = self.saturated = self.sat_run = self.sat_gap = 0
        self.held_at_lim = False  # the last command sent is at the limit (the device holds it)
        self.status_every = max(1, round(0.25 / runner.dt))
        self.win_max = 0.0
        self.latency = 0.0

    def _within_limit(self) -> None:
        """One more sample within the limit: as long within it as at it ends the saturation."""
        self.sat_gap += 1
        if self.sat_gap >= self.sat_max:
            self.sat_run = self.sat_gap = 0

    def command(self, k: int, measurement: float) -> tuple[float, int]:
        """The command of sample ``k`` (guarded) and its fault bits; the step is timed."""
        clock, lim = self.clock, self.lim
        t0 = clock()
        u = self.step(self.sp[k], measurement)
        t1 = clock()
        fault = self.law_fault()
        self.held_at_lim = False
        if not (-lim < u < lim):  # at or beyond the limit, or NaN
            if not (-lim <= u <= lim):
                u, fault = self.guard(u, fault)
            if u == lim or u == -lim:
                self.saturated += 1
                self.sat_run += 1
                self.sat_gap = 0
                self.held_at_lim = True
        elif self.sat_run:
            self._within_limit()
        self.comp((t1 - t0) * 1e-3)
        return u, fault

    def lost(self, k: int, seq: int, y_held: float) -> None:
        """Sample ``k`` was lost: the law steps on the held measurement, nothing is sent."""
        self.step(self.sp[k], y_held)
        nan = math.nan
        self.row(k * self.dt, seq, self.sp[k], nan, nan, nan, self.law_fault() | FLAG_LOST, nan)
        if self.held_at_lim:  # the device holds the last command: time at the limit
            self.sat_run += 1
        elif self.sat_run:
            self._within_limit()

    def answered(self, k: int, seq: int, tp: float, to: float, u: float, fault: int, latency_ns: int) -> dict | None:
        """Sample ``k`` was answered ``latency_ns`` after its measurement: log it; the
        saturation stop when the command has been at the limit for too long."""
        if fault:
            self.faults += 1
        latency = self.latency = latency_ns * 1e-3
        self.lat(latency)
        self.row(k * self.dt, seq, self.sp[k], tp, to, u, fault, latency)
        if self.sat_run >= self.sat_max > 0:
            return self.runner._saturation_stop(self.sat_run)
        return None

    def status(self, k: int, malformed: int, late: int) -> None:
        """The live status line every quarter second, with the largest latency since the last."""
        if self.latency > self.win_max:
            self.win_max = self.latency
        if k % self.status_every == 0:
            self.runner._status_line(k, malformed, late, self.faults, self.win_max)
            self.win_max = 0.0

    def close(self) -> None:
        """Add the fault and saturation counts to the runner's."""
        counts = self.runner.counts
        counts["fault_samples"] += self.faults
        counts["saturated"] += self.saturated
        self.faults = self.saturated = 0


class Runner:
    """One run of a control law against a device.

    Parameters
    ----------
    law : ClosedLoop or OpenLoop
    setpoint : Setpoint
        Sampled at the law's period; the run lasts ``setpoint.values.size`` samples.
    link : UdpLink or rdht.twin.live.LiveTwin
    watchdog_s : float
        Longest silence after the first measurement, s (> 0).
    log_path : str, optional
        CSV log to write at the end (atomically).
    rt_priority : int
        SCHED_FIFO priority to ask for (0: do not ask for real-time scheduling or mlockall).
    status : bool, optional
        Live status line on stderr (default: when stderr is a terminal).
    io_text : str
        How the link was named, for the statistics.
    connect_timeout_s : float
        UDP: longest wait for the device's first measurement, s (> 0).
    max_saturation_s : float
        Closed loop: time at the torque limit that stops the run, s (> 0); it adds up over
        the samples at the limit until the command has stayed within it for as long.
    stats_path : str, optional
        Statistics JSON to write at the end (atomically, after the log).
    real_time : bool
        Twin: True (default) ticks it once per period on the clock; False ticks it as fast as
        the loop computes (for a fixed law, the same samples, commands and log but the latency
        column; an adaptive law's design updates arrive at its estimator's pace, so they land
        on other samples; no period jitter or late answers are recorded, as there is no period
        to keep). A UDP run is clocked by its device: True only.
    """

    def __init__(
        self,
        law,
        setpoint: Setpoint,
        link,
        watchdog_s: float = 0.02,
        log_path=None,
        rt_priority: int = 50,
        status: bool | None = None,
        io_text: str = "",
        connect_timeout_s: float = 10.0,
        max_saturation_s: float = 0.05,
        stats_path=None,
        real_time: bool = True,
    ) -> None:
        if not (watchdog_s > 0 and math.isfinite(watchdog_s)):
            raise InputError(f"watchdog_s must be a finite number > 0, got {watchdog_s!r}")
        if not (connect_timeout_s > 0 and math.isfinite(connect_timeout_s)):
            raise InputError(f"connect_timeout_s must be a finite number > 0, got {connect_timeout_s!r}")
        if not (max_saturation_s > 0 and math.isfinite(max_saturation_s)):
            raise InputError(f"max_saturation_s must be a finite number > 0, got {max_saturation_s!r}")
        for name, value in (("watchdog_s", watchdog_s), ("connect_timeout_s", connect_timeout_s)):
            if value > MAX_WAIT_S:
                raise InputError(f"{name} must be at most {MAX_WAIT_S:g} s, got {value!r}")
        if not real_time and isinstance(link, UdpLink):
            raise InputError("real_time must be True for a UDP link: its device keeps the clock")
        if abs(setpoint.dt_s - law.dt) > 1e-12:
            raise InputError(f"the setpoint is sampled at {setpoint.dt_s!r} s, the control law runs at {law.dt!r} s")
        peak = float(np.max(np.abs(setpoint.values)))
        if not law.closed_loop and peak > law.torque_limit:
            raise InputError(
                f"setpoint {setpoint.spec!r} reaches {peak:g} Nm, beyond the torque limit {law.torque_limit:g} Nm"
            )
        self.law = law
        self.setpoint = setpoint
        self.link = link
        self.watchdog_s = float(watchdog_s)
        self.connect_timeout_s = float(connect_timeout_s)
        self.max_saturation_s = float(max_saturation_s)
        self.dt = float(law.dt)
        self.n = int(setpoint.values.size)
        self.max_jump = max(1, math.ceil(self.watchdog_s / self.dt - 1e-9))
        # samples at the limit that stop the run; open loop: never (the setpoint is the command)
        self.max_saturated = max(1, math.ceil(self.max_saturation_s / self.dt - 1e-9)) if law.closed_loop else 0
        self.rt_priority = int(rt_priority)
        self.real_time = bool(real_time)
        self.status = sys.stderr.isatty() if status is None else bool(status)
        self.io_text = io_text
        self.stats_path = None if stats_path is None else str(stats_path)
        self.log = RunLog(log_path)
        self._signal = 0
        self._finishing = False
        self._late_signals: list[str] = []
        self.device = None  # the device's address once known (UDP)
        self.stop_unsent = ""  # why the final safe command could not be sent, if it could not
        # per-sample records for the statistics (preallocated, filled in the loop)
        self.latency = Histogram()
        self.compute = Histogram()
        self.jitter = Histogram()
        self.counts = {
            "samples": 0,
            "answered": 0,
            "lost": 0,
            "duplicate": 0,
            "out_of_order": 0,
            "malformed": 0,
            "malformed_seq_jump": 0,
            "foreign": 0,
            "discarded_at_start": 0,
            "fault_samples": 0,
            "guarded": 0,
            "saturated": 0,
            "late_answers": 0,
            "send_errors": 0,
        }
        self.tracker = SequenceTracker(self.max_jump)

    # signals only set a flag: the loop looks at it between samples. Once the loop has ended
    # they are noted and otherwise ignored, so the log and statistics are still written
    def _on_signal(self, signum, frame) -> None:
        if self._finishing:
            self._late_signals.append(_SIGNAL_REASON[signum][0])
        elif not self._signal:
            self._signal = signum

    def run(self) -> dict:
        """Run to the end or to a stop; returns the statistics (``stats['stop']['exit_code']``)."""
        old = {s: signal.signal(s, self._on_signal) for s in _SIGNAL_REASON}
        try:
            return self._run()
        finally:
            for s, h in old.items():
                signal.signal(s, h)

    def _run(self) -> dict:
        rt = realtime.acquire(self.rt_priority)
        warn = rt.warning()
        if warn:
            print(f"rdht run: warning: {warn}", file=sys.stderr)
        stop = {"reason": "error", "exit_code": EXIT_ERROR, "message": ""}
        error = None
        t_start = time.perf_counter()
        try:
            if isinstance(self.link, UdpLink):
                stop = self._loop_udp()
            else:
                stop = self._loop_twin()
        except Exception as exc:  # any error: safe stop first, then report it
            error = exc
            stop = {"reason": "error", "exit_code": EXIT_ERROR, "message": f"{type(exc).__name__}: {exc}"}
        finally:
            self._finishing = True
            self._send_safe()
            realtime.release(rt)
            if self.status:
                print(file=sys.stderr)
        if self.stop_unsent:  # not a completed run, and said whatever the stop was
            stop = dict(stop, message=f"{stop['message']}; {self.stop_unsent}" if stop["message"] else self.stop_unsent)
            if stop["exit_code"] == EXIT_COMPLETED:
                stop["exit_code"] = EXIT_ERROR
        stats = self._stats(stop, rt, time.perf_counter() - t_start)
        finish = getattr(self.law, "finish", None)  # a law with work beside the loop (--adapt)
        if finish is not None:
            stats.update(finish())
        # an output that cannot be written (disk full, folder gone) is this run's error: it
        # must not hide how the run stopped, nor the other output
        failed = []
        try:
            self.log.close()
        except OSError as exc:
            failed.append(_os_error(exc, self.log.path))
            stats["log"] = None  # not written
        if self._late_signals:
            stats["stop"]["signals_while_finishing"] = list(self._late_signals)
        if failed:
            self._output_failed(stats, failed)
        if self.stats_path is not None:
            try:
                _files.write_text(self.stats_path, json.dumps(stats, indent=1))
            except OSError as exc:
                self._output_failed(stats, [_os_error(exc, self.stats_path)])
        if error is not None:
            stats["stop"]["error"] = error
        return stats

    @staticmethod
    def _output_failed(stats: dict, messages: list) -> None:
        stop = stats["stop"]
        stop.setdefault("output_errors", []).extend(messages)
        if stop["exit_code"] == EXIT_COMPLETED:  # the run is not complete without its outputs
            stop["exit_code"] = EXIT_ERROR

    # -- the per-sample path ---------------------------------------------------------------------
    def _guard(self, u: float, fault: int):
        lim = self.law.torque_limit
        if -lim <= u <= lim:  # False for NaN
            return u, fault
        self.counts["guarded"] += 1
        return self.law.safe_output, fault | FLAG_GUARD

    def _saturation_stop(self, samples: int) -> dict:
        ms = samples * self.dt * 1e3
        return {
            "reason": "saturation",
            "exit_code": EXIT_SATURATION,
            "saturation_ms": ms,
            "message": f"the command was at the torque limit +/-{self.law.torque_limit:g} Nm for {ms:g} ms "
            f"(max saturation {self.max_saturation_s * 1e3:g} ms): the loop is saturated or diverging",
        }

    def _watchdog_stop(self, silence_ns: int) -> dict:
        silence = silence_ns / 1e6
        return {
            "reason": "watchdog",
            "exit_code": EXIT_WATCHDOG,
            "silence_ms": silence,
            "message": f"no measurement for {silence:.1f} ms (watchdog {self.watchdog_s * 1e3:g} ms)",
        }

    def _connect_timeout_stop(self) -> dict:
        return {
            "reason": "connect_timeout",
            "exit_code": EXIT_NO_DEVICE,
            "message": f"no measurement from the device within {self.connect_timeout_s:g} s",
        }

    def _drain(self, sock, buf) -> int:
        """Discard what queued on the socket before the loop: answered now, it would be late."""
        n = 0
        while True:
            try:
                sock.recv_into(buf)
            except BlockingIOError:
                return n
            except ConnectionRefusedError:  # an ICMP report, not a datagram
                continue
            n += 1

    def _wait_udp(self, k: int, deadline: int, connect_deadline: int) -> dict | None:
        """Nothing to read: a stop when the deadline in force has passed, else poll for at
        most the time left (bounded, so that a signal is noticed)."""
        now = time.perf_counter_ns()
        if k < 0:  # before the first measurement: the watchdog is not armed
            if now >= connect_deadline:
                return self._connect_timeout_stop()
            self.link.poll.poll(min((connect_deadline - now) / 1e6, _POLL_MAX_MS))
            return None
        if now >= deadline:
            return self._watchdog_stop(now - deadline + int(self.watchdog_s * 1e9))
        self.link.poll.poll(min((deadline - now) / 1e6, _POLL_MAX_MS))
        return None

    def _deadline_stop(self, k: int, t_rx: int, deadline: int, connect_deadline: int) -> dict | None:
        """A datagram that is ignored does not hold the deadline in force off."""
        if k < 0:
            return self._connect_timeout_stop() if t_rx >= connect_deadline else None
        return self._watchdog_stop(t_rx - deadline + int(self.watchdog_s * 1e9)) if t_rx >= deadline else None

    def _signal_stop(self) -> dict:
        reason, code = _SIGNAL_REASON[self._signal]
        return {"reason": reason, "exit_code": code, "message": f"stopped by {reason.upper()}"}

    def _loop_udp(self) -> dict:
        """Device-clocked: answer every new measurement from the device, step the lost ones."""
        link = self.link
        sock = link.sock
        rx = bytearray(MEASUREMENT_SIZE + 64)
        tx = bytearray(COMMAND.size)
        self.counts["discarded_at_start"] += self._drain(sock, rx)
        print(
            f"rdht run: listening on udp:{_format_address(link.address)}, waiting for the first measurement"
            + (f" from {_format_address(link.device)}" if link.device is not None else ""),
            file=sys.stderr,
            flush=True,
        )
        unpack, pack_into = MEASUREMENT.unpack_from, COMMAND.pack_into
        recv, sendto = sock.recvfrom_into, sock.sendto
        clock = time.perf_counter_ns
        body = _SampleBody(self)
        command, lost, answered = body.command, body.lost, body.answered
        advance = self.tracker.advance
        wd_ns = int(self.watchdog_s * 1e9)
        connect_deadline = clock() + int(self.connect_timeout_s * 1e9)
        n = self.n
        dev = self.device = link.device  # None until the first measurement when no device was given
        k = -1  # index of the last sample the controller stepped
        y_held = 0.0
        deadline = 0
        waited = True
        malformed = late = send_errors = foreign = 0
        last_seq = 0
        try:
            while True:
                if self._signal:
                    return self._signal_stop()
                try:
                    nbytes, src = recv(rx)
                except BlockingIOError:
                    stop = self._wait_udp(k, deadline, connect_deadline)
                    if stop is not None:
                        return stop
                    waited = True
                    continue
                except ConnectionRefusedError:  # an ICMP report of an earlier send, not a datagram
                    continue
                t_rx = clock()
                if src != dev or nbytes != MEASUREMENT_SIZE or not rx.startswith(MEASUREMENT_MAGIC):
                    if dev is None and nbytes == MEASUREMENT_SIZE and rx.startswith(MEASUREMENT_MAGIC):
                        dev = self.device = src  # the first measurement's sender is the device
                    else:
                        if src == dev or dev is None:  # the device's (or, before it, anyone's)
                            malformed += 1
                        else:  # another sender: never answered, never the device
                            foreign += 1
                        stop = self._deadline_stop(k, t_rx, deadline, connect_deadline)
                        if stop is not None:
                            return stop
                        continue
                _, seq, _, tp, to = unpack(rx)
                d = advance(seq)
                if d == 0:  # duplicate, out of order or implausible jump: counted by the tracker
                    if k >= 0 and t_rx >= deadline:
                        return self._watchdog_stop(t_rx - deadline + wd_ns)
                    continue
                if k >= 0 and not waited:  # it was already queued when the last answer left
                    late += 1
                # samples lost before this one: the controller's time advances on the held measurement
                while d > 1 and k < n - 1:
                    k += 1
                    d -= 1
                    lost(k, (seq - d) % SEQ_MODULUS, y_held)
                if k >= n - 1:  # the run ended within the gap
                    break
                k += 1
                u, fault = command(k, tp)
                pack_into(tx, 0, COMMAND_MAGIC, seq, u, fault)
                try:
                    sendto(tx, dev)
                except OSError:
                    send_errors += 1
                t_tx = clock()
                last_seq = seq
                deadline = t_rx + wd_ns
                waited = False
                y_held = tp
                stop = answered(k, seq, tp, to, u, fault, t_tx - t_rx)
                if stop is not None:
                    return stop
                if k >= n - 1:
                    break
                if self.status:
                    body.status(k, malformed, late)
            return {"reason": "completed", "exit_code": EXIT_COMPLETED, "message": ""}
        finally:
            self.counts["malformed"] += malformed
            self.counts["late_answers"] += late
            self.counts["send_errors"] += send_errors
            self.counts["foreign"] += foreign
            body.close()
            if k >= 0:
                self._last = (dev, last_seq)

    def _loop_twin(self) -> dict:
        """Runner-clocked: tick the twin once per period, in real time (or, without the
        clock, one tick after the other)."""
        twin = self.link
        paced = self.real_time
        how = "in real time" if paced else "without the clock (simulated time)"
        print(f"rdht run: running on {self.io_text or 'the twin'} {how}", file=sys.stderr, flush=True)
        clock = time.perf_counter_ns
        sleep = time.sleep
        body = _SampleBody(self)
        command, answered = body.command, body.answered
        jit = self.jitter.add
        period = round(self.dt * 1e9)
        u_prev = self.law.safe_output  # what the device holds before the first command
        late = 0
        k = -1
        t_sched = clock() + period
        try:
            for k in range(self.n):
                if self._signal:
                    k -= 1
                    return self._signal_stop()
                if paced:
                    wait = t_sched - clock()
                    if wait > 0:
                        sleep(wait * 1e-9)
                    jit((clock() - t_sched) * 1e-3)
                tp, to = twin.tick(u_prev)  # the tick: measure, then hold the last command
                t_rx = clock()
                u, fault = command(k, tp)
                u_prev = u
                t_tx = clock()
                t_sched += period
                if paced and t_tx > t_sched:  # answered after the next tick was due
                    late += 1
                stop = answered(k, k, tp, to, u, fault, t_tx - t_rx)
                if stop is not None:
                    return stop
                if self.status:
                    body.status(k, 0, late)
            return {"reason": "completed", "exit_code": EXIT_COMPLETED, "message": ""}
        finally:
            self.counts["late_answers"] += late
            body.close()
            if k >= 0:
                self._last = (None, k)

    def _status_line(self, k, malformed, late, faults, win_max) -> None:
        t = self.tracker
        sys.stderr.write(
            f"\r t {k * self.dt:7.2f} s  samples {k + 1}  lost {t.lost}  dup {t.duplicate}  "
            f"ooo {t.out_of_order}  malformed {malformed + t.implausible}  late {late}  "
            f"faults {faults}  max latency {win_max:6.1f} us "
            + (f" {self.law.status()} " if hasattr(self.law, "status") else "")
        )
        sys.stderr.flush()

    # -- stopping --------------------------------------------------------------------------------
    def _send_safe(self) -> None:
        """The final command to the device (``STOP_COPIES`` identical datagrams): the safe
        output, the seq of the last measurement received from it."""
        last = getattr(self, "_last", None)
        self.final_command = None
        if last is None:
            return
        dev, seq = last
        if isinstance(self.link, UdpLink) and dev is not None:
            data = COMMAND.pack(COMMAND_MAGIC, seq, self.law.safe_output, FLAG_STOP)
            sent, error = 0, None
            for _ in range(STOP_COPIES):
                try:
                    self.link.sock.sendto(data, dev)
                    sent += 1
                except OSError as exc:
                    self.counts["send_errors"] += 1
                    error = exc
            if not sent:  # no copy went out: the device holds its last command
                self.stop_unsent = f"the safe stop could not be sent to the device ({error.strerror or error})"
        self.final_command = {"seq": int(seq), "command_nm": self.law.safe_output, "fault": FLAG_STOP}

    def _stats(self, stop: dict, rt, wall_s: float) -> dict:
        t = self.tracker
        c = self.counts
        k = self.log.rows
        c["samples"] = k
        c["answered"] = k - t.lost
        c["lost"] = t.lost
        c["duplicate"] = t.duplicate
        c["out_of_order"] = t.out_of_order
        c["malformed_seq_jump"] = t.implausible
        c["malformed"] += t.implausible
        answered = max(c["answered"], 1)
        udp = isinstance(self.link, UdpLink)
        stats = {
            "format": "rdht-run-stats",
            "version": 1,
            "io": self.io_text,
            "device": _format_address(self.device) if udp and self.device is not None else None,
            "mode": "closed_loop" if self.law.closed_loop else "open_loop",
            "setpoint": self.setpoint.spec,
            "dt_s": self.dt,
            "planned_samples": self.n,
            "watchdog_ms": self.watchdog_s * 1e3,
            "connect_timeout_s": self.connect_timeout_s if udp else None,
            "max_saturation_ms": self.max_saturation_s * 1e3 if self.law.closed_loop else None,
            "torque_limit_nm": self.law.torque_limit,
            "wall_s": wall_s,
            "stop": dict(stop),
            "final_command": self.final_command,
            "counts": dict(c),
            "late_fraction": c["late_answers"] / answered,
            "saturated_fraction": c["saturated"] / answered,
            "latency_us": self.latency.percentiles(),
            "compute_us": self.compute.percentiles(),
            "period_jitter_us": None if udp else self.jitter.percentiles(),  # None without the clock (none added)
            "realtime": rt.as_dict(),
            "log": self.log.path,
        }
        return stats
