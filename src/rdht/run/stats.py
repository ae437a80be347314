"""Run statistics: counts and percentiles (not means) of the deadline figures."""

from __future__ import annotations

import math
from array import array

import numpy as np

PERCENTILES = (("p50", 50.0), ("p99", 99.0), ("p99.9", 99.9))


def percentiles(x) -> dict | None:
    """p50, p99, p99.9 and max of the finite values of ``x`` (None when there are none)."""
    a = np.asarray(x, dtype=float)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return None
    out = {name: float(np.percentile(a, q)) for name, q in PERCENTILES}
    out["max"] = float(a.max())
    return out


class Histogram:
    """Fixed-memory record of a per-sample figure in us: bins of ``resolution_us`` up to
    ``range_us`` (values beyond land in the last bin), the exact maximum kept aside. One
    ``add`` per sample, no allocation; percentiles to the bin's resolution."""

    def __init__(self, resolution_us: float = 0.1, range_us: float = 20000.0) -> None:
        self.scale = 1.0 / resolution_us
        self.nbins = round(range_us * self.scale) + 1
        self.counts = array("q", bytes(8 * self.nbins))
        self.max = -math.inf
        self.n = 0

    def add(self, x: float) -> None:
        """Count one value."""
        i = int(x * self.scale) if x > 0.0 else 0
        if i >= self.nbins:
            i = self.nbins - 1
        self.counts[i] += 1
        self.n += 1
        if x > self.max:
            self.max = x

    def percentiles(self) -> dict | None:
        """p50, p99, p99.9 (bin centres) and the exact max; None when empty."""
        if self.n == 0:
            return None
        cum = np.cumsum(np.frombuffer(self.counts, dtype=np.int64))
        out = {}
        for name, q in PERCENTILES:
            i = int(np.searchsorted(cum, q / 100.0 * self.n))
            out[name] = min((i + 0.5) / self.scale, self.max)
        out["max"] = float(self.max)
        return out


def format_summary(stats: dict) -> list[str]:
    """Human-readable lines of a stats dict (what ``rdht run`` prints at the end)."""

    def pct(name, d):
        if not d:
            return f"  {name}: n/a"
        return f"  {name}: p50 {d['p50']:.1f}  p99 {d['p99']:.1f}  p99.9 {d['p99.9']:.1f}  max {d['max']:.1f}"

    c = stats["counts"]
    stop = stats["stop"]
    rt = stats["realtime"]
    why = f": {stop['message']}" if stop.get("message") else ""
    lines = [
        f"stop: {stop['reason']} (exit {stop['exit_code']}){why}",
        f"  samples {c['samples']}  answered {c['answered']}  lost {c['lost']}  duplicate {c['duplicate']}  "
        f"out of order {c['out_of_order']}  malformed {c['malformed']}  fault samples {c['fault_samples']}  "
        f"late answers {c['late_answers']}  guarded commands {c['guarded']}  send errors {c['send_errors']}",
        f"  at the torque limit {c['saturated']} ({100 * stats['saturated_fraction']:.1f} %)  "
        f"other senders' datagrams {c['foreign']}  discarded at start {c['discarded_at_start']}"
        + (f"  device {stats['device']}" if stats.get("device") else ""),
        pct("latency receive-to-send, us", stats["latency_us"]),
        pct("controller compute, us", stats["compute_us"]),
    ]
    if stats.get("period_jitter_us") is not None:
        lines.append(pct("period jitter, us", stats["period_jitter_us"]))
    fifo = f"yes (priority {rt['priority']})" if rt["sched_fifo"] else "no"
    lines.append(
        f"  real time: SCHED_FIFO {fifo}, "
        f"mlockall {'yes' if rt['mlockall'] else 'no'}, gc disabled {'yes' if rt['gc_disabled'] else 'no'}"
    )
    return lines
