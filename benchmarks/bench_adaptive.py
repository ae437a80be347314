"""Cost of the adaptive predictor: CPU of one estimate-and-decide (rdht.control.adaptive) as a
share of one core at the default hop, and the runner's deadline figures (``rdht run --io twin``
period jitter and late ticks, ``rdht run`` over UDP against ``rdht serve-twin``: receive-to-send
latency and late answers) with and without ``--adapt``, run back to back in the same
conditions; idle and with two CPU-bound background processes (started and stopped here).

Targets: estimation < 5 % of one core at 1 kHz; runner latency p99.9 unchanged
within noise (the ratio adapt / fixed next to the ratio of two fixed runs, the noise).

    python benchmarks/bench_adaptive.py [--seconds 10] [--json out.json]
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
    run = subprocess.Popen(
        [*RDHT, "run", ctl, "--io", "udp:127.0.0.1:0", *common, "--stats-json", stats, *extra],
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
            ctx = cpu_load(n=2) if cond == "loaded" else _null()
            with ctx:
                res[cond] = {
                    "fixed_a": runner(args.seconds, False, tmp, f"{cond}_fa"),
                    "adapt": runner(args.seconds, True, tmp, f"{cond}_ad"),
                    "fixed_b": runner(args.seconds, False, tmp, f"{cond}_fb"),
                }
    print(f"bench_adaptive: {args.seconds:g} s per run, {os.cpu_count()} CPUs, {time.perf_counter() - t0:.0f} s in all")
    for cond in ("idle", "loaded"):
        e = res[f"estimation_{cond}"]
        ok = e["core_fraction_median"] < 0.05
        print(
            f"{cond}: estimation {100 * e['core_fraction_median']:.2f} % of one core (median; max "
            f"{100 * e['core_fraction_max']:.2f} %) at a {e['hop_s']:g} s hop: target < 5 %: {'ok' if ok else 'MISSED'}"
        )
        r = res[cond]
        for key in ("period_jitter_us",):
            fa, ad, fb = (r[x]["twin"][key] for x in ("fixed_a", "adapt", "fixed_b"))
            noise = fb["p99.9"] / max(fa["p99.9"], 1e-9)
            ratio = ad["p99.9"] / max(0.5 * (fa["p99.9"] + fb["p99.9"]), 1e-9)
            print(
                f"  rdht run --io twin {key} p99.9: fixed {fa['p99.9']:.1f} / {fb['p99.9']:.1f} us, adapt "
                f"{ad['p99.9']:.1f} us: adapt / fixed {ratio:.2f}x (fixed / fixed {noise:.2f}x, the noise)"
            )
        fa, ad, fb = (r[x]["udp"].get("latency_us") for x in ("fixed_a", "adapt", "fixed_b"))
        if not all(isinstance(v, dict) and v.get("p99.9") is not None for v in (fa, ad, fb)):
            print("  rdht run udp receive-to-send latency: a run's stats hold no latency figures (no answers timed)")
        else:
            _print_latency(fa, ad, fb)
        late = {x: r[x]["twin"]["late_fraction"] for x in ("fixed_a", "adapt", "fixed_b")}
        print(
            f"  twin ticks late: fixed {100 * late['fixed_a']:.3f} % / {100 * late['fixed_b']:.3f} %, "
            f"adapt {100 * late['adapt']:.3f} %"
        )
        a = r["adapt"]["twin"].get("adaptation", {})
        print(
            f"  adaptation in the adapt run: {json.dumps({k: a.get(k) for k in ('updates', 'fallbacks', 'rejected', 'estimates', 'status')})}"
        )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=1)
    return 0


def _print_latency(fa: dict, ad: dict, fb: dict) -> None:
    """The UDP receive-to-send p99.9 of the fixed, adaptive and second fixed run, and the ratios."""
    mean_fixed = max(0.5 * (fa["p99.9"] + fb["p99.9"]), 1e-9)
    print(
        f"  rdht run udp receive-to-send latency p99.9: fixed {fa['p99.9']:.1f} / {fb['p99.9']:.1f} us, "
        f"adapt {ad['p99.9']:.1f} us: adapt / fixed {ad['p99.9'] / mean_fixed:.2f}x "
        f"(fixed / fixed {fb['p99.9'] / max(fa['p99.9'], 1e-9):.2f}x)"
    )


class _null:
    def __enter__(self):
        return self

    def __exit__(self, *a):
        return False


if __name__ == "__main__":
    raise SystemExit(main())
