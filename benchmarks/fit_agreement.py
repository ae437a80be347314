"""Do two checkouts fit alike? Every field of a fixed set of fits, dumped by one checkout and
compared with another's: for speed work on ``rdht.ident.fit`` that must not change answers.

The set: eight plants (Table I's three, two sharp 5-10 Hz resonances, a heavily and an
over-damped plant, a 1.5 static gain), 2 s and 20 s chirp records without noise and with 5 %
and 20 % output noise, each fitted with the defaults (sampled model, leakage term) and with
``model="continuous"``, ``free_gain=True``, ``criterion="rms"`` and ``leakage=False``, and
continuous-model FRFs with a ripple: 184 fits. ``compare`` prints how many are bit-identical
and, per field, the largest relative difference and where.

    PYTHONPATH=/path/to/other/src python benchmarks/fit_agreement.py dump other.pkl
    python benchmarks/fit_agreement.py dump mine.pkl
    python benchmarks/fit_agreement.py compare other.pkl mine.pkl
"""

from __future__ import annotations

import dataclasses
import pickle
import sys

import numpy as np

from rdht.ident import excitation
from rdht.ident.fit import fit_sopdt
from rdht.ident.frf import FrequencyResponse, estimate_frf
from rdht.model.plant import PlantModel

OPTIONS = ({}, {"model": "continuous"}, {"free_gain": True}, {"criterion": "rms"}, {"leakage": False})
#: fields that are settings, not results
SETTINGS = ("reasons", "fit_quality", "model", "band_hz", "n_points", "sample_period_s")


def _plants() -> list[PlantModel]:
    return [
        PlantModel.from_table1(150),
        PlantModel.from_table1(100),
        PlantModel.from_table1(200),
        PlantModel(5.0, 0.01, 3e-3),
        PlantModel(10.0, 0.01, 3e-3),
        PlantModel(60.0, 0.9, 1.2e-3),
        PlantModel(20.0, 2.5, 0.0),
        PlantModel(32.0, 0.3, 7.77e-3, 1.5),
    ]


def fits() -> dict:
    """The set's fits by (record s, plant, seed, options) and ("continuous", plant)."""
    out = {}
    plants = _plants()
    for duration_s in (2, 20):
        ex = excitation.chirp(0, 100, duration_s, 0.5)
        for i, p in enumerate(plants):
            y0 = p.discretize(1e-3).simulate(ex.value)
            for seed, noise in ((0, 0.0), (1, 0.05), (2, 0.2)):
                y = y0 + np.random.default_rng(seed).normal(size=y0.size) * noise * np.std(y0)
                frf = estimate_frf(ex.value, y, 1000.0, warn=False)
                for kw in OPTIONS:
                    if duration_s == 20 and kw and seed != 1:
                        continue  # the 20 s records' options on one noise level
                    out[(duration_s, i, seed, tuple(kw.items()))] = fit_sopdt(frf, **kw)
    f = np.linspace(1, 80, 400)
    for i, p in enumerate(plants):
        h = p.frequency_response(f) * (1 + 0.01 * np.sin(3 * f))
        out[("continuous", i)] = fit_sopdt(FrequencyResponse(f, h, np.nan, 1))
    return out


def _fields(r) -> dict:
    d = {f.name: getattr(r, f.name) for f in dataclasses.fields(r)}
    p = d["plant"]
    d["plant"] = (p.freq_hz, p.zeta, p.delay_s, p.gain)
    return d


def compare(a: dict, b: dict) -> None:
    """Print the bit-identical count, verdicts that differ and the worst relative difference
    per field."""
    worst, identical = {}, 0
    for key in a:
        ra, rb = a[key], b[key]
        if (ra["fit_quality"], ra["reasons"]) != (rb["fit_quality"], rb["reasons"]):
            print("verdict differs:", key, ra["reasons"], rb["reasons"])
        same = True
        for name, x in ra.items():
            if name in SETTINGS:
                continue
            y = rb[name]
            pairs = [(f"{name}.{k}", x[k], y[k]) for k in x] if isinstance(x, dict) else [(name, x, y)]
            for label, u, v in pairs:
                u, v = np.asarray(u, float), np.asarray(v, float)
                if u.tobytes() == v.tobytes():
                    continue
                same = False
                with np.errstate(all="ignore"):
                    rel = np.where((u == v) | (np.isnan(u) & np.isnan(v)), 0.0, np.abs(u - v) / np.abs(u))
                rel = float(np.nanmax(rel)) if rel.size else 0.0
                if rel >= worst.get(label, (-1.0, None))[0]:
                    worst[label] = (rel, key)
        identical += same
    print(f"{identical}/{len(a)} fits bit-identical")
    for label, (rel, key) in sorted(worst.items(), key=lambda t: -t[1][0]):
        print(f"  {label:30s} max relative difference {rel:.3g} at {key}")


if __name__ == "__main__":
    if sys.argv[1:2] == ["dump"] and len(sys.argv) == 3:
        with open(sys.argv[2], "wb") as fh:
            pickle.dump({k: _fields(v) for k, v in fits().items()}, fh)
    elif sys.argv[1:2] == ["compare"] and len(sys.argv) == 4:
        with open(sys.argv[2], "rb") as fa, open(sys.argv[3], "rb") as fb:
            compare(pickle.load(fa), pickle.load(fb))
    else:
        sys.exit(__doc__)
