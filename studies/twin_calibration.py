"""Held-out check of ``rdht twin calibrate``: how well does a twin calibrated on a bench's logs
predict a log it was not fitted to?

The "bench" is the twin itself with hidden parameters changed (hose length, friction on both
sides, the input side's stiffness, the line's friction factor), with its sensors' noise, offsets
and gain errors. Its five 20 s calibration logs (three clamped chirps of different amplitude and
bias, a static test, a backdrive test) are fitted starting from the paper's bench; then the
calibrated twin, the uncalibrated prior and the hidden truth each predict a held-out log (a
clamped chirp at another amplitude and bias, and a closed-loop step train under the paper's
Smith controller) from its commands. Reported per predictor: the FRF error (median over
2-80 Hz of |H_pred - H_meas| / |H_meas|, T_d -> T_p) and the time-domain RMS of T_p's error,
absolute and relative to the signal. The truth's errors are the measurement's own noise: the
floor any calibration can reach. Two cases: the hose length measured with a tape (the fit is
told it), and the hose length unknown (the fit keeps the prior's 150 cm and must absorb it).

Not a test and not a benchmark (a few minutes): ``python studies/twin_calibration.py [--quick]``
(``--quick``: 8 s logs). Writes ``studies/twin_calibration.json``.
"""

from __future__ import annotations

import json
import math
import os
import sys

import numpy as np

from rdht.ident.excitation import chirp
from rdht.twin import Bench, clamped, paper_bench
from rdht.twin import fitlogs as F

HIDDEN = {
    "transmission.hose_length_m": 1.8,
    "transmission.input_coulomb_friction_nm": 0.26,
    "transmission.output_coulomb_friction_nm": 0.14,
    "transmission.input_side_stiffness_n_m": 3.8e5,
    "transmission.hose_friction_factor": 15.0,
}


def _held_out(truth, seed: int, duration_s: float) -> list[F.TestLog]:
    """A chirp at an amplitude and bias not used in the fit, and a closed-loop step train."""
    from rdht.control.controller import TorqueController
    from rdht.twin.calibrate import identify_twin

    dt = truth.sample_period_s
    ex = chirp(0.0, 100.0, duration_s, 0.6, bias=0.5, fs_hz=1.0 / dt)
    ch = Bench(truth, seed=seed + 100).run(clamped(truth), commands=ex.value)
    # the paper's controller, designed on the prior twin (as a user would before calibrating)
    plant = identify_twin(paper_bench(1.5), hose_lengths_m=(1.5,), model="sampled")[1.5].plant
    ctl = TorqueController.design(plant, 25.0, math.sqrt(0.5))
    n = int(round(duration_s / dt))
    sp = np.where((np.arange(n) // 500) % 2 == 1, 1.0, 0.0)
    cl = Bench(truth, seed=seed + 101).run(clamped(truth), controller=ctl, setpoint=sp)
    return [
        F.TestLog("chirp", "held-out chirp A0.6 bias0.5", {k: ch[k] for k in ("T_d", "T_p")}, dt),
        F.TestLog("chirp", "held-out closed-loop steps", {k: cl[k] for k in ("T_d", "T_p")}, dt),
    ]


def _errors(params, log: F.TestLog) -> dict:
    sim = F.replay(params, log)
    y, yp = log.columns["T_p"], sim["T_p"]
    hm = F._frf(log.columns["T_d"], y, log.dt)
    hp = F._frf(log.columns["T_d"], yp, log.dt)
    e = yp - y
    e = e - e.mean()  # the sensors' zero offset is no part of the prediction
    return {
        "frf_median_rel_error": float(np.median(np.abs(hp - hm) / np.abs(hm))),
        "time_rms_nm": float(np.sqrt(np.mean(e**2))),
        "time_rms_rel": float(np.sqrt(np.mean(e**2)) / np.std(y)),
    }


def case(hose_known: bool, duration_s: float, seed: int = 3) -> dict:
    """Calibrate on logs of the hidden bench (hose length known or not) and predict a held-out log."""
    truth = F.with_values(paper_bench(1.5), HIDDEN)
    logs = F.run_tests(truth, seed=seed, duration_s=duration_s)
    prior = paper_bench(truth.transmission.hose_length_m if hose_known else 1.5)
    cal = F.calibrate(logs, prior)
    held = _held_out(truth, seed, duration_s)
    out = {
        "hose_known": hose_known,
        "calibration_s": cal.elapsed_s,
        "replays": cal.nfev,
        "estimates": {
            k: {"fitted": v, "standard_error": se, "true": F.get(truth, k), "prior": cal.prior[k]}
            for k, (v, se) in cal.estimates.items()
        },
        "undetermined": cal.undetermined,
        "held_out": {},
    }
    for lg in held:
        out["held_out"][lg.path] = {
            "calibrated": _errors(cal.params, lg),
            "prior": _errors(prior, lg),
            "truth (noise floor)": _errors(truth, lg),
        }
    return out


def main(quick: bool = False) -> dict:
    """Both cases (hose length known, unknown), on 20 s logs (8 s when ``quick``); prints and returns
    the results."""
    dur = 8.0 if quick else 20.0
    res = {"duration_s": dur, "hidden": HIDDEN, "cases": [case(True, dur), case(False, dur)]}
    for c in res["cases"]:
        print(
            f"hose length {'known' if c['hose_known'] else 'unknown (prior 150 cm)'}: calibration "
            f"{c['calibration_s']:.0f} s, {c['replays']} replays of the five logs"
        )
        for k, e in c["estimates"].items():
            z = (e["fitted"] - e["true"]) / e["standard_error"] if e["standard_error"] > 0 else float("nan")
            print(
                f"  {k:<48} fitted {e['fitted']:10.4g} +- {e['standard_error']:8.2g}  true {e['true']:10.4g}"
                f"  ({z:+.1f} SE)  prior {e['prior']:10.4g}"
            )
        for name, rows in c["held_out"].items():
            print(f"  {name}:")
            for who, r in rows.items():
                print(
                    f"    {who:<20} FRF error {100 * r['frf_median_rel_error']:6.2f} %   T_p RMS "
                    f"{1e3 * r['time_rms_nm']:7.2f} mNm ({100 * r['time_rms_rel']:5.2f} % of the signal)"
                )
    path = os.path.join(os.path.dirname(__file__), "twin_calibration.json")
    with open(path, "w") as fh:
        json.dump(res, fh, indent=1)
    print(f"wrote {path}")
    return res


if __name__ == "__main__":
    main(quick="--quick" in sys.argv[1:])
