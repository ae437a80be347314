"""Cost of the adaptive predictor: CPU of one estimate-and-decide (rdht.control.adaptive) as a
share of one core at the default hop, and the runner's deadline figures (``rdht run --io twin``
period jitter and late ticks, ``rdht run`` over UDP against ``rdht serve-twin``: receive-to-send
latency and late answers) with and without ``--adapt``, run back to back in the same
conditions; idle and with two CPU-bound background processes (started and stopped here).

Targets: estimation < 5 % of one core at 1 kHz; runner latency p99.9 unchanged within noise.
The fixed and adaptive runs alternate (several of each, the order swapped every pair) so that a
machine whose load changes meanwhile weighs on both alike; each figure is reported as the
median and range over its runs, with the load average before them.

    python benchmarks/bench_adaptive.py [--seconds 10] [--pairs 3] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

import numpy as np
from _load import cpu_load

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)


def estimation_cost(repeat: int = 12) -> dict:
    """Thread CPU seconds per update on windows recorded from the twin's closed loop (the
    posture scenario, so that both keep and update decisions are timed)."""
    from rdht.control.adaptive import Adaptation, AdaptiveController, AdaptSettings
    from rdht.control.controller import TorqueController
    from rdht.model.plant import PlantModel
    from rdht.twin import scenarios as S
    from rdht.twin.adaptive_sim import ordinary_setpoint, run_scenario

    ctl = TorqueController.design(PlantModel(32.77, 0.089, 3.086e-3), 25.0, 0.7071)
    sc = S.replace(S.PRESETS["posture"], duration_s=16.0)
    run = run_scenario(sc, ctl, ordinary_setpoint(16.0, 1e-3, seed=5), seed=0)
    settings = AdaptSettings()
    ad = Adaptation(AdaptiveController(ctl, ctl.model.delay_s + settings.max_extra_delay_s), settings)
    w0 = slice(0, ad.window)  # untimed: the first update imports scipy.optimize and the certificate
    Adaptation(AdaptiveController(ctl, ctl.model.delay_s + settings.max_extra_delay_s), settings).update(
        0.0, run.r[w0], run.u[w0], run.tp[w0]
    )
    cpu = []
    ends = np.linspace(ad.window, run.u.size, repeat).astype(int)
    for k in ends:
        w = slice(k - ad.window, k)
        t0 = time.thread_time()
        coeffs = ad.update(k * 1e-3, run.r[w], run.u[w], run.tp[w])
        cpu.append(time.thread_time() - t0)
        if coeffs is not None:
            ad.install(coeffs)
    cpu = np.array(cpu)
    return {
        "cpu_per_update_s": cpu.tolist(),
        "hop_s": settings.hop_s,
        "core_fraction_median": float(np.median(cpu) / settings.hop_s),
        "core_fraction_max": float(np.max(cpu) / settings.hop_s),
    }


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
    ap.add_argument("--pairs", type=int, default=3, help="fixed/adapt pairs per condition, alternating (default 3)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    from rdht import PlantModel, TorqueController

    res = {}
    t0 = time.perf_counter()
    res["estimation_idle"] = estimation_cost()
    with cpu_load(n=2):
        res["estimation_loaded"] = estimation_cost()
    with tempfile.TemporaryDirectory() as tmp:
        TorqueController.design(PlantModel(32.77, 0.089, 3.086e-3), 25.0, 0.7071).save(os.path.join(tmp, "ctl.json"))
        for cond in ("idle", "loaded"):
            with cpu_load(n=2) if cond == "loaded" else _null():
                res[cond] = interleaved(args.seconds, args.pairs, tmp, cond)
    print(
        f"bench_adaptive: {args.seconds:g} s per run, {args.pairs} fixed/adapt pairs per condition (alternating "
        f"fixed-adapt, adapt-fixed, ...), {os.cpu_count()} CPUs, {time.perf_counter() - t0:.0f} s in all"
    )
    for cond in ("idle", "loaded"):
        e = res[f"estimation_{cond}"]
        ok = e["core_fraction_median"] < 0.05
        print(
            f"{cond}: estimation {100 * e['core_fraction_median']:.2f} % of one core (median; max "
            f"{100 * e['core_fraction_max']:.2f} %) at a {e['hop_s']:g} s hop: target < 5 %: {'ok' if ok else 'MISSED'}"
        )
        _print_condition(res[cond])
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


def _print_condition(r: dict) -> None:
    """Median [min-max] over the runs of each figure, fixed against adaptive, and the load."""
    figs = {mode: [_figures(x) for x in r[mode]] for mode in ("fixed", "adapt")}
    la = r["load_average"]
    rt = r["fixed"][0]["udp"]["realtime"]
    print(
        f"  load average (1 min) before the runs {min(la):.1f}-{max(la):.1f}; the loop's real-time set-up: "
        f"SCHED_FIFO {rt['sched_fifo']}, mlockall {rt['mlockall']}, slice {rt.get('slice_us')} us"
    )
    for key in figs["fixed"][0]:
        cells = []
        for mode in ("fixed", "adapt"):
            v = np.array([f[key] for f in figs[mode] if f[key] is not None], float)
            cells.append("-" if v.size == 0 else f"{np.median(v):.3g} [{v.min():.3g}-{v.max():.3g}]")
        print(f"  {key:22s} fixed {cells[0]:28s} adapt {cells[1]}")
    a = [x["twin"].get("adaptation", {}) for x in r["adapt"]]
    keys = ("updates", "fallbacks", "estimates", "windows_skipped", "estimator_policy", "status")
    print(f"  adaptation in the adapt runs (twin): {json.dumps([{k: x.get(k) for k in keys} for x in a])}")


class _null:
    def __enter__(self):
        return self

    def __exit__(self, *a):
        return False


if __name__ == "__main__":
    raise SystemExit(main())
