"""Processes for the cross-process tests of rdht run: the runner and rdht serve-twin started as
real processes on 127.0.0.1, the runner in this process beside a scripted device (the test
itself speaking the protocol). Every wait is bounded; nothing here measures time."""

import contextlib
import io
import json
import math
import re
import signal
import socket
import struct
import subprocess
import sys
import threading
import time

from rdht import TorqueController
from rdht.cli import main
from rdht.model.plant import PlantModel

PY = [sys.executable, "-m", "rdht"]
START_TIMEOUT_S = 60.0  # imports on a loaded machine; a bound, not a measurement
# the runner waits this long for the device's first measurement: the emulator is started beside
# the runner and imports for a while (a bound, not a measurement)
CONNECT_TIMEOUT = ["--connect-timeout", "120"]


def write_ctl(path):
    TorqueController.design(PlantModel.from_table1(150), 25.0, 0.7071).save(path)
    return path


def wait_line(stream, text):
    """Read ``stream`` until a line containing ``text``; return that line."""
    lines = []
    t0 = time.monotonic()
    while time.monotonic() - t0 < START_TIMEOUT_S:
        line = stream.readline()
        if not line:
            raise AssertionError(f"process ended before printing {text!r}: {''.join(lines)}")
        lines.append(line)
        if text in line:
            return line
    raise AssertionError(f"no {text!r} within {START_TIMEOUT_S} s")


def start_runner(tmp, name, *args, io="udp:127.0.0.1:0"):
    """``rdht run ... --io IO`` with a log and statistics, once its loop listens; returns
    (process, port, log, stats)."""
    log, stats = tmp / f"{name}.csv", tmp / f"{name}.json"
    proc = subprocess.Popen(
        [*PY, "run", *args, "--io", io, "--log", str(log), "--stats-json", str(stats)],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    line = wait_line(proc.stderr, "listening on udp:")
    port = int(line.split("udp:127.0.0.1:")[1].split(",")[0])
    return proc, port, log, stats


class Emulator:
    """``rdht serve-twin`` sending to ``port`` as a process. A thread reads its progress lines
    (``tick N``, printed after measurement N-1 was sent), so that the test can wait on the
    device's clock and knows the device's latest tick at any moment."""

    def __init__(self, tmp, name, port, *args):
        # SCHED_FIFO when permitted, so a loaded machine does not starve the device's clock (the
        # tests hold without it: they follow the emulator's ticks, not the wall clock)
        self.rec = tmp / f"{name}.rec.json"
        self.proc = subprocess.Popen(
            [
                *PY,
                "serve-twin",
                "--port",
                str(port),
                "--record-last",
                str(self.rec),
                "--rt-priority",
                "60",
                "--progress-every",
                "100",
                *args,
            ],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.address = None
        self.tick = 0
        self._ended = False
        self._changed = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            if line.startswith("tick "):
                with self._changed:
                    self.tick = int(line.split()[1])
                    self._changed.notify_all()
        with self._changed:
            self._ended = True
            self._changed.notify_all()

    def started(self):
        """Wait until it sends measurements; its own address is then known. Returns self."""
        line = wait_line(self.proc.stderr, "sending measurements")
        host, port = line.split(" from udp:")[1].split(" ")[0].rsplit(":", 1)
        self.address = (host, int(port))
        return self

    def wait_ticks(self, n):
        """Block until the emulator has sent ``n`` ticks; returns its latest tick by then."""
        with self._changed:
            if not self._changed.wait_for(lambda: self.tick >= n or self._ended, START_TIMEOUT_S + n * 1e-3):
                raise AssertionError(f"the emulator did not reach tick {n} (at {self.tick})")
            if self.tick < n:
                raise AssertionError(f"the emulator ended early, at tick {self.tick}")
            return self.tick

    def stop(self, after_ticks=100):
        """SIGTERM once it has sent ``after_ticks`` more ticks (they take in what it received
        before, the runner's safe stop among it), then its record (it ends cleanly, exit 0)."""
        self.wait_ticks(self.tick + after_ticks)
        self.proc.send_signal(signal.SIGTERM)
        rc, err = self.wait()
        assert rc == 0, err
        return json.loads(self.rec.read_text())

    def wait(self, timeout=180):
        """Wait for the process to end; (exit code, the rest of its stderr)."""
        err = self.proc.stderr.read()
        self.proc.wait(timeout)
        self._reader.join(timeout)
        return self.proc.returncode, err


def finish(proc, timeout=180):
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err


class _Listening(io.StringIO):
    """The stderr of an in-process run: says when the runner's loop listens, and on which port
    (the line is printed once the loop is about to read the device's first measurement)."""

    def __init__(self):
        super().__init__()
        self.port = None
        self.ready = threading.Event()

    def write(self, s):
        n = super().write(s)
        if not self.ready.is_set():
            m = re.search(r"listening on udp:127\.0\.0\.1:(\d+)", self.getvalue())
            if m:
                self.port = int(m.group(1))
                self.ready.set()
        return n


def run_in_process(argv, device):
    """``rdht run ARGV`` in this process (in the main thread, which holds the signal handlers)
    with ``device(port)`` in a thread once the loop listens; returns (exit code, stderr,
    ``device``'s result). An exception of ``device`` is raised here."""
    err = _Listening()
    result = {}

    def play():
        try:
            if not err.ready.wait(START_TIMEOUT_S):
                raise AssertionError("the runner never listened")
            result["value"] = device(err.port)
        except BaseException as exc:  # raised in the caller's thread, below
            result["error"] = exc

    th = threading.Thread(target=play, daemon=True)
    th.start()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(argv)
    th.join(START_TIMEOUT_S)
    if "error" in result:
        raise result["error"]
    return rc, err.getvalue(), result.get("value")


def free_udp_port():
    """A port nothing on 127.0.0.1 uses at the moment (bound and released)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def measurement(seq, tp, t_s=None):
    return struct.pack("<4sIddd", b"RDHM", seq % 2**32, seq * 1e-3 if t_s is None else t_s, tp, math.nan)


def command(seq, u, fault=0):
    return struct.pack("<4sIdI", b"RDHC", seq % 2**32, u, fault)


class ScriptedDevice:
    """The test as the device: sends measurements to the runner, reads its answers (lockstep)."""

    def __init__(self, timeout_s=10.0):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(timeout_s)
        self.address = self.sock.getsockname()
        self.dest = None
        self.y = 0.0

    def meas(self, seq, tp=None):
        self.sock.sendto(measurement(seq, self.y if tp is None else tp), self.dest)

    def answer(self):
        data, _ = self.sock.recvfrom(64)
        assert len(data) == 20
        magic, seq, u, fault = struct.unpack("<4sIdI", data)
        assert magic == b"RDHC"
        self.y = 0.5 * self.y + 0.5 * u  # a crude plant, so the loop has something to do
        return seq, u, fault

    def close(self):
        self.sock.close()


def nothing_received(sock) -> bool:
    """No datagram waits on ``sock`` (loopback delivers a datagram within its sendto, so after
    the sender has exited, anything ever sent to ``sock`` would be queued)."""
    sock.setblocking(False)
    try:
        sock.recvfrom(64)
    except BlockingIOError:
        return True
    return False
