"""metrics.json of ``rdht reproduce``: every number the run measured, under stable keys, with
the comparisons' verdicts and the "Beyond the paper" sections' own numbers."""

from __future__ import annotations

import json
import math
import os
import platform
from dataclasses import asdict

import numpy as np

from rdht.model import constants as C
from rdht.paper import experiments as X
from rdht.paper.results import Results
from rdht.twin import twinfile

#: the Table I fit's numbers, in this order, from :meth:`rdht.ident.fit.FitResult.as_dict`
_FIT_KEYS = ("freq_hz", "zeta", "delay_ms")
_FIT_STD_KEYS = ("freq_hz_std", "zeta_std", "delay_ms_std", "residual_std")


def paper_metrics(res: Results, verdicts, extra) -> dict:
    """The metrics of one run.

    Parameters
    ----------
    res : Results
        What the paper's experiments measured.
    verdicts : sequence of rdht.paper.comparisons.Verdict
        The comparisons with the paper, evaluated on ``res``.
    extra : sequence of rdht.paper.section.Section
        The "Beyond the paper" sections; each one's ``metrics`` go under ``"beyond"``.

    Returns
    -------
    dict
        The content of metrics.json without the run's timing (the caller adds it).
    """
    dp = res.design_plant
    return {
        "table1": [_table1_row(cm, r) for cm, r in res.table1.items()],
        "gains": list(res.gains),
        "design_model_150": {"freq_hz": dp.freq_hz, "zeta": dp.zeta, "delay_ms_sampled": dp.delay_s * 1e3},
        "static": {
            "accuracy_percent_of_20_nm": 100 * res.static.accuracy_fraction_of_max,
            "stiffness_nm_per_rad": res.static.stiffness_nm_per_rad,
        },
        "delay_budget_150_ms": {k: 1e3 * v for k, v in asdict(res.delay_budget).items() if k != "hose_length_m"},
        "fig5": {
            "cases": {k: _case_dict(c) for k, c in res.fig5.cases.items()},
            "dead_time_closed_minus_open_ms": 1e3
            * (res.fig5.cases["smith"].metrics.dead_time_s - res.fig5.cases["open"].metrics.dead_time_s),
        },
        "settling": _settling(res.settling),
        "fig6": _fig6(res.fig6),
        "fig7": {
            str(k): {"P_o_low_freq_abs": p.p_o_low_freq_abs, "max_abs_dev_from_clamped": p.max_abs_dev_from_clamped}
            for k, p in res.fig7.postures.items()
        },
        "fig8": {
            f"Tsp={k[0]:g},f={k[1]:g}": {
                "open_bound_nm": r["open"].bound_nm,
                "closed_bound_nm": r["closed"].bound_nm,
                "ratio": r["open"].bound_nm / r["closed"].bound_nm,
            }
            for k, r in res.fig8.items()
        },
        "fig9": {
            f"A={k[0]:g},f={k[1]:g}": {
                "open_amplitude_ratio": c.open.amplitude_ratio,
                "closed_amplitude_ratio": c.closed.amplitude_ratio,
                "closed_phase_deg": c.closed.phase_deg,
            }
            for k, c in res.fig9.items()
        },
        "config": _config(res.config),
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count()},
        "comparisons": [v.as_dict() for v in verdicts],
        "beyond": {s.key: s.metrics for s in extra},
    }


def write(path: str, metrics: dict) -> None:
    """Write ``metrics`` as indented JSON, non-finite numbers as null."""
    with open(path, "w") as fh:
        json.dump(jsonable(metrics), fh, indent=2)


def jsonable(o):
    """``o`` with numpy scalars as Python numbers, non-finite floats as None, keys as strings."""
    if isinstance(o, dict):
        return {str(k): jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [jsonable(v) for v in o]
    if isinstance(o, (np.floating, float)):
        return None if not math.isfinite(float(o)) else float(o)
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    return o


def _case_dict(c: X.ClosedLoopCase) -> dict:
    return dict(asdict(c.metrics), stable=c.stable)


def _table1_row(cm: int, r: X.OpenLoopFamily) -> dict:
    """One hose length: the paper-convention fit, the design model, the paper's numbers, each
    record's own fit, the linearity and the second resonance."""
    fp, fd = r.fit_paper, r.fit_design
    fit = fp.as_dict()
    f_ref, z_ref, d_ref = C.TABLE_I[cm]
    return {
        "hose_cm": cm,
        **_pick(fit, _FIT_KEYS),
        "delay_convention": "continuous",
        **_pick(fit, _FIT_STD_KEYS),
        "design_model": {
            "freq_hz": fd.plant.freq_hz,
            "zeta": fd.plant.zeta,
            "delay_ms_sampled": fd.plant.delay_s * 1e3,
        },
        "paper": {"freq_hz": f_ref, "zeta": z_ref, "delay_ms": d_ref},
        "each_record": [
            {"bias": b, "amplitude": a, **_pick(e.as_dict(), _FIT_KEYS)}
            for (b, a), e in zip(r.family, r.fits_each, strict=True)
        ],
        "linearity": [asdict(b) for b in r.linearity],
        "family_spread_abs_to_60_hz": r.spread_abs_to_60_hz,
        "second_resonance": {"P_o": asdict(r.second_peak_o), "P_p": asdict(r.second_peak_p)},
    }


def _pick(d: dict, keys) -> dict:
    return {k: d[k] for k in keys}


def _settling(st: X.SettlingStudy) -> dict:
    return {
        "band": st.band,
        "record_s": st.record_s,
        "open_s": list(st.open_s),
        "closed_s": list(st.closed_s),
        "reduction_percent": list(st.reduction_percent),
        "open_2_percent_band_s": list(st.open_2pct_s),
        "closed_2_percent_band_s": list(st.closed_2pct_s),
        "reduction_percent_median": float(np.median(st.reduction_percent)),
        "reduction_percent_range": [float(np.min(st.reduction_percent)), float(np.max(st.reduction_percent))],
        "noise_free_open_s": {f"{b:g}": v for b, v in st.noise_free_open_s.items()},
        "noise_free_closed_s": {f"{b:g}": v for b, v in st.noise_free_closed_s.items()},
        "noise_rms_nm": st.noise_rms_nm,
    }


def _fig6(f6: X.TargetSweeps) -> dict:
    vib = {
        f"{k:g}": {
            f"{ch}_{n}": getattr(m, n)
            for ch, m in (("T_o", v.output), ("T_d", v.command))
            for n in ("rms", "peak_hz", "peak_amplitude")
        }
        for k, v in f6.vibration.items()
    }
    return {
        "freq": {f"{v:g}": _case_dict(c) for v, c in f6.freq.items()},
        "zeta": {f"{v:g}": _case_dict(c) for v, c in f6.zeta.items()},
        "vibration": {"band_hz": list(X.VIBRATION_BAND_HZ), "by_target_hz": vib},
    }


def _config(cfg: X.Config) -> dict:
    return {
        "quick": cfg.quick,
        "seed": cfg.seed,
        "chirp_s": cfg.chirp_s,
        "step_repeats": cfg.step_repeats,
        "settling_seeds": cfg.settling_seeds,
        "family": [list(x) for x in cfg.family],
        # the bench's parameters as a twin file (hose length: the main 150 cm)
        "twin": twinfile.to_dict(cfg.params),
        "twin_is_paper_bench": cfg.twin is None,
    }
