"""The bench's wire protocol: one little-endian UDP datagram per sample each way.

device -> runner, 32 bytes: ``struct.pack("<4sIddd", b"RDHM", seq, t_device_s, T_p_nm, T_o_nm)``
runner -> device, 20 bytes: ``struct.pack("<4sIdI", b"RDHC", seq, command_nm, fault)``

The device is the clock: it sends a measurement every sample period; ``seq`` of a command
echoes the measurement it answers. The device-side rule: at each tick the device applies,
of the commands received since the last tick, the one for the newest ``seq`` among the
measurements it sent within the last ``COMMAND_WINDOW_S``, unless it already applied one for
a newer ``seq`` (or the stop, fault bit ``FAULT_STOP``, for that ``seq`` and this one is not a stop). A command for a ``seq`` the device has not sent (yet, or for longer than the
window) is never applied and never makes a later command look stale, so no datagram, forged
or corrupted, can lock the runner out; the runner's safe stop (the ``seq`` of the last
measurement it received) is applied as long as that measurement is younger than the window.
"""

from __future__ import annotations

import struct
from typing import NamedTuple

from rdht._validate import InputError

MEASUREMENT = struct.Struct("<4sIddd")
COMMAND = struct.Struct("<4sIdI")
MEASUREMENT_MAGIC = b"RDHM"
COMMAND_MAGIC = b"RDHC"
MEASUREMENT_SIZE = MEASUREMENT.size  # 32
COMMAND_SIZE = COMMAND.size  # 20
SEQ_MODULUS = 2**32
#: the command's ``fault`` bit of the runner's final safe command (the stop)
FAULT_STOP = 1024
#: the device-side window, s: a command is applied only for a measurement sent this recently
#: (longer than the runner's watchdog, so the safe stop after a watchdog trip still counts)
COMMAND_WINDOW_S = 0.1


class Measurement(NamedTuple):
    """One decoded measurement datagram (device to runner)."""

    seq: int
    t_device_s: float
    T_p_nm: float
    T_o_nm: float


class Command(NamedTuple):
    """One decoded command datagram (runner to device)."""

    seq: int
    command_nm: float
    fault: int


def pack_measurement(seq: int, t_device_s: float, T_p_nm: float, T_o_nm: float = float("nan")) -> bytes:
    """The device's datagram (``T_o_nm`` NaN when there is no load cell)."""
    return MEASUREMENT.pack(MEASUREMENT_MAGIC, seq % SEQ_MODULUS, t_device_s, T_p_nm, T_o_nm)


def unpack_measurement(data) -> Measurement | None:
    """The measurement in ``data``, or None when its size or magic is wrong."""
    if len(data) != MEASUREMENT_SIZE:
        return None
    magic, seq, t, tp, to = MEASUREMENT.unpack_from(data)
    if magic != MEASUREMENT_MAGIC:
        return None
    return Measurement(seq, t, tp, to)


def pack_command(seq: int, command_nm: float, fault: int = 0) -> bytes:
    """The runner's datagram answering measurement ``seq``."""
    return COMMAND.pack(COMMAND_MAGIC, seq % SEQ_MODULUS, command_nm, fault)


def unpack_command(data) -> Command | None:
    """The command in ``data``, or None when its size or magic is wrong."""
    if len(data) != COMMAND_SIZE:
        return None
    magic, seq, u, fault = COMMAND.unpack_from(data)
    if magic != COMMAND_MAGIC:
        return None
    return Command(seq, u, fault)


def seq_newer_or_equal(seq: int, ref: int) -> bool:
    """``seq`` is not older than ``ref`` (modulo 2**32, the half-range rule)."""
    return (seq - ref) % SEQ_MODULUS < SEQ_MODULUS // 2


class CommandGate:
    """The device-side rule: which received command a device applies.

    Parameters
    ----------
    window : int
        Measurements (>= 1) a command may answer: the ``window`` newest the device sent.
    """

    def __init__(self, window: int) -> None:
        if not (isinstance(window, int) and 1 <= window < SEQ_MODULUS // 2):
            raise InputError(f"window must be an integer in [1, 2**31), got {window!r}")
        self.window = window
        self.applied: int | None = None  # seq of the command applied last
        self.stopped = False  # that command was a stop

    def accept(self, seq: int, newest_sent: int | None, stop: bool = False) -> str:
        """``"apply"``, ``"stale"`` (a command for a newer seq was applied) or ``"unsolicited"``
        (``seq`` is not among the ``window`` newest sent; ``newest_sent`` None: none sent yet).
        A command for the seq already applied is applied again (the safe stop repeats it),
        except a command that is not a stop (``stop``: its ``fault`` has ``FAULT_STOP``) after
        the stop for that seq: a duplicated or replayed answer cannot undo the stop."""
        if newest_sent is None:
            return "unsolicited"
        age = (newest_sent - seq) % SEQ_MODULUS
        if age >= self.window:
            return "unsolicited"
        if self.applied is not None:
            applied_age = (newest_sent - self.applied) % SEQ_MODULUS
            if applied_age < age or (applied_age == age and self.stopped and not stop):
                return "stale"
        self.applied = seq
        self.stopped = bool(stop)
        return "apply"
