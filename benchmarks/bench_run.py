"""Deadline figures of ``rdht run``: receive-to-send latency and late answers against
``rdht serve-twin`` on loopback, the period jitter of ``rdht run --io twin``, beside a naive
``time.sleep(0.001)`` loop measured in the same run; idle and with two CPU-bound background
processes (started and stopped here). Percentiles, not means.

Targets (issue 9): p99 receive-to-send latency under 100 us on an idle 2-core machine, and no
more than 0.1 % of samples answered after the next measurement had arrived.

    python benchmarks/bench_run.py [--seconds 10] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time

from _load import cpu_load

RDHT = [sys.executable, "-m", "rdht"]

NAIVE = r"""
import json, sys, time
import numpy as np
n = int(sys.argv[1])
t = np.empty(n + 1)
pc, sl = time.perf_counter, time.sleep
t[0] = pc()
for k in range(n):
    sl(0.001)
    t[k + 1] = pc()
over = (np.diff(t) - 1e-3) * 1e6
print(json.dumps({"p50": float(np.percentile(over, 50)), "p99": float(np.percentile(over, 99)),
                  "p99.9": float(np.percentile(over, 99.9)), "max": float(over.max()),
                  "missed": float(np.mean(over > 1000.0))}))
"""


def naive(seconds: float) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", NAIVE, str(int(seconds * 1000))], capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout)


def _read_json(path: str) -> dict:
    with open(path) as fh:
        return json.load(fh)


def _wait_line(proc, text: str) -> str:
    while True:
        line = proc.stderr.readline()
        if not line:
            raise RuntimeError(f"process ended before printing {text!r}")
        if text in line:
            return line


def _run_argv(ctl: str, io: str, seconds: float, stats: str) -> list[str]:
    """``rdht run`` of the benchmark's setpoint on ``io``, its statistics written to ``stats``."""
    return [
        *RDHT,
        "run",
        ctl,
        "--io",
        io,
        "--setpoint",
        "sine:2:1:0.5",
        "--duration",
        str(seconds),
        "--stats-json",
        stats,
    ]


def udp_run(ctl: str, seconds: float, tmp: str) -> dict:
    stats = os.path.join(tmp, "udp.json")
    run = subprocess.Popen(
        # the emulator starts after the runner and imports meanwhile
        [*_run_argv(ctl, "udp:127.0.0.1:0", seconds, stats), "--connect-timeout", "120"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    port = _wait_line(run, "listening on udp:").split("udp:127.0.0.1:")[1].split(",")[0]
    emu = subprocess.Popen(
        [*RDHT, "serve-twin", "--port", port, "--rt-priority", "60", "--record-last", os.path.join(tmp, "rec.json")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    run.communicate(timeout=seconds + 120)
    emu.send_signal(signal.SIGTERM)
    emu.communicate(timeout=60)
    out = _read_json(stats)
    out["device"] = _read_json(os.path.join(tmp, "rec.json"))
    return out


def twin_run(ctl: str, seconds: float, tmp: str) -> dict:
    stats = os.path.join(tmp, "twin.json")
    subprocess.run(
        _run_argv(ctl, "twin:150", seconds, stats),
        capture_output=True,
        text=True,
        check=True,
        timeout=seconds + 120,
    )
    return _read_json(stats)


def measure(ctl: str, seconds: float) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        return {
            "naive_sleep_overshoot_us": naive(seconds),
            "udp": udp_run(ctl, seconds, tmp),
            "twin": twin_run(ctl, seconds, tmp),
        }


def _p(d: dict | None) -> str:
    if not d:
        return "-"
    return f"{d['p50']:7.1f} {d['p99']:7.1f} {d['p99.9']:8.1f} {d['max']:8.1f}"


def report(res: dict) -> list[str]:
    lines = []
    for cond in ("idle", "loaded"):
        r = res[cond]
        u, t, nv = r["udp"], r["twin"], r["naive_sleep_overshoot_us"]
        c = u["counts"]
        rt = u["realtime"]
        lines += [
            f"{cond}{' (2 busy processes)' if cond == 'loaded' else ''}: "
            f"SCHED_FIFO {'yes' if rt['sched_fifo'] else 'no'}, mlockall {'yes' if rt['mlockall'] else 'no'}",
            f"  {'us':<52}{'p50':>7} {'p99':>7} {'p99.9':>8} {'max':>8}",
            f"  {'rdht run udp: receive-to-send latency':<52}{_p(u['latency_us'])}",
            f"  {'rdht run udp: controller compute':<52}{_p(u['compute_us'])}",
            f"  {'rdht run --io twin: period jitter':<52}{_p(t['period_jitter_us'])}",
            f"  {'naive time.sleep(0.001) loop: period overshoot':<52}{_p(nv)}",
            f"  late answers (next measurement already there): {c['late_answers']} of {c['answered']} "
            f"= {100 * u['late_fraction']:.3f} %   lost {c['lost']}   "
            f"naive loop periods over 2 ms: {100 * nv['missed']:.2f} %   "
            f"twin ticks late: {100 * t['late_fraction']:.3f} %",
            f"  the emulator's own clock: {u['device']['late_ticks']} of {u['device']['ticks']} ticks "
            f"slipped by half a period or more (max {u['device']['max_late_us']:.0f} us) and were resynchronised",
            f"  at the device: first command {u['device']['first_command_age_ticks']} tick(s) after its measurement, "
            f"commands by age in ticks {u['device']['command_age_ticks']}; "
            f"discarded before the loop {c['discarded_at_start']}, unsolicited {u['device']['commands_unsolicited']}",
        ]
    idle = res["idle"]["udp"]
    p99_ok = idle["latency_us"]["p99"] < 100.0
    late_ok = idle["late_fraction"] <= 1e-3
    lines.append(
        f"targets (idle): p99 latency {idle['latency_us']['p99']:.1f} us < 100 us: "
        f"{'ok' if p99_ok else 'MISSED'}; "
        f"late {100 * idle['late_fraction']:.3f} % <= 0.1 %: {'ok' if late_ok else 'MISSED'}"
    )
    lat_ratio = res["loaded"]["udp"]["latency_us"]["p99"] / max(idle["latency_us"]["p99"], 1e-9)
    naive_ratio = res["idle"]["naive_sleep_overshoot_us"]["p99"] / max(
        res["idle"]["twin"]["period_jitter_us"]["p99"], 1e-9
    )
    lines.append(
        f"p99 latency loaded / idle: {lat_ratio:.2f}x; naive loop p99 overshoot / rdht twin p99 jitter "
        f"(idle): {naive_ratio:.2f}x"
    )
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="length of each run, s (default 10)")
    ap.add_argument("--json", default=None, help="write the raw figures here")
    args = ap.parse_args()
    from rdht import PlantModel, TorqueController

    with tempfile.TemporaryDirectory() as tmp:
        ctl = os.path.join(tmp, "ctl.json")
        TorqueController.design(PlantModel.from_table1(150), 25.0, 0.7071).save(ctl)
        t0 = time.perf_counter()
        res = {"idle": measure(ctl, args.seconds)}
        with cpu_load(n=2):
            res["loaded"] = measure(ctl, args.seconds)
    print(f"bench_run: {args.seconds:g} s per run, {os.cpu_count()} CPUs, {time.perf_counter() - t0:.0f} s in all")
    for line in report(res):
        print(line)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
