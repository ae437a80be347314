"""The library function behind ``rdht identify``: FRF and SOPDT fit of one log or FRF file.

A log whose input repeats (N periods of one chirp) is cut on its period: the FRF averages the
periods (boxcar window, no leakage, a coherence from the periods) and, with three or more,
drops the first, which holds the plant's start-up transient. The result says whether it can be
trusted (``fit_quality`` with its reasons) and in which delay convention its delays are.
"""

from __future__ import annotations

import hashlib
import math
import os
from dataclasses import dataclass

import numpy as np

from rdht._validate import InputError
from rdht.ident import io as logs
from rdht.ident.fit import COHERENT_MIN, FitResult, fit_sopdt
from rdht.ident.frf import FrequencyResponse, detect_period, estimate_frf, log_grid


@dataclass(frozen=True)
class IdentifyResult:
    """What :func:`identify_log` found.

    Attributes
    ----------
    fit : FitResult
        The fit in the requested convention (``fit.model``: "sampled" for logs by default).
    fit_continuous : FitResult or None
        The same data in the paper's continuous convention (its delay includes the hold's
        half sample), when ``fit`` is sampled; None otherwise.
    frf : FrequencyResponse
        The FRF that was fitted.
    coherence_frf : FrequencyResponse or None
        The log's FRF averaged on a log-spaced grid, with coherence (for plots and the
        low-coherence bands); None for an FRF file.
    log : Log or None
    period_samples : int or None
        Period of a repeated excitation, samples (None: not periodic, or a segment length
        was given).
    periods_used : int
        Periods averaged into ``frf`` (0 when not cut on a period).
    low_coherence_bands_hz : tuple of (float, float)
    fit_quality : {"good", "poor"}
    reasons : tuple of str
        Why the fit is poor (the fit's own reasons and the data's); empty when good.
    source : dict
        path, input, output, sha256 of the file, and how it was read: time_column (None when
        the rate was given), fs_hz (the rate given, or None), fill_gaps.
    """

    fit: FitResult
    fit_continuous: FitResult | None
    frf: FrequencyResponse
    coherence_frf: FrequencyResponse | None
    log: object | None
    period_samples: int | None
    periods_used: int
    low_coherence_bands_hz: tuple
    fit_quality: str
    reasons: tuple
    source: dict

    @property
    def convention(self) -> str:
        """The delay convention of ``fit`` ("sampled" or "continuous")."""
        return self.fit.model

    def as_dict(self) -> dict:
        """JSON-ready (non-finite numbers as None), delays named by convention."""
        out = self.fit.as_dict()
        out["fit_quality"] = self.fit_quality
        out["reasons"] = list(self.reasons)
        if self.fit_continuous is not None:
            c = self.fit_continuous
            out["continuous_model"] = _finite_or_none(
                {
                    "freq_hz": c.plant.freq_hz,
                    "zeta": c.plant.zeta,
                    "delay_ms": c.plant.delay_s * 1e3,  # alias of delay_ms_continuous: for one release
                    "delay_ms_continuous": c.plant.delay_s * 1e3,
                    "convention": "continuous",
                    "freq_hz_std": c.freq_hz_std,
                    "zeta_std": c.zeta_std,
                    "delay_ms_std": c.delay_s_std * 1e3,
                    "residual_std": c.residual_std,
                }
            )
        if self.fit.model == "sampled" and self.fit.sample_period_s:
            # the continuous-convention delay of the same sampled model: + half a sample
            out["delay_ms_continuous"] = (self.fit.plant.delay_s + 0.5 * self.fit.sample_period_s) * 1e3
        out["sample_period_s"] = self.fit.sample_period_s
        out["period_s"] = (
            self.period_samples * self.fit.sample_period_s if self.period_samples and self.fit.sample_period_s else None
        )
        out["periods_used"] = self.periods_used
        out["low_coherence_bands_hz"] = [list(b) for b in self.low_coherence_bands_hz]
        out["source"] = dict(self.source)
        return out

    def fit_dict(self) -> dict:
        """The ``fit`` block of plant.json."""
        return {
            "band_hz": list(self.fit.band_hz),
            "residual_std": _none_if_nan(self.fit.residual_std),
            "fit_quality": self.fit_quality,
            "reasons": list(self.reasons),
            "n_points": self.fit.n_points,
        }


def _none_if_nan(x):
    return None if isinstance(x, float) and not math.isfinite(x) else x


def _finite_or_none(d: dict) -> dict:
    return {k: _none_if_nan(v) for k, v in d.items()}


def file_sha256(path: str) -> str:
    """The SHA-256 of a file's bytes, hex (what a plant file records of its source log)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def identify_log(
    path: str | os.PathLike,
    input_col: str = "T_d",
    output_col: str = "T_p",
    band_hz=(1.0, 80.0),
    *,
    time_column="t",
    fs_hz=None,
    model=None,
    free_gain=False,
    segment_s=None,
    fill_gaps=False,
) -> IdentifyResult:
    """FRF + fit of model (2) from a log file (or an FRF file: columns freq_hz, re, im).

    Parameters
    ----------
    path : str
        .csv, .mat or .npz log (or an FRF CSV).
    input_col, output_col : str
        Input and output columns (they must differ).
    band_hz : (float, float)
        Fit band, Hz.
    time_column : str
        Time column, s (ignored when ``fs_hz`` is given).
    fs_hz : float, optional
        Sample rate, Hz, for a log without a time column.
    model : {"sampled", "continuous"}, optional
        Delay convention of ``fit`` (default: sampled for logs, continuous for FRF files).
    free_gain : bool
        Fit the static gain too.
    fill_gaps : bool
        Interpolate short runs of lost (non-finite) samples (:func:`rdht.ident.io.read_log`);
        ``log.filled`` counts them.
    segment_s : float, optional
        Welch segment length, s; default: the excitation's period when it repeats, else the
        whole record.
    """
    path = os.fspath(path)
    lo, hi = band_hz
    if logs.is_frf_file(path):
        return _identify_frf_file(path, band_hz, model, free_gain)
    if input_col == output_col:
        raise InputError(f"the input and output columns must differ, both are {input_col!r}")
    log = logs.read_log(path, [input_col, output_col], time_column=time_column, fs_hz=fs_hz, fill_gaps=fill_gaps)
    logs.check_excitation(log, input_col, band_hz)
    u, y, fs = log[input_col], log[output_col], log.fs_hz
    period, used, window = None, 0, None
    if segment_s is None:
        period, used, u, y = _whole_periods(u, y, fs, lo, hi)
        if period is not None:
            segment_s = period / fs
            window = "boxcar"
    frf = estimate_frf(u, y, fs, segment_s=segment_s, window=window, overlap=0.0 if period else 0.5, warn=False)
    fit = fit_sopdt(frf, band_hz, model=model or "sampled", free_gain=free_gain)
    cont = None
    if fit.model == "sampled":
        # the same data in the continuous convention: the sampled fit, its delay + half a sample, polished
        p = fit.plant
        start = type(p)(freq_hz=p.freq_hz, zeta=p.zeta, delay_s=p.delay_s + 0.5 / fs, gain=p.gain)
        cont = fit_sopdt(frf, band_hz, model="continuous", free_gain=free_gain, start=start)
    if period is not None:
        coh_frf = frf
    else:
        grid = log_grid(max(lo, 0.2), min(0.45 * fs, 2 * hi), 40)
        coh_frf = estimate_frf(u, y, fs, freq_hz=grid, segment_s=segment_s, warn=False)
    in_band = coh_frf.band(lo, hi)
    reasons = _with_coherence_verdict(fit.reasons, in_band)
    return IdentifyResult(
        fit=fit,
        fit_continuous=cont,
        frf=frf,
        coherence_frf=coh_frf,
        log=log,
        period_samples=period,
        periods_used=used,
        low_coherence_bands_hz=tuple(in_band.low_coherence_bands(0.9)),
        fit_quality="poor" if reasons else "good",
        reasons=reasons,
        source={
            "path": path,
            "input": input_col,
            "output": output_col,
            "sha256": file_sha256(path),
            "time_column": None if fs_hz is not None else time_column,
            "fs_hz": None if fs_hz is None else float(fs_hz),
            "fill_gaps": bool(fill_gaps),
        },
    )


def _identify_frf_file(path: str, band_hz, model, free_gain: bool) -> IdentifyResult:
    """The fit of an FRF file (freq_hz, re, im[, coherence]): no log, no coherence estimate of
    its own; continuous convention unless ``model`` says otherwise."""
    frf = logs.read_frf(path)
    fit = fit_sopdt(frf, band_hz, model=model or "continuous", free_gain=free_gain)
    return IdentifyResult(
        fit=fit,
        fit_continuous=None,
        frf=frf,
        coherence_frf=None,
        log=None,
        period_samples=None,
        periods_used=0,
        low_coherence_bands_hz=(),
        fit_quality=fit.fit_quality,
        reasons=fit.reasons,
        source={
            "path": path,
            "input": "re+im",
            "output": "re+im",
            "sha256": file_sha256(path),
            "time_column": None,
            "fs_hz": None,
            "fill_gaps": False,
        },
    )


def _whole_periods(u, y, fs: float, lo: float, hi: float):
    """(period in samples or None, periods used, u, y): for a repeated excitation, the whole
    periods after the first (its start-up transient, when three or more are recorded)."""
    # a period must resolve the band's low end (1 / lo); a shorter repeat is not cut on
    period = detect_period(u, fs, min_period_s=1.0 / lo if lo > 0 else 8.0 / hi)
    if period is None:
        return None, 0, u, y
    n_per = u.size // period
    skip = 1 if n_per >= 3 else 0  # the first period holds the start-up transient
    used = n_per - skip
    return period, used, u[skip * period : (skip + used) * period], y[skip * period : (skip + used) * period]


def _with_coherence_verdict(reasons, in_band: FrequencyResponse) -> tuple:
    """The fit's reasons, and one more when too little of the band is coherent (below
    COHERENT_MIN of the points with coherence >= 0.9, from at least 8 points)."""
    reasons = list(reasons)
    coh = in_band.coherence[np.isfinite(in_band.coherence)]
    if coh.size >= 8 and not any("coherence" in r for r in reasons):
        frac = float(np.mean(coh >= 0.9))
        if frac < COHERENT_MIN:
            reasons.append(
                f"only {frac:.0%} of the band has coherence >= 0.9 (too little coherent data; at least "
                f"{COHERENT_MIN:.0%} needed)"
            )
    return tuple(reasons)


def plant_file(res: IdentifyResult, frf: FrequencyResponse | None = None, frf_band_hz=None):
    """The plant.json (:class:`rdht.model.plantfile.PlantFile`) of an identification.

    Parameters
    ----------
    res : IdentifyResult
        What :func:`identify_log` found.
    frf : FrequencyResponse, optional
        The measured FRF to store (the one a certificate is computed from); default the FRF
        the fit used, ``res.frf``.
    frf_band_hz : (float, float), optional
        Keep ``frf`` within this band, Hz; default the fit band.

    Returns
    -------
    PlantFile
        Self-contained: model, convention, standard errors, the fit's verdict, how the log was
        read, and the FRF.
    """
    from rdht.model.plantfile import MeasuredFRF, PlantFile

    fit = res.fit
    band = tuple(float(b) for b in (fit.band_hz if frf_band_hz is None else frf_band_hz))
    kept = (res.frf if frf is None else frf).band(*band)
    std = {"freq_hz": fit.freq_hz_std, "zeta": fit.zeta_std, "delay_s": fit.delay_s_std, "gain": fit.gain_std}
    std = {k: (v if math.isfinite(v) else None) for k, v in std.items()}
    return PlantFile(
        plant=fit.plant,
        convention=fit.model,
        sample_period_s=fit.sample_period_s,
        std=std,
        fit=res.fit_dict(),
        source=dict(res.source),
        frf=MeasuredFRF(
            freq_hz=kept.freq_hz,
            response=kept.response,
            coherence=kept.coherence,
            n_averages=kept.n_averages,
            band_hz=band,
            sample_period_s=kept.sample_period_s,
        ),
    )
