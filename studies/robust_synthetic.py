"""Validation study of the robustness certificate (issue 10, part 1): is the predicted maximum
target safe (never above the true stability onset) and useful (not a small fraction of it) on
plants whose unmodelled dynamics the SOPDT fit misses?

27 random plants: the paper's 32 Hz first mode times an antiresonance-resonance pair at 40-90 Hz,
or plus a second mode at 50-100 Hz sharing 5-30 % of the gain, each "measured" as an H1 FRF whose
noise its coherence implies (tests/control/test_robust.py's constructors), fitted, certified per
structure, and compared with the exact onset of the sampled loop on the true plant. Not a speed
benchmark and not run by the test suite (a few seconds; needs the test extras, pip install
'.[test]', for the tests' plant constructors); tests/control/test_robust.py runs five of these plants
per structure.

    python studies/robust_synthetic.py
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
from test_robust import DT, measured, pair_plant, two_mode_plant

from rdht.control import robust
from rdht.ident.fit import fit_sopdt


def main(n: int = 27, seed: int = 7) -> dict:
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(n):
        if k % 2:
            fz = rng.uniform(40.0, 90.0)
            plant, name = pair_plant(fz, fz * rng.uniform(1.15, 1.4)), f"pair at {fz:.0f} Hz"
        else:
            f2 = rng.uniform(50.0, 100.0)
            plant, name = two_mode_plant(f2, rng.uniform(0.05, 0.3)), f"mode at {f2:.0f} Hz"
        frf = measured(plant, seed=100 + k)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fit = fit_sopdt(frf, (1.0, 80.0), model="sampled")
        err = robust.model_error(frf, fit.model_response(frf.freq_hz))
        for st in ("smith", "filtered_smith"):
            kw = {"structure": st, "search_hz": (1.0, 120.0)}
            pred = robust.max_target(err, fit.plant, ZETA_T, DT, **kw).max_target_freq_hz
            onset = robust.true_onset(plant.sampled_q(DT), fit.plant, ZETA_T, DT, **kw)
            rows.append((name, st, pred, onset))
            flag = "UNSAFE" if pred > onset else ""
            print(f"{name:16s} {st:15s} predicted {pred:6.2f} Hz  onset {onset:6.2f} Hz {flag}", flush=True)
    out = {}
    for st in ("smith", "filtered_smith"):
        r = np.array([(p, o) for _, s, p, o in rows if s == st and not math.isnan(p)])
        out[st] = {"unsafe": int(np.sum(r[:, 0] > r[:, 1])), "median_ratio": float(np.median(r[:, 0] / r[:, 1]))}
        print(f"{st}: {out[st]['unsafe']} unsafe of {len(r)}, median predicted / onset {out[st]['median_ratio']:.2f}")
    return out


if __name__ == "__main__":
    main()
