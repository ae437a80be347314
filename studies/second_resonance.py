"""Which physics sets fig. 3's second resonance: the excess of |P_p| and |P_o| over Table I's
model in 80-100 Hz on the linearised twin, and the twin's two lowest modes, per hose length,
as one parameter at a time moves from the paper bench's value.

The paper sees the second resonance in P_o (load cell) and "hardly" in P_p (pressure). The
candidates: the hose's oscillatory-flow friction, which grows with frequency (laminar flow at
high Womersley number: as the square root of the frequency, so 95 Hz has sqrt(95 / 32) times
the friction fitted at the first resonance), the load cell's damping, and the inertia of the
link on the load cell's spring. The linearised twin (``rdht.twin.linear``) answers in
milliseconds, without noise; the full run's numbers are in ``rdht reproduce``'s metrics.json.

A lighter link moves the mode above the paper's 0-100 Hz chirp; a more damped link mode (the
load cell's bolted joints) or a viscoelastic hose wall lowers the excess. The paper bench's
wall is a standard linear solid (an exact relaxation, resolved on pairs of line nodes, which
needs no substeps beyond the line's own); the study sets it against the wall without loss (the
twin before it) and a Kelvin-Voigt wall (its explicit update needs many substeps), each with
the friction factor refitted for Table I's damping. The second part asks
what each does to the robust certificate (``rdht.control.robust``) on the twin: the model error |dM| of
the SOPDT fit per band on the linearised twin (above 100 Hz the line's higher modes make it far
larger than 1), the error the certificate assumes beyond its FRF (the largest bound over the
FRF's top 10 %, at least 1), and the largest target it certifies from the twin's own chirp
ending at 100 Hz and at 200 Hz, against the twin's onset (the w_t sweep of
``rdht.paper.beyond``), and the substeps per sample the integration then needs (its run time).

Not a test: ``python studies/second_resonance.py`` prints one row per case, and writes the wall
without loss as ``studies/elastic_wall_twin.json`` (for ``rdht reproduce --twin``).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import replace

import numpy as np
from backdrive_friction import input_friction_for_open_bound  # this folder's study
from scipy.optimize import minimize_scalar

from rdht import _files
from rdht.control import robust
from rdht.ident.fit import fit_sopdt
from rdht.ident.frf import FrequencyResponse
from rdht.model.constants import SAMPLE_PERIOD_S, TABLE_I
from rdht.paper import beyond
from rdht.twin import Bench, paper_bench, physics
from rdht.twin.calibrate import identify_twin, table1_errors
from rdht.twin.linear import linear_model
from rdht.twin.params import RANGES

BAND_HZ = np.linspace(80.0, 100.0, 41)


def _with(params, name: str, value: float):
    group, field = name.split(".")
    return replace(params, **{group: replace(getattr(params, group), **{field: value})})


def _row(changes: dict) -> str:
    parts = []
    for cm in sorted(TABLE_I):
        p = paper_bench(cm / 100.0)
        for name, value in changes.items():
            p = _with(p, name, value)
        lin = linear_model(p)
        w, z, _ = TABLE_I[cm]
        s = 1j * BAND_HZ / w
        model = np.abs(1.0 / (s**2 + 2.0 * z * s + 1.0))
        excess = {ch: float(np.max(np.abs(lin.frequency_response(BAND_HZ, ch)) - model)) for ch in ("T_p", "T_o")}
        f, zeta = lin.modes()
        parts.append(
            f"{cm} cm: P_p {excess['T_p']:+.2f} P_o {excess['T_o']:+.2f}, modes {f[0]:.0f} Hz ({zeta[0]:.3f}) "
            f"{f[1]:.0f} Hz ({zeta[1]:.3f})"
        )
    label = ", ".join(f"{k.split('.')[1]} = {v:g}" for k, v in changes.items()) or "paper bench"
    return f"{label}\n    " + "\n    ".join(parts)


def _model_error_row(params) -> str:
    """|dM| of the SOPDT fit (1-80 Hz, sampled) per band on the linearised twin."""
    lin = linear_model(params)
    f = np.linspace(1.0, 499.0, 2000)
    h = lin.frequency_response(f)
    frf = FrequencyResponse(f, h, np.ones_like(f), np.ones(f.size, dtype=int), sample_period_s=SAMPLE_PERIOD_S)
    dm = np.abs(h / fit_sopdt(frf, (1.0, 80.0), model="sampled").model_response(f) - 1.0)
    parts = []
    for lo, hi in ((1, 80), (80, 100), (100, 150), (150, 250), (250, 499)):
        m = (f >= lo) & (f < hi)
        parts.append(f"{lo}-{hi} Hz {np.max(dm[m]):.1f}")
    return "|dM| max: " + ", ".join(parts)


def _identified(params, f1_hz: float):
    """The twin's 10 s chirp 0-f1_hz identified (seed 3, as the tests' twin check)."""
    return beyond.identify_twin(Bench(params, seed=3), chirp_s=10.0, f1_hz=f1_hz)


def _certificate_row(idn, f1_hz: float) -> str:
    """The certificate of ``idn``, the identified chirp 0-f1_hz (:func:`_identified`)."""
    beyond_err = robust.default_beyond_band_error(idn.certificate.error)
    top = {st: idn.certificate.design(st).max_target.max_target_freq_hz for st in beyond.STRUCTURES}
    tops = ", ".join(f"{st} {v:.1f} Hz" for st, v in top.items())
    return f"chirp 0-{f1_hz:g} Hz: error assumed beyond it {beyond_err:.2f}; certified max w_t {tops}"


def _onsets(params, plant) -> str:
    """The twin's onset per structure (the w_t sweep of ``rdht.paper.beyond``, 10-130 Hz) for the
    design ``plant`` (the 0-100 Hz chirp's fit, :func:`_identified`)."""
    freqs = np.arange(10.0, 130.1, 2.5)
    parts = []
    for st in beyond.STRUCTURES:
        onset = beyond.twin_sweep(Bench(params, seed=4), plant, st, freqs).onset_hz
        parts.append(f"{st} {onset:g} Hz" if math.isfinite(onset) else f"{st} none up to {freqs[-1]:g} Hz")
    return "twin onset: " + ", ".join(parts)


def damping_for_ratio(params, zeta: float) -> float:
    """The load cell's damping (N s/m) that gives the link's own mode the damping ratio ``zeta``."""
    o = params.output
    return 2.0 * zeta * math.sqrt(o.load_cell_stiffness_n_m * o.link_inertia_kg_m2) / o.lever_m


WALL_LOSS_S = 7e-4  # the hose wall's Kelvin-Voigt loss the study tries (params.py: its range)
# the wall without loss (the twin's default before its standard-linear-solid wall): the file
# `rdht reproduce --twin` reads, written by this study with its hose friction factor refitted
# for Table I and its input friction for fig. 8
ELASTIC_WALL_FILE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "elastic_wall_twin.json")


def friction_factor_for_wall_loss(loss_s: float = WALL_LOSS_S, relaxation_s: float = 0.0, params=None) -> float:
    """The hose friction factor that keeps Table I's damping once the hose wall has the loss
    ``loss_s`` (and the relaxation time ``relaxation_s``: a standard linear solid): the
    least-squares fit of the three rows' zeta errors (the twin's clamped 10 s chirps
    identified by the paper's criterion, ``rdht.twin.calibrate``) over the friction factor
    alone, inside its physical range (``RANGES``), the other parameters kept (``params``'s,
    default the paper bench's)."""
    base = params or paper_bench()

    def cost(ff):
        t = replace(
            base.transmission, hose_wall_loss_s=loss_s, hose_wall_relaxation_s=relaxation_s, hose_friction_factor=ff
        )
        errs = table1_errors(identify_twin(replace(base, transmission=t), duration_s=10.0))
        return sum(e["zeta_rel_err"] ** 2 for e in errs.values())

    lo, hi, _ = RANGES["transmission.hose_friction_factor"]
    return float(minimize_scalar(cost, bounds=(lo, hi), method="bounded").x)


def frictions_for_wall(loss_s: float, relaxation_s: float) -> dict:
    """The hose friction factor (Table I's damping, :func:`friction_factor_for_wall_loss`) and
    the input side's Coulomb friction (fig. 8's open-loop bound,
    ``backdrive_friction.input_friction_for_open_bound``) for a hose wall of ``loss_s`` /
    ``relaxation_s``, fitted in turn until neither moves (each changes what the other fits:
    the Dahl friction damps the clamped chirp a little, the hose's flow resistance adds to the
    open loop's drag). Returns the transmission fields (the wall's and the two fitted)."""
    t = paper_bench().transmission
    out = {"hose_wall_loss_s": loss_s, "hose_wall_relaxation_s": relaxation_s}
    out |= {"hose_friction_factor": t.hose_friction_factor, "input_coulomb_friction_nm": t.input_coulomb_friction_nm}
    for _ in range(6):
        p = paper_bench()
        p = replace(p, transmission=replace(p.transmission, **out))
        ff = round(friction_factor_for_wall_loss(loss_s, relaxation_s, p), 4)
        p = replace(p, transmission=replace(p.transmission, hose_friction_factor=ff))
        fc = round(input_friction_for_open_bound(p)[0], 3)
        done = abs(ff / out["hose_friction_factor"] - 1.0) < 1e-3 and abs(fc - out["input_coulomb_friction_nm"]) < 1e-3
        out |= {"hose_friction_factor": ff, "input_coulomb_friction_nm": fc}
        print(f"    friction factor {ff:.6g}, input friction {fc:.3f} Nm", flush=True)
        if done:
            return out
    raise RuntimeError(f"the frictions for the wall {loss_s:g} s / {relaxation_s:g} s did not settle: {out}")


def certificate_cases(elastic_case: dict, wall_case: dict) -> list[tuple[str, dict]]:
    """The parameter changes whose certificate the study checks: the paper bench (its
    standard-linear-solid wall), the wall without loss (``elastic_case``) and a Kelvin-Voigt
    one (``wall_case``), the lighter link and the load cell's damping at 4 % and 5 % of
    critical."""
    base = paper_bench(1.5)
    return [
        ("paper bench", {}),
        ("hose wall without loss", elastic_case),
        ("Kelvin-Voigt hose wall", wall_case),
        ("lighter link", {"output.link_inertia_kg_m2": 0.012}),
        *(
            (f"load cell damping at zeta {z:g}", {"output.load_cell_damping_n_s_m": damping_for_ratio(base, z)})
            for z in (0.04, 0.05)
        ),
    ]


def certificate_rows(cases) -> list[str]:
    """Per case (150 cm): the link mode's damping ratio and the substeps the integration needs,
    the model error per band, the certificate from chirps to 100 and 200 Hz, and the twin's
    onset per structure. A certificate above the onset is unsafe."""
    rows = []
    for label, changes in cases:
        p = paper_bench(1.5)
        for name, value in changes.items():
            p = _with(p, name, value)
        n_sub = int(physics.pack(p, math.inf, 0.0, 0.0)[physics.P.n_sub])
        what = ", ".join(f"{k.split('.')[1]} = {v:.4g}" for k, v in changes.items()) or "as is"
        rows.append(
            f"{label}: {what} (150 cm; link mode zeta {p.output.link_mode_damping_ratio:.3f}; {n_sub} substeps per sample)"
        )
        idn = _identified(p, 100.0)  # the certificate's chirp and the onsets' design model
        rows += ["    " + _model_error_row(p), "    " + _certificate_row(idn, 100.0)]
        rows += ["    " + _certificate_row(_identified(p, 200.0), 200.0), "    " + _onsets(p, idn.fit.plant)]
    return rows


def main() -> None:
    """Print the excess and the modes for the paper bench and each one-parameter change, then
    the certificate's view of each change; write the wall without loss as a twin file."""
    base = paper_bench()
    t = base.transmission
    print(f"the paper bench's wall (loss {t.hose_wall_loss_s:g} s, relaxation {t.hose_wall_relaxation_s:g} s):")
    frictions_for_wall(t.hose_wall_loss_s, t.hose_wall_relaxation_s)  # prints each step
    print(
        f"    params.py: friction factor {t.hose_friction_factor:g}, input friction {t.input_coulomb_friction_nm:g} Nm"
    )
    ff = t.hose_friction_factor
    print("the wall without loss:")
    elastic = frictions_for_wall(0.0, 0.0)
    elastic_case = {f"transmission.{k}": v for k, v in elastic.items()}
    wall_case = {"transmission.hose_wall_loss_s": WALL_LOSS_S, "transmission.hose_wall_relaxation_s": 0.0}
    wall_case["transmission.hose_friction_factor"] = friction_factor_for_wall_loss(WALL_LOSS_S)
    _files.write_text(
        ELASTIC_WALL_FILE, json.dumps({"format": "rdht-twin", "version": 1, "transmission": elastic}) + "\n"
    )
    print(f"wrote {ELASTIC_WALL_FILE}: {elastic}")
    cases = [
        {},
        {"transmission.hose_friction_factor": ff * math.sqrt(95.0 / 32.0)},
        *({"output.load_cell_damping_n_s_m": damping_for_ratio(base, z)} for z in (0.04, 0.05, 0.07)),
        {"output.load_cell_damping_n_s_m": 10.0},
        elastic_case,
        wall_case,
        {"output.link_inertia_kg_m2": 0.010},
        {"output.link_inertia_kg_m2": 0.012},
        {"output.link_inertia_kg_m2": 0.013},
        {"output.link_inertia_kg_m2": 0.015},
        {"output.link_inertia_kg_m2": 0.015, "transmission.hose_friction_factor": ff * math.sqrt(95.0 / 32.0)},
    ]
    for c in cases:
        print(_row(c))
    print("\n".join(certificate_rows(certificate_cases(elastic_case, wall_case))))


if __name__ == "__main__":
    main()
