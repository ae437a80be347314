"""Where filtered_smith's pole rule comes from (issue 10, part 2): F's pole pair swept in
frequency (x the plant's) and damping, once (a single biquad, the earlier design's family) or
twice (the structure's F = N / D^2), each design measured on the model it is designed from and on
the noise-free twin, beside the paper's structure:

- the range of true delays the sampled loop survives (the issue's "no worse" robustness),
- the 2 % settling of a 1 Nm input-disturbance step on the model (the issue's 3x target),
- the same step at the motor on the twin (beyond.disturbance_run, as ``rdht reproduce``).

The design model is fitted from the twin's own 20 s chirp, as ``rdht reproduce``'s beyond
section does. A few seconds.

    python studies/filter_poles.py
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from rdht.control import structures
from rdht.control.controller import TorqueController
from rdht.control.tuning import tune_discrete
from rdht.paper import beyond
from rdht.paper.beyond.experiments import _settle_after
from rdht.twin import Bench, paper_bench

W_T_HZ, ZETA_T, DT = 25.0, math.sqrt(0.5), 1e-3


def _settling(y: np.ndarray) -> float:
    """Time (s) of the last exit from +/- 2 % of the peak."""
    out = np.nonzero(np.abs(y) > 0.02 * np.max(np.abs(y)))[0]
    return (out[-1] + 1) * DT


def measure(model, pid, filt, quiet: Bench) -> dict:
    rob = structures.robustness(pid, filt, model, search_s=model.delay_s + 30e-3, resolution_s=1e-5)
    lt = structures.loop_transfer(pid, filt, model.discretize(DT), *structures.plant_q(model, DT))
    ctl = TorqueController(pid, model=model, structure="filtered_smith", error_filter=filt)
    run = beyond.disturbance_run(quiet, ctl, 800, 0.1, motor_nm=1.0)
    _, twin_s = _settle_after(run["t_s"], run["T_p"], 0.1)
    return {
        "delay_max_ms": rob.delay_max_s * 1e3,
        "freq_10": rob.stable_freq_minus_10 and rob.stable_freq_plus_10,
        "model_s": _settling(lt.step_response("disturbance", 2000)),
        "twin_s": twin_s,
    }


def main() -> list[dict]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = beyond.identify_twin(Bench(paper_bench(1.5), seed=0), 20.0).fit.plant
    quiet = Bench(paper_bench(1.5), seed=1, noise=False)
    pid = tune_discrete(model, W_T_HZ, ZETA_T, DT)
    ref = measure(model, pid, structures.ErrorFilter(), quiet)
    print(
        f"design model: w {model.freq_hz:.2f} Hz, zeta {model.zeta:.4f}, tau {model.delay_s * 1e3:.2f} ms; "
        f"smith: delays up to {ref['delay_max_ms']:.2f} ms, settling {ref['model_s'] * 1e3:.0f} ms on the model, "
        f"{ref['twin_s'] * 1e3:.0f} ms on the twin"
    )
    print("pairs  w_f/w  zeta_f  delay max  +/-10%  model x  twin x   (x: smith's settling / this one's)")
    rows = []
    for pairs in (1, 2):
        for ratio in (0.6, 0.76, 0.9, 1.0, 1.1, 1.2, 1.3, 1.5):
            for zeta in (0.5, 0.6, 0.75, 1.0):
                try:
                    filt = structures.design_filter(model, pid, ratio, zeta, pairs=pairs)
                    m = measure(model, pid, filt, quiet)
                except ValueError as exc:  # a loop unstable on its own model
                    print(f"{pairs:5d}  {ratio:5.2f}  {zeta:6.2f}  {exc}")
                    continue
                row = {"pairs": pairs, "freq_ratio": ratio, "zeta": zeta, **m}
                row["model_x"] = ref["model_s"] / m["model_s"]
                row["twin_x"] = ref["twin_s"] / m["twin_s"] if math.isfinite(m["twin_s"]) else 0.0
                rows.append(row)
                ok = m["delay_max_ms"] >= ref["delay_max_ms"] and m["freq_10"] and row["model_x"] >= 3.0
                print(
                    f"{pairs:5d}  {ratio:5.2f}  {zeta:6.2f}  {m['delay_max_ms']:6.2f} ms  {m['freq_10']!s:6s}  "
                    f"{row['model_x']:6.2f}  {row['twin_x']:6.2f}"
                    + ("   <- no worse, >= 3x on the model" if ok else "")
                )
    for pairs in (1, 2):
        good = [r for r in rows if r["pairs"] == pairs and r["delay_max_ms"] >= ref["delay_max_ms"] and r["freq_10"]]
        if good:
            tx = [r["twin_x"] for r in good]
            print(
                f"pairs {pairs}: {len(good)} designs no worse than smith on delay and +/-10 %; "
                f"on the twin {min(tx):.2f}-{max(tx):.2f}x"
            )
        else:
            print(f"pairs {pairs}: no design survives as much delay as smith")
    return rows


if __name__ == "__main__":
    main()
