"""Study of the controller structures on random plants: the paper's loop (smith), the filtered
Smith predictor with its fixed rule (old: F's double pair at 1.2 w, zeta 0.5), the per-plant F
and structure="auto" (:func:`rdht.control.structures.choose_structure`). Backs every README
sentence about the structures.

56 random plants: a main mode of 20-45 Hz, zeta 0.04-0.2, a delay of 1.5-6 ms, and in two of
three a close antiresonance-resonance pair (zeta 0.02-0.06) at 1.2-2.8 x the main mode with the
resonance 5-30 % above the antiresonance, which the SOPDT fit misses. Each is "measured" as an
H1 FRF whose noise its coherence implies (tests/control/test_robust.py's constructor), fitted (the
design model), and designed for a target of 0.3, 0.5, 0.7 or 0.85 x the model's frequency (in
turn). Per design, on the model: the true-delay range survived (to its real edge), the relative
frequency error survived (2 % grid to +/- 50 %), the 2 % settling of a 1 Nm input-disturbance
step, the setpoint response's largest deviation from smith's (G_t: F never acts on it); on the
measured FRF: the robustness index at the target (smaller: more robust); on the true plant:
stability. auto is checked never less robust than smith on each (delay range, frequency range,
index, true-plant stability), and its improvements are summarized (median and worst).

Not a speed benchmark and not run by the test suite (a few minutes; needs the test extras,
pip install '.[test]', for the tests' FRF constructor)::

    python studies/structure_auto.py [n]
"""

from __future__ import annotations

import math
import os
import sys
import warnings

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))
sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests", "control"))  # test_robust.py

from conftest import ZETA_T
from test_robust import DT, measured

from rdht.control import analysis, robust, structures
from rdht.control.controller import TorqueController
from rdht.control.tuning import tune_discrete
from rdht.ident.fit import fit_sopdt

RATIOS = (0.3, 0.5, 0.7, 0.85)


def random_plant(rng, k: int):
    """(LinearPlant, description): a main mode, and in two of three a close pair above it."""
    f1 = rng.uniform(20.0, 45.0)
    z1 = rng.uniform(0.04, 0.2)
    tau = rng.uniform(1.5e-3, 6e-3)
    w1 = 2 * math.pi * f1
    num, den = [w1 * w1], [1.0, 2 * z1 * w1, w1 * w1]
    name = f"{f1:4.1f} Hz z {z1:.3f} tau {tau * 1e3:.1f} ms"
    if k % 3:
        fz = f1 * rng.uniform(1.2, 2.8)
        fp = fz * rng.uniform(1.05, 1.3)
        zp = rng.uniform(0.02, 0.06)
        wz, wp = 2 * math.pi * fz, 2 * math.pi * fp
        num = np.polymul(num, [1 / wz**2, 2 * zp / wz, 1.0])
        den = np.polymul(den, [1 / wp**2, 2 * zp / wp, 1.0])
        name += f" + pair {fz:.0f}/{fp:.0f} Hz"
    return robust.LinearPlant.from_tf(num, den, tau), name


def evaluate(model, pid, filt, f_t, err, true_q, ref_setpoint):
    """The metrics of one design (module docstring)."""
    ctl = TorqueController(pid, model=model, dt=DT, error_filter=filt, design_only=True)
    ctl._target = (f_t, ZETA_T)
    rob = structures.robustness(pid, filt, model, target_freq_hz=f_t)
    fm = analysis.frequency_margins(ctl)
    y, exact = structures.disturbance_step(pid, filt, model.discretize(DT), round((1.5 + model.delay_s) / DT))
    peak = float(np.max(np.abs(y)))
    out = np.nonzero(np.abs(y) > 0.02 * peak)[0]
    settle = (out[-1] + 1) * DT if exact and out[-1] < y.size - 1 else math.nan
    f = np.linspace(0.5, 0.45 / DT, 400)
    z = np.exp(2j * np.pi * f * DT)
    dm = model.discretize(DT)
    ys, _ = structures.loop_responses(pid, filt, dm, dm.transfer(z), z)
    return {
        "delay": (rob.delay_min_s, rob.delay_max_s),
        "freq": fm,
        "settle_s": settle,
        "setpoint_dev": 0.0 if ref_setpoint is None else float(np.max(np.abs(ys - ref_setpoint))),
        "setpoint": ys,
        "index": robust.filter_index(err, model, pid, filt, DT),
        "true_stable": structures.is_stable_with(pid, filt, model, *true_q),
    }


def no_less_robust(a: dict, s: dict) -> list[str]:
    why = []
    if a["delay"][1] < s["delay"][1] - 1e-5 or a["delay"][0] > s["delay"][0] + 1e-5:
        why.append("delay range")
    if a["freq"][0] > s["freq"][0] + 1e-9 or a["freq"][1] < s["freq"][1] - 1e-9:
        why.append("frequency range")
    if a["index"] > s["index"] * (1 + 1e-12):
        why.append("FRF index")
    if s["true_stable"] and not a["true_stable"]:
        why.append("true plant")
    return why


def main(n: int = 56, seed: int = 20) -> dict:
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(n):
        true, name = random_plant(rng, k)
        frf = measured(true, seed=1000 + k)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fit = fit_sopdt(frf, (1.0, 80.0), model="sampled")
        model = fit.plant
        ratio = RATIOS[k % len(RATIOS)]
        f_t = ratio * model.freq_hz
        err = robust.model_error(frf, fit.model_response(frf.freq_hz))
        try:
            pid = tune_discrete(model, f_t, ZETA_T, DT)
        except ValueError as exc:
            print(f"{name}: no design ({exc})")
            continue
        true_q = true.sampled_q(DT)
        smith = evaluate(model, pid, structures.ErrorFilter(), f_t, err, true_q, None)
        row = {"name": name, "ratio": ratio, "smith": smith}
        try:
            old_f = structures.design_filter(model, pid)
            row["old"] = evaluate(model, pid, old_f, f_t, err, true_q, smith["setpoint"])
        except ValueError:
            row["old"] = None
        choice = structures.choose_structure(
            model, pid, f_t, frf_index=lambda filt, e=err, m=model, c=pid: robust.filter_index(e, m, c, filt, DT)
        )
        row["auto_structure"] = choice.structure
        row["auto_options"] = choice.options
        row["auto"] = evaluate(model, pid, choice.filter, f_t, err, true_q, smith["setpoint"])
        row["per_plant"] = row["auto"] if choice.structure != "smith" else None
        row["auto_violations"] = no_less_robust(row["auto"], smith)
        row["old_violations"] = None if row["old"] is None else no_less_robust(row["old"], smith)
        rows.append(row)

        def fmt(d):
            if d is None:
                return f"{'-':>37s}"
            st = "nan" if math.isnan(d["settle_s"]) else f"{d['settle_s'] * 1e3:.0f}"
            return (
                f"{d['delay'][1] * 1e3:6.1f} ms {d['freq'][0]:+.2f}/{d['freq'][1]:+.2f} {st:>5s} ms "
                f"i {d['index']:5.2f}{'' if d['true_stable'] else ' U'}"
            )

        opts = "" if choice.structure == "smith" else f"({choice.options['freq_ratio']:g}, {choice.options['zeta']:g})"
        print(
            f"{name:42s} wt/w {ratio:.2f} | smith {fmt(smith)} | old {fmt(row['old'])} | auto {choice.structure[:8]:8s}"
            f"{opts:11s} {fmt(row['auto'])}"
            + (f"  LESS ROBUST: {row['auto_violations']}" if row["auto_violations"] else ""),
            flush=True,
        )
    return summarize(rows)


def _ratio(a: float, b: float) -> float:
    return a / b if math.isfinite(a) and math.isfinite(b) and b > 0 else math.nan


def summarize(rows: list) -> dict:
    n = len(rows)
    out = {"plants": n}
    out["auto_less_robust"] = sum(bool(r["auto_violations"]) for r in rows)
    old = [r for r in rows if r["old"] is not None]
    out["old_less_robust"] = sum(bool(r["old_violations"]) for r in old)
    out["old_delay_shorter"] = sum("delay range" in r["old_violations"] for r in old)
    out["auto_chose_filtered"] = sum(r["auto_structure"] != "smith" for r in rows)
    chosen = [r for r in rows if r["auto_structure"] != "smith"]
    speed = np.array([_ratio(r["smith"]["settle_s"], r["auto"]["settle_s"]) for r in chosen])
    speed = speed[np.isfinite(speed)]
    gain_delay = np.array([(r["auto"]["delay"][1] - r["smith"]["delay"][1]) * 1e3 for r in rows])
    gain_index = np.array([r["smith"]["index"] - r["auto"]["index"] for r in rows])
    out["settling_speedup_when_filtered"] = (
        (float(np.median(speed)), float(np.min(speed)), float(np.max(speed))) if speed.size else None
    )
    out["delay_gain_ms"] = (float(np.median(gain_delay)), float(np.min(gain_delay)))
    out["index_gain"] = (float(np.median(gain_index)), float(np.min(gain_index)))
    dev = [r[k]["setpoint_dev"] for r in rows for k in ("old", "auto") if r[k] is not None]
    out["setpoint_max_dev"] = float(max(dev)) if dev else 0.0
    per_ratio = {}
    for ratio in RATIOS:
        rr = [r for r in old if r["ratio"] == ratio]
        per_ratio[ratio] = {
            "cases": len(rr),
            "old_delay_shorter": sum("delay range" in r["old_violations"] for r in rr),
            "old_less_robust": sum(bool(r["old_violations"]) for r in rr),
            "auto_filtered": sum(r["auto_structure"] != "smith" for r in rows if r["ratio"] == ratio),
        }
    out["per_ratio"] = per_ratio
    print()
    print(
        f"{n} plants; auto less robust than smith on {out['auto_less_robust']} (delay, frequency, FRF index, true plant)"
    )
    print(
        f"old rule less robust than smith on {out['old_less_robust']} of {len(old)} "
        f"(a shorter delay range on {out['old_delay_shorter']})"
    )
    print(f"auto chose filtered_smith on {out['auto_chose_filtered']} of {n}, smith on the others")
    if out["settling_speedup_when_filtered"]:
        med, worst, best = out["settling_speedup_when_filtered"]
        print(
            f"  disturbance settling, smith / auto where auto filters: median {med:.2f}x, worst {worst:.2f}x, best {best:.2f}x"
        )
    print(
        f"  delay edge gained, auto - smith: median {out['delay_gain_ms'][0]:+.2f} ms, worst {out['delay_gain_ms'][1]:+.2f} ms"
    )
    print(f"  FRF index, smith - auto: median {out['index_gain'][0]:+.3f}, worst {out['index_gain'][1]:+.3f}")
    print(f"  setpoint response, largest deviation from smith's (G_t): {out['setpoint_max_dev']:.2e}")
    for ratio, d in per_ratio.items():
        print(
            f"  wt/w {ratio:.2f}: old rule less robust on {d['old_less_robust']} of {d['cases']} "
            f"(shorter delay range {d['old_delay_shorter']}); auto filters on {d['auto_filtered']}"
        )
    return out


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 56)
