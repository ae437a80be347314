"""``rdht serve-twin``: the digital twin played as a bench device speaking the wire protocol.

Device-clocked like the hardware: every sample period (resynchronised, not caught up in a
burst, when this process was not scheduled in time; the slips are counted) it takes the
command the protocol's device-side rule picks among those received since the last tick
(:class:`.protocol.CommandGate`: the newest ``seq`` it sent within the window), ticks the twin
with it (:class:`rdht.twin.live.LiveTwin`: measure, then hold the command for the period) and
sends the measurement to the runner. Packets are dropped at random in both directions with
probability ``drop`` (seeded). It records what it received, the last command above all, so a
test can check the safe stop, and how old each command's ``seq`` was when it arrived; a
command that is not finite or beyond the motor's limit is counted and not applied.
"""

from __future__ import annotations

import json
import math
import random
import signal
import socket
import sys
import time

from rdht import _files
from rdht._validate import InputError

from . import realtime
from .protocol import (
    COMMAND,
    COMMAND_MAGIC,
    COMMAND_SIZE,
    COMMAND_WINDOW_S,
    FAULT_STOP,
    MEASUREMENT,
    MEASUREMENT_MAGIC,
    SEQ_MODULUS,
    CommandGate,
)


class Emulator:
    """The device. ``port``/``host``: where the runner listens.

    Parameters
    ----------
    host, port : str, int
        The runner's address.
    twin : rdht.twin.live.LiveTwin
    drop : float
        Probability in [0, 1) of dropping each datagram (either direction).
    seed : int
        Seeds the drops.
    torque_limit : float
        Commands beyond +/- this (Nm) are counted as invalid and not applied.
    command_window_s : float
        The device-side rule's window, s (> 0): a command is applied only for a measurement
        sent within it.
    """

    def __init__(
        self,
        host: str,
        port: int,
        twin,
        drop: float = 0.0,
        seed: int = 0,
        torque_limit: float = 19.6,
        command_window_s: float = COMMAND_WINDOW_S,
    ) -> None:
        if not (0.0 <= drop < 1.0):
            raise InputError(f"drop must be a probability in [0, 1), got {drop!r}")
        if not (command_window_s > 0 and math.isfinite(command_window_s)):
            raise InputError(f"command_window_s must be a finite number > 0 s, got {command_window_s!r}")
        if round(command_window_s / twin.dt) >= SEQ_MODULUS // 2:  # the rule counts it in seqs
            raise InputError(f"command_window_s must be under 2**31 ticks of {twin.dt:g} s, got {command_window_s!r}")
        if not (0 < port <= 65535):
            raise InputError(f"port must lie in 1-65535, got {port!r}")
        family, _, _, _, self.target = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)[0]
        self.sock = socket.socket(family, socket.SOCK_DGRAM)
        loopback = self.target[0] in ("127.0.0.1", "::1")
        self.sock.bind((self.target[0] if loopback else ("::" if family == socket.AF_INET6 else "0.0.0.0"), 0))
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()[:2]  # where its measurements come from
        self.twin = twin
        self.drop = float(drop)
        self.rng = random.Random(seed)
        self.torque_limit = float(torque_limit)
        self.dt = twin.dt
        self.window = max(1, round(command_window_s / self.dt))
        self.record = {
            "command_window_ticks": self.window,
            "measurements_sent": 0,
            "measurements_dropped": 0,
            "commands_received": 0,
            "commands_dropped": 0,
            "commands_applied": 0,
            "commands_stale": 0,
            "commands_unsolicited": 0,
            "commands_invalid": 0,
            "malformed": 0,
            "last_command": None,
            "last_applied": None,
            "max_abs_applied_nm": 0.0,
            "first_command_age_ticks": None,
            "command_age_ticks": {},
        }
        self._stop = 0

    def _on_signal(self, signum, frame) -> None:
        self._stop = signum  # the loop stops before its next tick

    def serve(self, duration_s: float | None = None, rt_priority: int = 0, progress_every: int = 0) -> dict:
        """Run until SIGINT/SIGTERM/SIGHUP (or ``duration_s``); returns the record.
        ``rt_priority`` > 0 asks for SCHED_FIFO and mlockall, as the runner does;
        ``progress_every`` > 0 prints ``tick N`` on stdout every that many ticks."""
        rt = realtime.acquire(rt_priority)
        if rt.warning():
            print(f"rdht serve-twin: warning: {rt.warning()}", file=sys.stderr)
        self.record["realtime"] = rt.as_dict()
        old = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
        self._gate = CommandGate(self.window)
        self._ages = {}  # ticks between sending a measurement and receiving its command (solicited ones)
        self._first_age = None
        self._max_applied = 0.0
        self._command = 0.0
        self._last = None
        rx = bytearray(256)
        tx = bytearray(MEASUREMENT.size)
        period = round(self.dt * 1e9)
        n_max = None if duration_s is None else round(duration_s / self.dt)
        clock = time.perf_counter_ns
        t_next = clock()
        k = 0
        half = period // 2
        late_ticks = max_late = 0
        try:
            while not self._stop and (n_max is None or k < n_max):
                wait = t_next - clock()
                if wait > 0:
                    time.sleep(wait * 1e-9)
                now = clock()
                late_ns = now - t_next
                if late_ns > max_late:
                    max_late = late_ns
                if late_ns > half:
                    # the emulator's clock slipped (this process was not scheduled): tick now and
                    # go on from here, rather than catch up in a burst no real device would send
                    late_ticks += 1
                    t_next = now
                self._take_commands(k, rx)
                tp, to = self.twin.tick(self._command)
                self._send_measurement(k, tp, to, tx)
                k += 1
                t_next += period
                if progress_every and k % progress_every == 0:
                    print(f"tick {k}", flush=True)
        finally:
            realtime.release(rt)
            for s, h in old.items():
                signal.signal(s, h)
            self.sock.close()
        return self._finish_record(k, late_ticks, max_late)

    def _take_commands(self, k: int, rx: bytearray) -> None:
        """Every command that arrived since the last tick, before tick ``k``: the newest valid
        one the device-side rule accepts becomes the command applied."""
        rec = self.record
        lim = self.torque_limit
        while True:
            try:
                nbytes, _ = self.sock.recvfrom_into(rx)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # e.g. an ICMP port-unreachable from a runner not yet up
                continue
            if nbytes != COMMAND_SIZE or not rx.startswith(COMMAND_MAGIC):
                rec["malformed"] += 1
                continue
            if self.drop and self.rng.random() < self.drop:
                rec["commands_dropped"] += 1
                continue
            _, seq, u, fault = COMMAND.unpack_from(rx)
            rec["commands_received"] += 1
            self._last = (seq, u, fault)
            if not (-lim <= u <= lim):
                rec["commands_invalid"] += 1
                continue
            verdict = self._gate.accept(seq, (k - 1) % SEQ_MODULUS if k else None, fault & FAULT_STOP)
            if verdict == "unsolicited":
                rec["commands_unsolicited"] += 1
                continue
            age = (k - seq) % SEQ_MODULUS
            self._ages[age] = self._ages.get(age, 0) + 1
            if self._first_age is None:
                self._first_age = age
            if verdict == "stale":
                rec["commands_stale"] += 1
                continue
            self._command = u
            if abs(u) > self._max_applied:
                self._max_applied = abs(u)
            rec["commands_applied"] += 1

    def _send_measurement(self, k: int, tp: float, to: float, tx: bytearray) -> None:
        """Tick ``k``'s measurement to the runner, unless the drop draw takes it."""
        rec = self.record
        if self.drop and self.rng.random() < self.drop:
            rec["measurements_dropped"] += 1
            return
        MEASUREMENT.pack_into(tx, 0, MEASUREMENT_MAGIC, k % SEQ_MODULUS, k * self.dt, tp, to)
        try:
            self.sock.sendto(tx, self.target)
            rec["measurements_sent"] += 1
        except OSError:
            pass

    def _finish_record(self, ticks: int, late_ticks: int, max_late_ns: int) -> dict:
        """The record once the device has stopped."""
        rec = self.record
        rec["ticks"] = ticks
        rec["late_ticks"] = late_ticks  # clock slips of half a period or more (then resynchronised)
        rec["max_late_us"] = max_late_ns * 1e-3
        last = self._last
        if last is not None:
            rec["last_command"] = {"seq": last[0], "command_nm": last[1], "fault": last[2]}
        if self._gate.applied is not None:
            rec["last_applied"] = {"seq": self._gate.applied, "command_nm": self._command}
        rec["max_abs_applied_nm"] = self._max_applied
        rec["first_command_age_ticks"] = self._first_age
        rec["command_age_ticks"] = {str(a): c for a, c in sorted(self._ages.items())}
        names = {signal.SIGINT: "sigint", signal.SIGTERM: "sigterm", signal.SIGHUP: "sighup"}
        rec["stopped_by"] = names.get(self._stop, "duration")
        return rec


def write_record(path: str, record: dict) -> None:
    """The record as JSON, atomically."""
    _files.write_text(path, json.dumps(record, indent=1))
