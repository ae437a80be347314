"""Cost of the adaptive predictor: CPU of one estimate-and-decide (rdht.control.adaptive) as a
share of one core at the default hop, the estimator process's own use of the machine in the
runs below, and the runner's deadline figures (``rdht run --io twin`` period jitter and late
ticks, ``rdht run`` over UDP against ``rdht serve-twin``: receive-to-send latency and late
answers) with and without ``--adapt``, run back to back in the same conditions; idle and with
two CPU-bound background processes (started and stopped here).

Targets: estimation < 5 % of one core at 1 kHz; runner latency p99.9 unchanged within noise.

How the verdict is computed: the fixed and adaptive runs alternate in pairs (fixed first in
even pairs, adaptive first in odd ones), so that a machine whose load changes meanwhile weighs
on both alike. For each figure, the paired difference (adaptive minus fixed, within a pair) is
set against the fixed runs' own noise: the median difference between two consecutive fixed
runs. "unchanged within noise" when the median paired difference is within that noise, "worse"
or "better" beyond it; the count of pairs in which the adaptive run was worse is given beside
it. The load average before each run is reported.

The estimator's heap is measured apart: CPU, kernel time and page faults per estimate in a
process with glibc's default heap and in one with the heap kept as the estimator keeps it
(:func:`rdht.run.adaptation._keep_heap`): the kernel work of the default heap is what delayed
the loop's wake-up when the estimator ran on the loop's core.

The mechanism is measured on its own as well: fixed-design ``--io twin`` runs under load beside
a neighbour process with the estimator's memory pattern and duty, its heap the default or kept.

    python benchmarks/bench_adaptive.py [--seconds 10] [--pairs 6] [--neighbour-pairs 4] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time

import numpy as np
from _load import cpu_load

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)


def estimation_cost(repeat: int = 12, keep_heap: bool = True) -> dict:
    """Thread CPU seconds per update on windows recorded from the twin's closed loop (the
    posture scenario, so that both keep and update decisions are timed), and the kernel time
    and minor page faults of each; with the heap kept as the estimator process keeps it, or
    glibc's default (then run it in a process of its own: the setting is for the process)."""
    import resource

    from rdht.control.adaptive import Adaptation, AdaptiveController, AdaptSettings
    from rdht.control.controller import TorqueController
    from rdht.model.plant import PlantModel
    from rdht.run.adaptation import _keep_heap
    from rdht.twin import scenarios as S
    from rdht.twin.adaptive_sim import ordinary_setpoint, run_scenario

    heap = _keep_heap() if keep_heap else "default"
    ctl = TorqueController.design(PlantModel(32.77, 0.089, 3.086e-3), 25.0, 0.7071)
    sc = S.replace(S.PRESETS["posture"], duration_s=16.0)
    run = run_scenario(sc, ctl, ordinary_setpoint(16.0, 1e-3, seed=5), seed=0)
    settings = AdaptSettings()
    ad = Adaptation(AdaptiveController(ctl, ctl.model.delay_s + settings.max_extra_delay_s), settings)
    w0 = slice(0, ad.window)  # untimed: the first update imports scipy.optimize and the certificate
    Adaptation(AdaptiveController(ctl, ctl.model.delay_s + settings.max_extra_delay_s), settings).update(
        0.0, run.r[w0], run.u[w0], run.tp[w0]
    )
    cpu, kernel, faults = [], [], []
    ends = np.linspace(ad.window, run.u.size, repeat).astype(int)
    for k in ends:
        w = slice(k - ad.window, k)
        u0, t0 = resource.getrusage(resource.RUSAGE_SELF), time.thread_time()
        coeffs = ad.update(k * 1e-3, run.r[w], run.u[w], run.tp[w])
        t1, u1 = time.thread_time(), resource.getrusage(resource.RUSAGE_SELF)
        cpu.append(t1 - t0)
        kernel.append(u1.ru_stime - u0.ru_stime)
        faults.append(u1.ru_minflt - u0.ru_minflt)
        if coeffs is not None:
            ad.install(coeffs)
    cpu = np.array(cpu)
    return {
        "heap": heap,
        "cpu_per_update_s": cpu.tolist(),
        "kernel_per_update_s": kernel,
        "minor_faults_per_update": faults,
        "hop_s": settings.hop_s,
        "core_fraction_median": float(np.median(cpu) / settings.hop_s),
        "core_fraction_max": float(np.max(cpu) / settings.hop_s),
    }


def heap_comparison(cond: str) -> dict:
    """:func:`estimation_cost` with the default heap and with the kept one, each in a process
    of its own (alternating, twice each): {"default": [...], "kept": [...]}."""
    import subprocess

    out = {"default": [], "kept": []}
    for i in range(4):
        mode = ("default", "kept")[(i + i // 2) % 2]
        code = f"import json, bench_adaptive as b; print(json.dumps(b.estimation_cost(keep_heap={mode == 'kept'})))"
        res = subprocess.run([sys.executable, "-c", code], cwd=HERE, capture_output=True, text=True, check=True)
        out[mode].append(json.loads(res.stdout.splitlines()[-1]))
    return out


#: a neighbour process with the estimator's memory pattern and duty (bursts of numpy work on
#: window-sized arrays, 30 ms every 0.5 s, SCHED_BATCH), its heap glibc's default or kept
_NEIGHBOUR = r"""
import os, sys, time
import numpy as np
if sys.argv[1] == "kept":
    from rdht.run.adaptation import _keep_heap
    _keep_heap()
os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))
end = time.monotonic() + float(sys.argv[2])
while time.monotonic() < end:
    t = time.thread_time() + 0.03
    while time.thread_time() < t:
        a = np.ones((2000, 60))
        b = a.T @ a
        del a, b
    time.sleep(0.47)
"""


def neighbour_pairs(seconds: float, pairs: int, tmp: str) -> dict:
    """The mechanism on its own: fixed-design ``--io twin`` runs beside a neighbour with the
    estimator's memory pattern, its heap glibc's default (page faults and unmappings in the
    kernel every burst) or kept, alternating; the period jitter p99.9 and late ticks of each."""
    import subprocess

    from bench_run import RDHT

    ctl = os.path.join(tmp, "ctl.json")
    out = {"default": [], "kept": []}
    for i in range(pairs):
        for heap in ("default", "kept") if i % 2 == 0 else ("kept", "default"):
            nb = subprocess.Popen([sys.executable, "-c", _NEIGHBOUR, heap, str(seconds + 60)])
            try:
                stats = os.path.join(tmp, f"neighbour_{heap}_{i}.json")
                argv = [*RDHT, "run", ctl, "--io", "twin:150", "--setpoint", "sine:2:1:0.5", "--duration", str(seconds)]
                subprocess.run([*argv, "--stats-json", stats], capture_output=True, check=True, timeout=seconds + 180)
            finally:
                nb.kill()
                nb.wait()
            with open(stats) as fh:
                s = json.load(fh)
            out[heap].append(
                {"twin_jitter_p99.9_us": s["period_jitter_us"]["p99.9"], "twin_late_%": 100 * s["late_fraction"]}
            )
    return out


def _print_neighbour(r: dict) -> None:
    """The neighbour comparison: default heap against kept, with the paired verdict."""
    for key in ("twin_jitter_p99.9_us", "twin_late_%"):
        d, k = [x[key] for x in r["default"]], [x[key] for x in r["kept"]]
        v = verdict(k, d)
        print(
            f"  {key:22s} default heap {np.median(d):.3g} [{min(d):.3g}-{max(d):.3g}]   kept {np.median(k):.3g} "
            f"[{min(k):.3g}-{max(k):.3g}]   default is {v['word']} (default-kept {v['diff']:+.3g}, noise "
            f"{v['noise']:.3g}; default worse in {v['worse_pairs']}/{v['pairs']} pairs)"
        )


def runner(seconds: float, adapt: bool, tmp: str, tag: str) -> dict:
    """``rdht run`` on the twin (runner-clocked) and over UDP against ``rdht serve-twin``, with or
    without ``--adapt``; their stats.json."""
    import signal
    import subprocess

    from bench_run import RDHT, _wait_line

    extra = ["--adapt", "--adapt-dither", "0.05"] if adapt else []
    ctl = os.path.join(tmp, "ctl.json")
    common = ["--setpoint", "sine:2:1:0.5", "--duration", str(seconds)]
    out = {}
    stats = os.path.join(tmp, f"twin_{tag}.json")
    subprocess.run(
        [*RDHT, "run", ctl, "--io", "twin:150", *common, "--stats-json", stats, *extra],
        capture_output=True,
        text=True,
        check=True,
        timeout=seconds + 180,
    )
    with open(stats) as fh:
        out["twin"] = json.load(fh)
    stats = os.path.join(tmp, f"udp_{tag}.json")
    # a loaded machine may take longer than the default 10 s to start the emulated device
    run = subprocess.Popen(
        [
            *RDHT,
            "run",
            ctl,
            "--io",
            "udp:127.0.0.1:0",
            *common,
            "--stats-json",
            stats,
            "--connect-timeout",
            "60",
            *extra,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    port = _wait_line(run, "listening on udp:").split("udp:127.0.0.1:")[1].split(",")[0]
    emu = subprocess.Popen(
        [*RDHT, "serve-twin", "--port", port], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    run.communicate(timeout=seconds + 180)
    emu.send_signal(signal.SIGTERM)
    emu.communicate(timeout=60)
    with open(stats) as fh:
        out["udp"] = json.load(fh)
    return out


def main() -> int:
    """Measure, print the figures against their targets, and write the JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="length of each run, s (default 10)")
    ap.add_argument("--pairs", type=int, default=6, help="fixed/adapt pairs per condition, alternating (default 6)")
    ap.add_argument(
        "--neighbour-pairs",
        type=int,
        default=4,
        help="loaded: pairs of fixed runs beside a neighbour with the default or the kept heap (default 4; 0: none)",
    )
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    from rdht import PlantModel, TorqueController

    res = {}
    t0 = time.perf_counter()
    res["heap_idle"] = heap_comparison("idle")
    with cpu_load(n=2):
        res["heap_loaded"] = heap_comparison("loaded")
    with tempfile.TemporaryDirectory() as tmp:
        TorqueController.design(PlantModel(32.77, 0.089, 3.086e-3), 25.0, 0.7071).save(os.path.join(tmp, "ctl.json"))
        for cond in ("idle", "loaded"):
            with cpu_load(n=2) if cond == "loaded" else _null():
                res[cond] = interleaved(args.seconds, args.pairs, tmp, cond)
        if args.neighbour_pairs:
            with cpu_load(n=2):
                res["neighbour"] = neighbour_pairs(args.seconds, args.neighbour_pairs, tmp)
    print(
        f"bench_adaptive: {args.seconds:g} s per run, {args.pairs} fixed/adapt pairs per condition (alternating "
        f"fixed-adapt, adapt-fixed, ...), {os.cpu_count()} CPUs, {time.perf_counter() - t0:.0f} s in all"
    )
    for cond in ("idle", "loaded"):
        print(f"{cond}:")
        _print_estimation(res[f"heap_{cond}"], res[cond])
        _print_condition(res[cond])
    if "neighbour" in res:
        print(
            "loaded, mechanism: fixed-design twin runs beside a neighbour with the estimator's memory pattern "
            "and duty, its heap glibc's default or kept as the estimator keeps it:"
        )
        _print_neighbour(res["neighbour"])
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=1)
    return 0


def interleaved(seconds: float, pairs: int, tmp: str, cond: str) -> dict:
    """``pairs`` fixed and adaptive runs in alternating order (fixed first in even pairs, adaptive
    first in odd ones), so that a load that changes over the benchmark falls on both alike; the
    1-minute load average before each run."""
    out = {"fixed": [], "adapt": [], "load_average": []}
    for i in range(pairs):
        for mode in ("fixed", "adapt") if i % 2 == 0 else ("adapt", "fixed"):
            out["load_average"].append(os.getloadavg()[0])
            out[mode].append(runner(seconds, mode == "adapt", tmp, f"{cond}_{mode}_{i}"))
    return out


def _figures(run: dict) -> dict:
    """The deadline figures of one runner() result (None where a run timed nothing)."""
    lat = run["udp"].get("latency_us") or {}
    return {
        "twin_jitter_p99.9_us": run["twin"]["period_jitter_us"]["p99.9"],
        "twin_late_%": 100 * run["twin"]["late_fraction"],
        "udp_latency_p99_us": lat.get("p99"),
        "udp_latency_p99.9_us": lat.get("p99.9"),
        "udp_late_%": 100 * run["udp"]["late_fraction"],
    }


def verdict(fixed, adapt) -> dict:
    """The paired comparison of one figure (lists in run order, pair i = (fixed[i], adapt[i])):
    the median paired difference adapt - fixed, the fixed runs' noise (median absolute
    difference of consecutive fixed runs), the pairs in which adapt was worse, and the word."""
    f, a = np.asarray(fixed, float), np.asarray(adapt, float)
    ok = np.isfinite(f) & np.isfinite(a)
    f, a = f[ok], a[ok]
    if f.size < 2:
        return {"diff": None, "noise": None, "worse_pairs": None, "pairs": int(f.size), "word": "too few runs"}
    diff = float(np.median(a - f))
    noise = float(np.median(np.abs(np.diff(f))))
    word = "unchanged within noise" if abs(diff) <= noise else ("worse" if diff > 0 else "better")
    return {"diff": diff, "noise": noise, "worse_pairs": int(np.sum(a > f)), "pairs": int(f.size), "word": word}


def _print_estimation(heap: dict, runs: dict) -> None:
    """The estimate's cost per update with either heap, and the estimator process's share of a
    core in the adaptive twin runs (the estimate plus reading the ring, the log and the status)."""
    for mode in ("default", "kept"):
        rs = heap[mode]
        cpu = np.concatenate([r["cpu_per_update_s"] for r in rs])
        ker = np.concatenate([r["kernel_per_update_s"] for r in rs])
        flt = np.concatenate([r["minor_faults_per_update"] for r in rs])
        frac = np.median(cpu) / rs[0]["hop_s"]
        print(
            f"  estimate, {mode + ' heap:':14s} CPU {1e3 * np.median(cpu):.1f} ms per update (median; kernel "
            f"{1e3 * np.median(ker):.1f} ms, {np.median(flt):.0f} page faults), {100 * frac:.2f} % of one core at a "
            f"{rs[0]['hop_s']:g} s hop"
        )
    procs = [x["twin"].get("adaptation", {}).get("estimator_process") for x in runs["adapt"]]
    procs = [p for p in procs if p and p.get("core_fraction") is not None]
    if procs:
        frac = np.array([p["core_fraction"] for p in procs])
        ker = np.array([p["kernel_s"] / max(p["cpu_s"], 1e-9) for p in procs])
        med = float(np.median(frac))
        print(
            f"  estimator process in the adaptive twin runs: {100 * med:.2f} % of one core (median; range "
            f"{100 * frac.min():.2f}-{100 * frac.max():.2f} %; kernel {100 * np.median(ker):.0f} % of it): "
            f"target < 5 %: {'ok' if med < 0.05 else 'MISSED'}"
        )


def _print_condition(r: dict) -> None:
    """Median [min-max] over the runs of each figure, fixed against adaptive, the paired
    verdict, and the load."""
    figs = {mode: [_figures(x) for x in r[mode]] for mode in ("fixed", "adapt")}
    la = r["load_average"]
    rt = r["fixed"][0]["udp"]["realtime"]
    print(
        f"  load average (1 min) before the runs {min(la):.1f}-{max(la):.1f} (median {np.median(la):.1f}); the "
        f"loop's real-time set-up: SCHED_FIFO {rt['sched_fifo']}, mlockall {rt['mlockall']}, slice "
        f"{rt.get('slice_us')} us"
    )
    for key in figs["fixed"][0]:
        vals = {m: [math.nan if f[key] is None else f[key] for f in figs[m]] for m in ("fixed", "adapt")}
        cells = []
        for mode in ("fixed", "adapt"):
            v = np.array([x for x in vals[mode] if math.isfinite(x)], float)
            cells.append("-" if v.size == 0 else f"{np.median(v):.3g} [{v.min():.3g}-{v.max():.3g}]")
        v = verdict(vals["fixed"], vals["adapt"])
        judged = (
            v["word"]
            if v["diff"] is None
            else f"{v['word']} (adapt-fixed {v['diff']:+.3g}, noise {v['noise']:.3g}; adapt worse in "
            f"{v['worse_pairs']}/{v['pairs']} pairs)"
        )
        print(f"  {key:22s} fixed {cells[0]:24s} adapt {cells[1]:24s} {judged}")
    a = [x["twin"].get("adaptation", {}) for x in r["adapt"]]
    keys = ("updates", "fallbacks", "estimates", "windows_skipped", "estimator_policy", "estimator_heap", "status")
    print(f"  adaptation in the adapt runs (twin): {json.dumps([{k: x.get(k) for k in keys} for x in a])}")


class _null:
    def __enter__(self):
        return self

    def __exit__(self, *a):
        return False


if __name__ == "__main__":
    raise SystemExit(main())
