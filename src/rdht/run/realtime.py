"""Real-time hygiene for the loop: SCHED_FIFO and mlockall when the process may have them,
garbage collector off; one warning line when something is refused."""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import gc
import os
from dataclasses import dataclass, field

_MCL_CURRENT, _MCL_FUTURE = 1, 2


@dataclass
class Realtime:
    """What the loop obtained: ``sched_fifo`` (with ``priority``), ``mlockall``, ``gc_disabled``;
    ``refused`` holds one reason per refused request."""

    sched_fifo: bool = False
    priority: int = 0
    mlockall: bool = False
    gc_disabled: bool = False
    refused: list = field(default_factory=list)
    _old_policy: tuple | None = None

    def as_dict(self) -> dict:
        """What was asked for and obtained, for the run's statistics."""
        return {
            "sched_fifo": self.sched_fifo,
            "priority": self.priority,
            "mlockall": self.mlockall,
            "gc_disabled": self.gc_disabled,
            "refused": list(self.refused),
        }

    def warning(self) -> str | None:
        """The one line to print when a request was refused."""
        if not self.refused:
            return None
        return "real-time set-up incomplete, running anyway: " + "; ".join(self.refused)


def _libc():
    return ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)


def acquire(priority: int) -> Realtime:
    """Ask for SCHED_FIFO at ``priority`` (0: do not ask) and mlockall, disable the GC."""
    rt = Realtime()
    if priority > 0:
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
    gc.collect()
    gc.disable()
    rt.gc_disabled = True
    return rt


def release(rt: Realtime) -> None:
    """Back to normal scheduling, memory and GC (before writing files at the end)."""
    if rt.sched_fifo and rt._old_policy is not None:
        with contextlib.suppress(OSError):
            os.sched_setscheduler(0, rt._old_policy[0], os.sched_param(rt._old_policy[1]))
    if rt.mlockall:
        with contextlib.suppress(OSError, AttributeError):
            _libc().munlockall()
    if rt.gc_disabled:
        gc.enable()
