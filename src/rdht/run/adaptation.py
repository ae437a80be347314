"""``rdht run --adapt``: the adaptive predictor beside the 1 ms path.

The 1 ms path (:class:`AdaptiveLaw`, the runner's control law) adds the dither to the
setpoint, steps the controller's compiled kernel, and records (setpoint, command, measurement)
into a preallocated shared-memory ring: three stores and a counter, no allocation, no lock.
Between two samples it looks at one mailbox word; when the estimator has posted a new design
it installs it there (:func:`rdht.control.adaptive.set_coefficients`, bumpless).

The estimator is a separate process (its own interpreter: the estimate's numerics never hold
the 1 ms path's GIL) that only reads the ring. It starts up (imports, a first estimate on a
synthetic window) before the loop starts, then runs beside it (SCHED_BATCH):
the windows end on a grid of one hop; it copies the window, estimates, decides
(:class:`rdht.control.adaptive.Adaptation`), posts a design when one is certified, waits until
the 1 ms path has installed it and takes the sample it did so at as the design change within
later windows, and writes the ``<log>.adapt.csv`` rows. At the end it writes its summary, the
``"adaptation"`` section of stats.json.
"""

from __future__ import annotations

import contextlib
import json
import math
import multiprocessing as mp
import os
import resource
import tempfile
import time
from multiprocessing import shared_memory

import numpy as np

from rdht import _files
from rdht._validate import InputError
from rdht.control import equations as eq
from rdht.control.adaptive import LOG_COLUMNS, Adaptation, AdaptiveController, AdaptSettings, dither, set_coefficients
from rdht.run import realtime

#: status words shared with the estimator: posted design sequence number, the design acknowledged
#: by the 1 ms path, stop request, counters (updates, rejected, fallbacks, starved, estimates),
#: whether the last estimate was informative, the installed target (Hz), estimator ready, the
#: sample at which the 1 ms path installed the acknowledged design
_SEQ, _ACK, _STOP, _UPD, _REJ, _FB, _STARVED, _NEST, _INFORMATIVE, _TARGET, _READY, _AT = range(12)
_NSTATUS = 12
_NP = len(eq.PARAMS)
_INT_PARAMS = tuple(i for i, n in enumerate(eq.PARAMS) if eq.FIELDS[n].type == "int")


class AdaptiveLaw:
    """The runner's control law with adaptation: the interface of
    :class:`rdht.run.runner.ClosedLoop` (``step``, ``dt``, ``torque_limit``, ``safe_output``,
    ``fault``), plus :meth:`start`, :meth:`stop` and :meth:`status`.

    Parameters
    ----------
    ctl_path : str
        The controller file (its design is the certified start).
    settings : AdaptSettings
    duration_s : float
        Planned run length, s (sizes nothing; the ring is a fixed window plus margin).
    log_path : str, optional
        The run log; the estimates go to ``<log>.adapt.csv`` beside it.
    delay_includes_link : bool
        Whether the command reaches the plant one tick after it is computed (the device link of
        ``rdht run``); recorded with the final estimate.
    """

    closed_loop = True

    def __init__(
        self,
        ctl_path: str,
        settings: AdaptSettings,
        log_path: str | None = None,
        delay_includes_link: bool = True,
    ) -> None:
        from rdht.control.controller import TorqueController

        base = TorqueController.load(ctl_path)
        self.controller = AdaptiveController(base, base.model.delay_s + settings.max_extra_delay_s)
        Adaptation(self.controller, settings)  # validates the window against the FIR now
        self.settings = settings
        self.ctl_path = ctl_path
        self.log_path = log_path
        self.delay_includes_link = bool(delay_includes_link)
        self.dt = self.controller.dt
        self.torque_limit = self.controller.torque_limit
        self.safe_output = self.controller.config.safe_output
        win = round(settings.window_s / self.dt)
        self.n_ring = 1 << max(12, math.ceil(math.log2(win + round(4.0 / self.dt))))
        d = dither(settings.dither_nm, self.dt) if settings.dither_nm > 0 else np.zeros(1)
        self._dither = d
        self._shm = None
        self._buf = None
        self._proc = None
        self._summary_path = None

    def attach(self) -> None:
        """Allocate the shared ring and bind the per-sample path to it (:meth:`start` does it;
        nothing is allocated before, so a law that never runs leaves nothing behind)."""
        if self._shm is not None:
            return
        self._shm = shared_memory.SharedMemory(create=True, size=8 * (3 * self.n_ring + 1 + _NSTATUS + _NP))
        buf = np.ndarray((3 * self.n_ring + 1 + _NSTATUS + _NP,), dtype=np.float64, buffer=self._shm.buf)
        buf[:] = 0.0
        self._buf = buf
        self._build_step()

    def _build_step(self) -> None:
        n, mask = self.n_ring, self.n_ring - 1
        buf = self._buf
        r_ring, u_ring, y_ring = buf[:n], buf[n : 2 * n], buf[2 * n : 3 * n]
        head = buf[3 * n : 3 * n + 1]
        status = buf[3 * n + 1 : 3 * n + 1 + _NSTATUS]
        box = buf[3 * n + 1 + _NSTATUS :]
        s = self.controller.state
        from rdht.control import kernel

        ks = kernel.step
        d = self._dither.tolist()  # Python floats: the sum with the setpoint allocates no numpy scalar
        nd = len(d)
        state = {"k": 0}
        install = self._install

        def step(setpoint: float, measurement: float) -> float:
            k = state["k"]
            if status[_SEQ] != status[_ACK]:  # a design posted by the estimator: install it first
                install(box, status, k)
            r = setpoint + d[k % nd]
            u = ks(s, r, measurement)
            i = k & mask
            r_ring[i] = r
            u_ring[i] = u
            y_ring[i] = measurement
            state["k"] = k + 1
            head[0] = k + 1
            return u

        self.step = step

    def step(self, setpoint: float, measurement: float) -> float:
        """One sample: dither added, the kernel stepped, (r, u, y) recorded (bound per instance
        by :meth:`attach`)."""
        raise RuntimeError("AdaptiveLaw.step before attach() or start()")

    def _install(self, box, status, k: int) -> None:
        vals = box.tolist()
        coeffs = {n: (int(vals[i]) if i in _INT_PARAMS else vals[i]) for i, n in enumerate(eq.PARAMS)}
        set_coefficients(self.controller.state, coeffs)
        status[_AT] = k  # sample k is the first under the new design: where the estimator's stage 1 splits
        status[_ACK] = status[_SEQ]

    def fault(self) -> int:
        """The controller's fault flag (0: none)."""
        return self.controller.fault

    # -- the estimator process -----------------------------------------------------------------
    def start(self) -> None:
        """Start the estimator process (before the loop; it loads numpy/scipy on its own)."""
        self.attach()
        fd, self._summary_path = tempfile.mkstemp(prefix="rdht_adapt_", suffix=".json")
        os.close(fd)
        csv = None if self.log_path is None else adapt_log_path(self.log_path)
        ctx = mp.get_context("spawn")
        self._proc = ctx.Process(
            target=_estimator_main,
            args=(
                self._shm.name,
                self.n_ring,
                self.ctl_path,
                self.settings,
                csv,
                self._summary_path,
                self.delay_includes_link,
            ),
            daemon=True,
        )
        self._proc.start()
        status = self._status()
        t_end = time.monotonic() + 60.0
        while status[_READY] == 0.0:  # the child has imported and compiled what it needs
            if not self._proc.is_alive() or time.monotonic() > t_end:
                raise RuntimeError("the adaptation's estimator process did not start")
            time.sleep(0.01)

    def _status(self):
        n = self.n_ring
        return self._buf[3 * n + 1 : 3 * n + 1 + _NSTATUS]

    def status(self) -> str:
        """A short status for the runner's status line."""
        st = self._status()
        ex = "" if st[_NEST] == 0 or st[_INFORMATIVE] else ", not enough excitation (design kept)"
        return (
            f"adapt: target {st[_TARGET]:.1f} Hz, updates {int(st[_UPD])}, fallbacks {int(st[_FB])}, "
            f"rejected {int(st[_REJ])}{ex}"
        )

    def finish(self) -> dict:
        """What the runner adds to its statistics when the loop has ended: ``{"adaptation": ...}``."""
        return {"adaptation": self.stop()}

    def stop(self) -> dict:
        """Stop the estimator and return the ``"adaptation"`` section of stats.json (idempotent:
        a second call returns what the first did)."""
        if self._shm is None:
            return getattr(self, "_final", {"status": "not started"})
        summary = {}
        try:
            if self._proc is not None:
                self._status()[_STOP] = 1.0
                self._proc.join(timeout=30.0)
                if self._proc.is_alive():
                    self._proc.terminate()
                    self._proc.join(timeout=5.0)
                if self._summary_path and os.path.getsize(self._summary_path) > 0:
                    with open(self._summary_path, encoding="utf-8") as fh:
                        summary = json.load(fh)
        finally:
            if self._summary_path:
                with contextlib.suppress(OSError):
                    os.unlink(self._summary_path)
            st = self._status().copy()  # after the join: the estimator's last counters
            self._buf = None
            self._shm.close()
            self._shm.unlink()
            self._shm = None
        if not summary:  # the estimator did not write its summary: what the status words hold
            summary = {
                "updates": int(st[_UPD]),
                "rejected": int(st[_REJ]),
                "fallbacks": int(st[_FB]),
                "starved": int(st[_STARVED]),
                "estimates": int(st[_NEST]),
                "final_estimate": None,
                "status": "the estimator process did not finish its report in time",
            }
        self._final = summary
        return summary


def adapt_log_path(log_path: str) -> str:
    """``<log>.adapt.csv`` of a run log ``<log>.csv``."""
    root = log_path[:-4] if log_path.lower().endswith(".csv") else log_path
    return root + ".adapt.csv"


def _estimator_main(shm_name, n_ring, ctl_path, settings, csv_path, summary_path, includes_link) -> None:
    """The estimator process: read the ring every hop, estimate, decide, post, log."""
    from rdht.control.controller import TorqueController

    shm = shared_memory.SharedMemory(name=shm_name)
    try:
        buf = np.ndarray((3 * n_ring + 1 + _NSTATUS + _NP,), dtype=np.float64, buffer=shm.buf)
        n = n_ring
        rings = (buf[:n], buf[n : 2 * n], buf[2 * n : 3 * n])
        head = buf[3 * n : 3 * n + 1]
        status = buf[3 * n + 1 : 3 * n + 1 + _NSTATUS]
        box = buf[3 * n + 1 + _NSTATUS :]
        # the design work only: the compiled kernel runs in the loop's process, not here
        base = TorqueController.load(ctl_path, design_only=True)
        ctl = AdaptiveController(base, base.model.delay_s + settings.max_extra_delay_s, design_only=True)
        ad = Adaptation(ctl, settings)
        heap = _keep_heap()  # before the warm-up, whose peak the kept heap then holds
        _warm_up(base, settings)
        status[_TARGET] = ad.supervisor.installed_target_hz
        with _AdaptCsv(csv_path) as log:
            policy = _background_policy()  # after the start-up, which the loop waits for
            use0, t0 = resource.getrusage(resource.RUSAGE_SELF), time.monotonic()
            status[_READY] = 1.0
            skipped, drained = _estimate_while_running(ad, rings, head, status, box, n, log)
            use1, t1 = resource.getrusage(resource.RUSAGE_SELF), time.monotonic()
        summary = ad.summary(delay_includes_link=includes_link)
        summary.update(
            adapt_log=csv_path,
            estimator_policy=policy,
            estimator_heap=heap,
            windows_skipped=skipped,
            windows_after_the_loop=drained,
            estimator_process=_process_use(use0, use1, t1 - t0, float(head[0]) * base.dt),
        )
        with open(summary_path, "w", encoding="utf-8") as out:
            json.dump(summary, out, allow_nan=False, default=_none)
    finally:
        shm.close()


#: how far behind the newest samples the estimator may fall and still take the due windows in
#: order, s (beyond, it jumps to the newest one: an estimate that old no longer guards the loop)
MAX_LAG_S = 2.0
#: after the stop request, how long the estimator may go on with the windows that were due
#: (the run's end, when it was behind), s
DRAIN_S = 10.0


def _estimate_while_running(ad: Adaptation, rings, head, status, box, n: int, log) -> tuple[int, int]:
    """The estimator's loop until the stop request: the windows end on a grid of one hop (from
    the first full window), taken in order while it is at most :data:`MAX_LAG_S` behind, else
    the newest due one (those passed over are counted and returned); after the stop request,
    the windows still due and in the ring, for at most :data:`DRAIN_S`. A posted design is
    waited for until the 1 ms path has installed it, and the sample it did so at splits the
    later windows' stage 1 (the windows after the stop request are estimated only). Returns the
    number of windows passed over and of those estimated after the stop request."""
    dt, hop, win = ad.controller.dt, ad.hop, ad.window
    lag_max = round(MAX_LAG_S / dt)
    next_k, skipped, drain_until, drained = win, 0, None, 0
    while True:
        if drain_until is None and status[_STOP] != 0.0:
            drain_until = time.monotonic() + DRAIN_S
        k_head = int(head[0])
        if k_head < next_k:
            if drain_until is not None:
                break
            time.sleep(min(0.05, (next_k - k_head) * dt))
            continue
        if drain_until is not None:
            if time.monotonic() > drain_until:
                break
            drained += 1
        behind = (k_head - next_k) // hop if k_head - next_k > lag_max else 0
        skipped += behind
        k = next_k + behind * hop
        next_k = k + hop
        idx = np.arange(k - win, k) & (n - 1)
        r, u, y = (ring[idx] for ring in rings)
        if int(head[0]) - k > n - win:  # overwritten already or while copying (starved for seconds)
            skipped += 1
            continue
        coeffs = ad.update(k * dt, r, u, y, decide=drain_until is None)
        if coeffs is not None:
            box[:] = [coeffs[p] for p in eq.PARAMS]
            status[_SEQ] += 1.0
            while status[_ACK] != status[_SEQ] and status[_STOP] == 0.0:
                time.sleep(0.001)
            if status[_ACK] == status[_SEQ]:
                ad.installed_at(status[_AT] * dt)
        _post_status(ad, status)
        log.write(ad.rows)
    return skipped, drained


def _post_status(ad: Adaptation, status) -> None:
    sup = ad.supervisor
    status[_UPD], status[_REJ], status[_FB], status[_STARVED] = sup.updates, sup.rejected, sup.fallbacks, sup.starved
    status[_NEST] = len(ad.rows)
    status[_INFORMATIVE] = 1.0 if ad.last_raw.informative else 0.0
    status[_TARGET] = sup.installed_target_hz


class _AdaptCsv(contextlib.ExitStack):
    """``<log>.adapt.csv`` as a block: written through :func:`rdht._files.atomic_write` (renamed
    into place when the block ends normally, removed when it ends with an error); no file when
    ``path`` is None."""

    def __init__(self, path: str | None) -> None:
        super().__init__()
        self.path, self.written, self.fh = path, 0, None

    def __enter__(self):
        super().__enter__()
        if self.path is not None:
            self.fh = self.enter_context(_files.atomic_write(self.path, encoding="utf-8"))
            self.fh.write(",".join(LOG_COLUMNS) + "\n")
        return self

    def write(self, rows) -> None:
        """Append the rows not written yet."""
        if self.fh is None:
            return
        for row in rows[self.written :]:
            self.fh.write(",".join(_csv(row[c]) for c in LOG_COLUMNS) + "\n")
        self.fh.flush()
        self.written = len(rows)


#: glibc's mallopt parameters: trim threshold, top pad, mmap threshold
_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_THRESHOLD = -1, -2, -3
#: the largest block glibc accepts as its mmap threshold on 64-bit systems, bytes: every array of
#: an estimate (a window's regressors are under 1 MiB) comes from the heap below it
_MMAP_THRESHOLD = 32 << 20


def _keep_heap() -> str:
    """Keep the estimator's freed memory in its heap (glibc: no trimming, no blocks mapped on
    their own), so that an estimate reuses the pages of the one before it. By default every
    large array of an estimate is a fresh mapping, unmapped when freed: each estimate then
    faults in and zeroes a thousand pages or more and unmaps them again, work done in the
    kernel. On a kernel built without forced preemption that work is not interrupted at once
    when the 1 ms loop's timer wakes it on the same core, so it delays the loop's wake-up; once
    the heap is kept, a steady estimate faults in no page. Returns what was obtained ("kept",
    or "unchanged" where the C library has no mallopt)."""
    try:
        mallopt = realtime._libc().mallopt
    except (OSError, AttributeError):
        return "unchanged"
    ok = mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD) == 1
    ok &= mallopt(_M_TRIM_THRESHOLD, 1 << 30) == 1
    ok &= mallopt(_M_TOP_PAD, 16 << 20) == 1
    return "kept" if ok else "unchanged"


def _process_use(before, after, wall_s: float, loop_s: float) -> dict:
    """The estimator process's own use of the machine from the loop's start to its own end
    (from its resource usage before and after): CPU seconds in all and in the kernel, minor
    page faults, the wall-clock span, the loop's time (its samples times the period) and the
    CPU per second of loop, as a fraction of one core (the estimate, reading the ring, the log
    and the status words together)."""
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {
        "cpu_s": cpu,
        "kernel_s": after.ru_stime - before.ru_stime,
        "minor_faults": after.ru_minflt - before.ru_minflt,
        "wall_s": wall_s,
        "loop_s": loop_s,
        "core_fraction": cpu / loop_s if loop_s > 0 else None,
    }


def _background_policy() -> str:
    """Run this process beside the 1 ms path: SCHED_BATCH (its wake-ups never preempt the
    loop; the loop itself has SCHED_FIFO or, refused that, a short time slice that preempts
    any ordinary process, see :mod:`rdht.run.realtime`), at the ordinary nice value: the
    estimate needs a few per cent of a core in real time, and a lower priority (nice, or
    SCHED_IDLE) starves it, and with it the fallback, whenever other work loads the machine.
    Returns what was obtained."""
    try:
        os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))
    except (OSError, AttributeError):
        return "unchanged"
    return "SCHED_BATCH"


def _warm_up(base, settings: AdaptSettings) -> None:
    """One estimate and decision on a synthetic window before the loop starts, on a copy: the
    first one imports the optimiser and the certificate and faults in their pages, which would
    otherwise happen, a burst of CPU and page faults, beside the running loop."""
    ad = Adaptation(AdaptiveController(base, base.model.delay_s + settings.max_extra_delay_s, True), settings)
    rng = np.random.default_rng(0)
    r = np.repeat(rng.uniform(-1.0, 1.0, ad.window // 200 + 1), 200)[: ad.window]
    y = base.model.discretize(base.dt).simulate(r) + 1e-3 * rng.standard_normal(r.size)
    ad.update(ad.window * base.dt, r, r, y)


def _none(x):
    return None


def _csv(v) -> str:
    if isinstance(v, str):
        return '"' + v.replace('"', "'") + '"'
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    return str(v)


def check_adapt_args(window_s: float, dither_nm: float, dt_s: float = 1e-3) -> AdaptSettings:
    """The settings from ``--adapt-window`` and ``--adapt-dither``; InputError in one sentence."""
    from rdht.control.adaptive import FIR_TAPS

    if not (math.isfinite(window_s) and window_s > 0):
        raise InputError(f"--adapt-window must be a positive number of seconds, got {window_s:g}")
    lo = 4 * FIR_TAPS * dt_s
    if not lo <= window_s <= 60.0:
        raise InputError(f"--adapt-window must lie in [{lo:g}, 60] s (4 FIR lengths at least), got {window_s:g}")
    if not (math.isfinite(dither_nm) and 0.0 <= dither_nm <= 2.0):
        raise InputError(f"--adapt-dither must lie in [0, 2] Nm RMS (a small signal), got {dither_nm:g}")
    return AdaptSettings(window_s=float(window_s), dither_nm=float(dither_nm), hop_s=min(0.5, window_s / 4))
