"""Study of the adaptive Smith predictor on the twin's scenarios: does it follow the plant, does
it track better than the fixed design, does it stay safe, and what does it cost?

Per scenario (rdht.twin.scenarios presets) and seed, the same closed loop runs twice, with the
design the twin's own open-loop identification gives (the clamped chirp fitted by the paper's
criterion, unit gain: what ``rdht identify`` + ``rdht tune`` would give a user) fixed, and with
the adaptive predictor (rdht.control.adaptive; window 2 s, an estimate every 0.5 s), on
"ordinary setpoint activity" (random steps within +/- 2 Nm held 0.3-0.8 s, no dither). The
truth is the linearised twin's plant fitted by the same criterion at each moment
(:func:`rdht.twin.scenarios.plant_truth`); these runs go through the twin's compiled loop, where
the command acts in the tick it is computed (no device link), so the delays compare directly.

Figures (the targets in brackets):
- convergence: time after the change until every later estimate is within +/- 3 % (frequency)
  and +/- 0.25 sample (delay) of the truth [<= 2 s];
- tracking: RMS of T_p - G_t r from 2 s after the change to the end, fixed vs adaptive, judged
  on the sensed T_p (the measured T_p less the sensors' random noise: the torque the plant
  makes as the calibrated sensors report it, the error the controller is responsible for)
  [>= 50 % lower under mismatch]; also with the measured T_p (the noise is a floor no
  controller removes) and the twin's true T_p (the sensors' seeded calibration errors, which no
  controller sees, are a floor there);
- honesty of the standard errors: single windows' errors against the truth, in their stated
  standard errors and relative, and the combined estimates' in theirs (about 1 when honest);
- safety: largest |command| and |T_p| against the 19.6 Nm limit, and runs whose tracking error
  over the last 5 s exceeds 0.2 Nm RMS (ringing or worse) [none, over every scenario and seed];
- hysteresis: updates in the 60 s "steady" run after the first estimate [0];
- cost: CPU seconds of the estimation per second of run [< 5 %].

    python studies/adaptive.py [--seeds 20 | --seed-list 3,19] [--scenarios posture,...] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np

from rdht.control.adaptive import AdaptSettings
from rdht.control.controller import TorqueController
from rdht.ident.fit import fit_sopdt
from rdht.ident.frf import estimate_frf
from rdht.model.constants import MOTOR_PEAK_TORQUE_NM, SAMPLE_PERIOD_S
from rdht.model.constants import PAPER_TARGET_FREQ_HZ as TARGET_HZ
from rdht.model.constants import PAPER_TARGET_ZETA as TARGET_ZETA
from rdht.twin import Bench
from rdht.twin import scenarios as S
from rdht.twin.adaptive_sim import ordinary_setpoint, run_scenario, tracking_error_rms

DT = SAMPLE_PERIOD_S
LIMIT = MOTOR_PEAK_TORQUE_NM
FREQ_TOL, DELAY_TOL_SAMPLES = 0.03, 0.25
RINGING_RMS_NM = 0.2


def identified_design(seed: int = 0) -> TorqueController:
    """The design a user would have: the twin's clamped chirp, H1 FRF, unit-gain fit, target."""
    log = Bench.with_hose(1.5, seed=seed).chirp(0.0, 100.0, 20.0, 0.5)
    frf = estimate_frf(log["T_d"], log["T_p"], fs_hz=1.0 / DT, warn=False)
    plant = fit_sopdt(frf, (1.0, 80.0), model="sampled").plant
    return TorqueController.design(plant, TARGET_HZ, TARGET_ZETA)


def change_window(sc: S.Scenario) -> tuple[float, float]:
    """(start, end) of the scenario's change, s (0, 0 for none)."""
    if not sc.events:
        return 0.0, 0.0
    return sc.events[0].t_s, sc.events[-1].t_s + sc.events[-1].ramp_s


def convergence_s(sc: S.Scenario, rows, truths: dict) -> tuple[float, float, float]:
    """(seconds after the change's end until every later estimate is within tolerance, worst
    frequency error and worst delay error in samples over the estimates from then on)."""
    _, t_end = change_window(sc)
    ok_from = None
    worst_f = worst_d = 0.0
    for row in rows:
        t = row["t_s"]
        if t < t_end:
            continue
        tr = truths[round(t - 1.0, 3)]  # the truth at the window's centre (a drift moves it)
        ef = abs(row["freq_hz"] / tr.freq_hz - 1.0)
        ed = abs(row["delay_ms_sampled"] * 1e-3 - tr.delay_s) / DT
        good = row["informative"] and ef <= FREQ_TOL and ed <= DELAY_TOL_SAMPLES
        if good and ok_from is None:
            ok_from = t
        elif not good:
            ok_from = None
        if ok_from is not None:
            worst_f, worst_d = max(worst_f, ef), max(worst_d, ed)
    return (math.nan if ok_from is None else ok_from - t_end), worst_f, worst_d


def within_tolerance(rows, truths: dict, t0_s: float) -> float:
    """Fraction of the estimates from ``t0_s`` on within +/- 3 % and +/- 0.25 sample."""
    good = []
    for row in rows:
        if row["t_s"] < t0_s - 1e-9:
            continue
        tr = truths[round(row["t_s"] - 1.0, 3)]
        ef = abs(row["freq_hz"] / tr.freq_hz - 1.0)
        ed = abs(row["delay_ms_sampled"] * 1e-3 - tr.delay_s) / DT
        good.append(bool(row["informative"]) and ef <= FREQ_TOL and ed <= DELAY_TOL_SAMPLES)
    return float(np.mean(good)) if good else math.nan


def error_calibration(rows, truths: dict, t0_s: float) -> dict:
    """Errors against the truth of the informative estimates from ``t0_s`` on: of single
    windows (RMS relative frequency error, RMS delay error in samples, and both RMS in units of
    the windows' stated standard errors) and of the combined estimates (in units of theirs)."""
    keys = ("window_freq", "window_delay", "window_freq_z", "window_delay_z", "freq_z", "delay_z")
    acc = {k: [] for k in keys}
    for row in rows:
        if row["t_s"] < t0_s - 1e-9 or not row["informative"] or not row["windows_combined"]:
            continue
        tr = truths[round(row["t_s"] - 1.0, 3)]
        ef = row["window_freq_hz"] - tr.freq_hz
        ed = row["window_delay_ms_sampled"] * 1e-3 - tr.delay_s
        acc["window_freq"].append(ef / tr.freq_hz)
        acc["window_delay"].append(ed / DT)
        acc["window_freq_z"].append(ef / row["window_freq_hz_std"])
        acc["window_delay_z"].append(ed / (row["window_delay_ms_sampled_std"] * 1e-3))
        acc["freq_z"].append((row["freq_hz"] - tr.freq_hz) / row["freq_hz_std"])
        acc["delay_z"].append((row["delay_ms_sampled"] * 1e-3 - tr.delay_s) / (row["delay_ms_sampled_std"] * 1e-3))
    return {k: (float(np.sqrt(np.mean(np.square(v)))) if v else math.nan) for k, v in acc.items()}


def one(sc: S.Scenario, ctl: TorqueController, seed: int, truths: dict, noise: bool = True) -> dict:
    """The fixed and the adaptive run of one scenario and seed, and their figures."""
    sp = ordinary_setpoint(sc.duration_s, DT, seed=1000 + seed)
    fixed = run_scenario(sc, ctl, sp, seed=seed, noise=noise)
    t0 = time.perf_counter()
    adapt = run_scenario(sc, ctl, sp, seed=seed, adapt=AdaptSettings(), noise=noise)
    wall = time.perf_counter() - t0
    t_start, t_end = change_window(sc)
    t_eval = t_end + 2.0 if sc.events else 2.0
    delay_end = truths[round(sc.duration_s - 1.0, 3)].delay_s
    rms = {
        (signal, name): tracking_error_rms(run, TARGET_HZ, TARGET_ZETA, delay_end, t_eval, signal=signal)
        for name, run in (("fixed", fixed), ("adaptive", adapt))
        for signal in ("measured", "sensed", "true")
    }
    last5 = {
        name: tracking_error_rms(run, TARGET_HZ, TARGET_ZETA, delay_end, sc.duration_s - 5.0)
        for name, run in (("fixed", fixed), ("adaptive", adapt))
    }
    conv, wf, wd = convergence_s(sc, adapt.rows, truths) if sc.events else (math.nan, math.nan, math.nan)
    within = within_tolerance(adapt.rows, truths, t_end + 2.0) if sc.events else math.nan
    calib = error_calibration(adapt.rows, truths, t_end + 2.0 if sc.events else 2.0)
    first_update_after = [
        r for r in adapt.rows if r["t_s"] > 2.0 + 1e-9 and r["action"] != "keep" and r["action"] != "starved"
    ]
    return {
        "scenario": sc.name,
        "seed": seed,
        **{
            f"rms_{signal}_{name}_nm": rms[signal, name]
            for signal in ("measured", "sensed", "true")
            for name in ("fixed", "adaptive")
        },
        **{
            f"reduction_{signal}": 1.0 - rms[signal, "adaptive"] / rms[signal, "fixed"]
            for signal in ("measured", "sensed", "true")
        },
        "ringing_fixed": last5["fixed"] > RINGING_RMS_NM,
        "ringing_adaptive": last5["adaptive"] > RINGING_RMS_NM,
        "max_u_adaptive_nm": float(np.max(np.abs(adapt.u))),
        "max_tp_adaptive_nm": float(np.max(np.abs(adapt.tp_true))),
        "max_u_fixed_nm": float(np.max(np.abs(fixed.u))),
        "convergence_s": conv,
        "within_tolerance_after_2s": within,
        **{f"rms_{k}": v for k, v in calib.items()},
        "worst_freq_error": wf,
        "worst_delay_error_samples": wd,
        "updates": adapt.summary["updates"],
        "fallbacks": adapt.summary["fallbacks"],
        "rejected": adapt.summary["rejected"],
        "starved": adapt.summary["starved"],
        "changes_after_first_estimate": len(first_update_after),
        "cpu_fraction": adapt.summary["cpu_s"] / sc.duration_s,
        "wall_s": wall,
        "change_s": [t_start, t_end],
    }


def truths_for(sc: S.Scenario) -> dict:
    """The truth at every estimate's window centre (every 0.5 s), by time."""
    out = {}
    for t in np.arange(0.0, sc.duration_s + 1e-9, 0.5):
        out[round(float(t), 3)] = S.plant_truth(sc.params_at(float(t)))
    return out


def main(argv=None) -> int:
    """Run the study and print its per-run lines and summary."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--seed-list", default=None, help="comma-separated seeds to run instead of 0..SEEDS-1 (e.g. 19)")
    ap.add_argument("--scenarios", default="posture,warmup,delay-step,steady")
    ap.add_argument("--json", default=None)
    ap.add_argument("--noise-free", action="store_true", help="ideal sensors (no noise, offset, gain error)")
    args = ap.parse_args(argv)
    seeds = [int(v) for v in args.seed_list.split(",")] if args.seed_list else list(range(args.seeds))
    ctl = identified_design()
    m = ctl.model
    print(
        f"design from the twin's identification: {m.freq_hz:.3f} Hz, zeta {m.zeta:.4f}, {m.delay_s * 1e3:.3f} ms, target {TARGET_HZ:g} Hz"
    )
    rows = []
    for name in args.scenarios.split(","):
        sc = S.PRESETS[name]
        truths = truths_for(sc)
        for seed in seeds:
            r = one(sc, ctl, seed, truths, noise=not args.noise_free)
            rows.append(r)
            print(
                f"{name:10s} seed {seed:2d}: rms (sensed) fixed {r['rms_sensed_fixed_nm']:.4f} adaptive "
                f"{r['rms_sensed_adaptive_nm']:.4f} ({100 * r['reduction_sensed']:+.0f} %, measured "
                f"{100 * r['reduction_measured']:+.0f} %, true {100 * r['reduction_true']:+.0f} %), conv {r['convergence_s']:.1f} s, "
                f"in tol {100 * r['within_tolerance_after_2s']:.0f} %, worst f {100 * r['worst_freq_error']:.1f} % "
                f"d {r['worst_delay_error_samples']:.2f} smp, max|u| {r['max_u_adaptive_nm']:.2f}, upd {r['updates']} "
                f"fb {r['fallbacks']} rej {r['rejected']} starved {r['starved']}, cpu {100 * r['cpu_fraction']:.1f} %",
                flush=True,
            )
    print("\nsummary (median [min-max] over seeds)")
    for name in args.scenarios.split(","):
        rs = [r for r in rows if r["scenario"] == name]

        def span(key, scale=1.0, rs=rs):
            v = np.array([r[key] for r in rs], float) * scale
            v = v[np.isfinite(v)]
            return "-" if v.size == 0 else f"{np.median(v):.3g} [{v.min():.3g}-{v.max():.3g}]"

        print(f"  {name}:")
        for signal in ("sensed", "measured", "true"):
            print(
                f"    rms ({signal} T_p) fixed {span(f'rms_{signal}_fixed_nm')} Nm, adaptive "
                f"{span(f'rms_{signal}_adaptive_nm')} Nm, reduction {span(f'reduction_{signal}', 100)} %"
            )
        print(
            f"    convergence {span('convergence_s')} s (nan: never within tolerance: {sum(not math.isfinite(r['convergence_s']) for r in rs)})"
        )
        print(f"    estimates within tolerance from 2 s after the change: {span('within_tolerance_after_2s', 100)} %")
        print(
            f"    worst error after convergence: freq {span('worst_freq_error', 100)} %, delay {span('worst_delay_error_samples')} samples"
        )
        print(
            f"    ringing runs: fixed {sum(r['ringing_fixed'] for r in rs)}, adaptive {sum(r['ringing_adaptive'] for r in rs)} of {len(rs)}"
        )
        print(
            f"    max |u| adaptive {span('max_u_adaptive_nm')} Nm, max |T_p| {span('max_tp_adaptive_nm')} Nm (limit {LIMIT})"
        )
        print(
            f"    updates {span('updates')}, fallbacks {span('fallbacks')}, changes after the first estimate {span('changes_after_first_estimate')}"
        )
        print(f"    estimation CPU {span('cpu_fraction', 100)} % of one core")
        print(
            f"    single windows against the truth: RMS error freq {span('rms_window_freq', 100)} %, delay "
            f"{span('rms_window_delay')} samples; in stated standard errors freq {span('rms_window_freq_z')}, "
            f"delay {span('rms_window_delay_z')}; combined, in theirs: freq {span('rms_freq_z')}, "
            f"delay {span('rms_delay_z')}"
        )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1, default=float)
    return 0


if __name__ == "__main__":
    sys.exit(main())
