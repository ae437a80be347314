"""The data behind each figure of ``rdht reproduce``, as CSV files beside it: the FRFs of
fig. 3 per hose length and Table I, the responses of figs. 5-7, the backdrive loops of fig. 8
and the sine runs of fig. 9. Every file goes through :func:`rdht.ident.excitation.write_columns`
(atomic, with its units sidecar)."""

from __future__ import annotations

import os

import numpy as np

from rdht.ident.excitation import write_columns
from rdht.paper.results import Results


def write_all(res: Results, out_dir: str) -> None:
    """Write every figure's CSV of the run ``res`` into ``out_dir``."""
    for cm, r in res.table1.items():
        _family(out_dir, cm, r)
    _table1(out_dir, res.table1)
    _fig5(out_dir, res.fig5)
    _fig6(out_dir, res.fig6)
    _fig7(out_dir, res.fig7)
    _fig8(out_dir, res.fig8)
    _fig9(out_dir, res.fig9)


def _frf_cols(prefix, frf, cols):
    """Magnitude and unwrapped phase columns of a FrequencyResponse or a complex array."""
    h = frf.response if hasattr(frf, "response") else np.asarray(frf)
    cols[f"{prefix}_abs"] = np.abs(h)
    cols[f"{prefix}_deg"] = np.degrees(np.unwrap(np.angle(h)))


def _common(frfs):
    """The FRFs on the shortest grid among them (the others are left out of a shared file)."""
    n = min(f.freq_hz.size for f in frfs)
    return [f for f in frfs if f.freq_hz.size == n]


def _table1(out, table1):
    """Table I as fitted: one row per hose length."""
    rows = [
        {
            "hose_cm": cm,
            "freq_hz": r.fit_paper.plant.freq_hz,
            "zeta": r.fit_paper.plant.zeta,
            "delay_ms": r.fit_paper.plant.delay_s * 1e3,
            "freq_hz_std": r.fit_paper.freq_hz_std,
            "zeta_std": r.fit_paper.zeta_std,
            "delay_ms_std": r.fit_paper.delay_s_std * 1e3,
        }
        for cm, r in table1.items()
    ]
    if rows:
        write_columns(os.path.join(out, "table1.csv"), {k: np.array([float(r[k]) for r in rows]) for k in rows[0]})


def _family(out, cm, r):
    frfs = _common(r.frf_p + r.frf_o)
    cols = {"freq_hz": frfs[0].freq_hz}
    for (b, a), fp, fo in zip(r.family, r.frf_p, r.frf_o, strict=True):
        if fp.freq_hz.size == cols["freq_hz"].size and fo.freq_hz.size == cols["freq_hz"].size:
            _frf_cols(f"Pp_bias{b:g}_amp{a:g}", fp, cols)
            _frf_cols(f"Po_bias{b:g}_amp{a:g}", fo, cols)
    _frf_cols("model", r.fit_paper.model_response(cols["freq_hz"]), cols)
    write_columns(os.path.join(out, f"fig3_{cm}cm.csv"), cols)


def _fig5(out, f5):
    cases = f5.cases
    frfs = _common([c.frf for c in cases.values()])
    cols = {"freq_hz": frfs[0].freq_hz}
    for k, c in cases.items():
        if c.frf.freq_hz.size == cols["freq_hz"].size:
            _frf_cols(k, c.frf, cols)
    _frf_cols("target", f5.target.frequency_response(cols["freq_hz"]), cols)
    write_columns(os.path.join(out, "fig5_frf.csv"), cols)
    t = cases["smith"].step_t_s
    cols = {"t": t}
    cols.update({k: c.step for k, c in cases.items()})
    cols["target"] = f5.target.step_response(t)
    write_columns(os.path.join(out, "fig5_step.csv"), cols)


def _fig6(out, f6):
    for kind, d in (("freq", f6.freq), ("zeta", f6.zeta)):
        t = next(iter(d.values())).step_t_s
        cols = {"t": t}
        for v, c in d.items():
            cols[f"step_{v:g}"] = c.step
            cols[f"target_{v:g}"] = c.target.step_response(t)
        write_columns(os.path.join(out, f"fig6_{kind}_step.csv"), cols)
        frfs = _common([c.frf for c in d.values()])
        cols = {"freq_hz": frfs[0].freq_hz}
        for v, c in d.items():
            if c.frf.freq_hz.size == cols["freq_hz"].size:
                _frf_cols(f"closed_{v:g}", c.frf, cols)
                _frf_cols(f"target_{v:g}", c.target.frequency_response(cols["freq_hz"]), cols)
        write_columns(os.path.join(out, f"fig6_{kind}_frf.csv"), cols)


def _fig7(out, f7):
    frfs = _common([getattr(p, k) for p in f7.postures.values() for k in ("frf_p", "frf_o")])
    cols = {"freq_hz": frfs[0].freq_hz}
    for k, p in f7.postures.items():
        for name in ("frf_p", "frf_o"):
            if getattr(p, name).freq_hz.size == cols["freq_hz"].size:
                _frf_cols(f"posture{k}_{name[-1]}", getattr(p, name), cols)
    write_columns(os.path.join(out, "fig7.csv"), cols)


def _fig8(out, f8):
    for (tsp, f), r in f8.items():
        o, c = r["open"], r["closed"]
        n = min(o.angle_deg.size, c.angle_deg.size)
        write_columns(
            os.path.join(out, f"fig8_Tsp{tsp:g}_f{f:g}.csv"),
            {
                "open_angle_deg": o.angle_deg[:n],
                "open_error_nm": o.error_nm[:n],
                "closed_angle_deg": c.angle_deg[:n],
                "closed_error_nm": c.error_nm[:n],
            },
        )


def _fig9(out, f9):
    for (a, f), c in f9.items():
        write_columns(
            os.path.join(out, f"fig9_A{a:g}_f{f:g}.csv"),
            {"t": c.t_s, "desired": c.desired, "open_T_o": c.open.t_o, "closed_T_o": c.closed.t_o},
        )
