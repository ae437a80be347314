"""Real-time hygiene for the loop: SCHED_FIFO and mlockall when the process may have them, a
short time slice (Linux 6.12+, granted to any process) for when SCHED_FIFO is not, garbage
collector off (with no collection before: the loop allocates nothing per sample); one warning
line when something is refused."""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import gc
import os
import platform
import sys
from dataclasses import dataclass, field

_MCL_CURRENT, _MCL_FUTURE = 1, 2
#: the loop's time slice under the ordinary scheduler, ns. The fair scheduler (EEVDF) lets a
#: running task finish its slice before a waking one of equal or longer slice runs, so a loop
#: woken while another process computes waits up to that process's slice (1.4 ms by default on
#: two cores); a waking task with a shorter slice preempts it at once
LOOP_SLICE_NS = 100_000
_SCHED_ATTR_NR = {"x86_64": (314, 315), "aarch64": (274, 275)}  # sched_setattr, sched_getattr


class _SchedAttr(ctypes.Structure):
    _fields_ = [
        ("size", ctypes.c_uint32),
        ("policy", ctypes.c_uint32),
        ("flags", ctypes.c_uint64),
        ("nice", ctypes.c_int32),
        ("priority", ctypes.c_uint32),
        ("runtime", ctypes.c_uint64),
        ("deadline", ctypes.c_uint64),
        ("period", ctypes.c_uint64),
        ("util_min", ctypes.c_uint32),
        ("util_max", ctypes.c_uint32),
    ]


@dataclass
class Realtime:
    """What the loop obtained: ``sched_fifo`` (with ``priority``), ``mlockall``, ``gc_disabled``;
    ``refused`` holds one reason per refused request."""

    sched_fifo: bool = False
    priority: int = 0
    mlockall: bool = False
    gc_disabled: bool = False
    refused: list = field(default_factory=list)
    slice_us: float | None = None
    _old_policy: tuple | None = None
    _old_slice_ns: int | None = None

    def as_dict(self) -> dict:
        """What was asked for and obtained, for the run's statistics (``slice_us`` when the
        short time slice was asked for: what the kernel reports, or None when refused)."""
        out = {
            "sched_fifo": self.sched_fifo,
            "priority": self.priority,
            "mlockall": self.mlockall,
            "gc_disabled": self.gc_disabled,
            "refused": list(self.refused),
        }
        if self._old_slice_ns is not None or any("time slice" in r for r in self.refused):
            out["slice_us"] = self.slice_us
        return out

    def warning(self) -> str | None:
        """The one line to print when a request was refused."""
        if not self.refused:
            return None
        return "real-time set-up incomplete, running anyway: " + "; ".join(self.refused)


def _libc():
    return ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)


def _slice_ns(libc, new_ns: int | None = None) -> int:
    """The calling thread's fair-scheduler time slice, ns, after setting it to ``new_ns`` when
    given (sched_setattr with its policy and nice kept); OSError when refused."""
    set_nr, get_nr = _SCHED_ATTR_NR[platform.machine()]
    attr = _SchedAttr()
    if libc.syscall(get_nr, 0, ctypes.byref(attr), ctypes.sizeof(attr), 0) != 0:
        raise OSError(ctypes.get_errno(), os.strerror(ctypes.get_errno()))
    if new_ns is not None:
        attr.size, attr.runtime = ctypes.sizeof(attr), int(new_ns)
        if libc.syscall(set_nr, 0, ctypes.byref(attr), 0) != 0:
            raise OSError(ctypes.get_errno(), os.strerror(ctypes.get_errno()))
        return _slice_ns(libc)
    return int(attr.runtime)


def _short_slice(rt: Realtime) -> None:
    """Ask for :data:`LOOP_SLICE_NS` under the ordinary scheduler (before SCHED_FIFO, which
    makes it moot when granted)."""
    if not (sys.platform.startswith("linux") and platform.machine() in _SCHED_ATTR_NR):
        return
    try:
        libc = _libc()
        old = _slice_ns(libc)
        got = _slice_ns(libc, LOOP_SLICE_NS)
    except (OSError, AttributeError) as exc:
        rt.refused.append(f"short time slice refused ({exc})")
        return
    rt._old_slice_ns = old
    rt.slice_us = got * 1e-3
    if got != LOOP_SLICE_NS:
        rt.refused.append(f"short time slice not supported by this kernel (slice {got * 1e-3:g} us)")


def acquire(priority: int) -> Realtime:
    """Ask for SCHED_FIFO at ``priority`` (0: do not ask) and mlockall, disable the GC."""
    rt = Realtime()
    if priority > 0:
        _short_slice(rt)
        # lock the memory first, at normal priority: faulting in every mapped page takes a
        # while, and at SCHED_FIFO it would starve the rest of the machine meanwhile
        try:
            libc = _libc()
            if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) == 0:
                rt.mlockall = True
            else:
                rt.refused.append(f"mlockall refused ({os.strerror(ctypes.get_errno())})")
        except (OSError, AttributeError) as exc:
            rt.refused.append(f"mlockall not available ({exc})")
        if hasattr(os, "sched_setscheduler"):
            try:
                old = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
                rt.sched_fifo, rt.priority, rt._old_policy = True, int(priority), old
            except OSError as exc:
                rt.refused.append(f"SCHED_FIFO refused ({exc.strerror or exc})")
        else:
            rt.refused.append("SCHED_FIFO not available on this platform")
    # no collection first: a full one walks every object of the process (numpy's, scipy's and
    # numba's among them), which takes a noticeable part of a second before the loop can start,
    # and frees nothing the loop uses (it allocates nothing per sample)
    gc.disable()
    rt.gc_disabled = True
    return rt


def release(rt: Realtime) -> None:
    """Back to normal scheduling, memory and GC (before writing files at the end)."""
    if rt.sched_fifo and rt._old_policy is not None:
        with contextlib.suppress(OSError):
            os.sched_setscheduler(0, rt._old_policy[0], os.sched_param(rt._old_policy[1]))
    if rt._old_slice_ns is not None:
        with contextlib.suppress(OSError, AttributeError):
            _slice_ns(_libc(), rt._old_slice_ns)
    if rt.mlockall:
        with contextlib.suppress(OSError, AttributeError):
            _libc().munlockall()
    if rt.gc_disabled:
        gc.enable()
