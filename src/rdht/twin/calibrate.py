"""Calibration of the twin against Table I, and the check that it holds.

``identify_twin`` runs the clamped open-loop chirp of the paper on the twin for each hose
length and fits model (2) with the project's one fitting code (:func:`rdht.ident.fit.fit_sopdt`),
in the paper's convention (continuous model over 1-80 Hz). ``python -m rdht.twin.calibrate``
re-fits the few [calibrated] parameters of :mod:`rdht.twin.params` so that the three fits
give Table I and the motor-to-output static stiffness is the bench's measured 230 Nm/rad (one
parameter set for all three lengths), and prints them; they are then written into params.py by
hand, once.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.optimize import least_squares

from rdht.ident.fit import FitResult, fit_sopdt
from rdht.ident.frf import estimate_frf
from rdht.model.constants import MEASURED_STIFFNESS_NM_PER_RAD, TABLE_I

from .bench import Bench
from .params import TwinParams, paper_bench

CALIBRATED = (
    "output_side_stiffness_n_m",
    "input_side_stiffness_n_m",
    "effective_bulk_modulus_pa",
    "output_side_loss_s",
    "hose_friction_factor",
    "delay_constant_s",
    "delay_per_metre_s_m",
)
# the static stiffness is measured at the main hose length (paper sec. II-A does not say which
# hose the bench had for that test; 150 cm is the paper's main case) [assumed]
STIFFNESS_HOSE_M = 1.5


def identify_twin(
    params: TwinParams | None = None,
    hose_lengths_m=(1.0, 1.5, 2.0),
    noise: bool = False,
    seed: int = 0,
    duration_s: float = 20.0,
    amplitude: float = 0.5,
    bias: float = 0.0,
    model: str = "continuous",
    output: str = "T_p",
) -> dict[float, FitResult]:
    """Clamped chirp 0-100 Hz on the twin and the fit of (2), per hose length (m)."""
    base = params or paper_bench()
    out = {}
    for L in hose_lengths_m:
        bench = Bench(base.with_hose(L), seed=seed, noise=noise)
        log = bench.chirp(0.0, 100.0, duration_s, amplitude, bias)
        frf = estimate_frf(log["T_d"], log[output], 1.0 / bench.dt, warn=False)
        out[L] = fit_sopdt(frf, (1.0, 80.0), model=model)
    return out


def table1_errors(fits: dict[float, FitResult]) -> dict[int, dict]:
    """Relative errors in w and zeta, absolute error in tau (ms), per Table I row."""
    rows = {}
    for cm, (f, z, d_ms) in TABLE_I.items():
        r = fits[cm / 100.0].plant
        rows[cm] = {
            "freq_hz": r.freq_hz,
            "zeta": r.zeta,
            "delay_ms": r.delay_s * 1e3,
            "freq_rel_err": r.freq_hz / f - 1.0,
            "zeta_rel_err": r.zeta / z - 1.0,
            "delay_err_ms": r.delay_s * 1e3 - d_ms,
        }
    return rows


# parameters tied to a calibrated one: the input and output ends use the same cylinders,
# diaphragms and belts (paper sec. II-A), so the same material loss time
TIED = {"input_side_loss_s": "output_side_loss_s"}


def _with(params: TwinParams, values) -> TwinParams:
    d = dict(zip(CALIBRATED, values, strict=False))
    d.update({k: d[v] for k, v in TIED.items()})
    return replace(params, transmission=replace(params.transmission, **d))


def calibrate(params: TwinParams | None = None, duration_s: float = 10.0, verbose: bool = True) -> TwinParams:
    """Fit the line and end parameters (:data:`CALIBRATED`) so that the twin's clamped chirps identified
    by the paper's criterion give Table I, bounded by physical ranges; ``duration_s`` per chirp."""
    base = params or paper_bench()
    x0 = np.array([getattr(base.transmission, n) for n in CALIBRATED])
    scale = np.abs(x0)

    def residual(z):
        """Table I's relative errors in w and zeta and the delay errors, scaled, for the scaled parameters ``z``."""
        p = _with(base, z * scale)
        errs = table1_errors(identify_twin(p, duration_s=duration_s))
        r = []
        for e in errs.values():
            r += [e["freq_rel_err"] / 0.03, e["zeta_rel_err"] / 0.15, e["delay_err_ms"] / 0.3]
        k = p.with_hose(STIFFNESS_HOSE_M).transmission.static_stiffness_nm_per_rad
        r.append((k / MEASURED_STIFFNESS_NM_PER_RAD - 1.0) / 0.03)
        if verbose:
            print(" ".join(f"{v:+.3f}" for v in r), flush=True)
        return np.array(r)

    lower = np.array([1e5, 1e5, 3e7, 0.0, 0.0, 0.0, 0.0]) / scale
    upper = np.array([5e6, 2e7, 2.2e9, 5e-3, 60.0, 5e-3, 3e-3]) / scale
    sol = least_squares(residual, np.ones_like(x0), bounds=(lower, upper), diff_step=1e-2, max_nfev=40)
    return _with(base, sol.x * scale)


if __name__ == "__main__":  # pragma: no cover
    p = calibrate()
    for n in CALIBRATED:
        print(f"{n} = {getattr(p.transmission, n):.6g}")
    for cm, e in table1_errors(identify_twin(p)).items():
        print(cm, {k: round(v, 4) for k, v in e.items()})
