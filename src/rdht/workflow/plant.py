"""A log or FRF file identified into the self-contained plant file ``rdht identify --save``
writes, with the measured FRF a robustness certificate is computed from."""

from __future__ import annotations

import os
from dataclasses import dataclass

from rdht._validate import InputError

__all__ = [
    "DEFAULT_FIT_BAND_HZ",
    "DEFAULT_FRF_BAND_HZ",
    "IdentifiedPlant",
    "PoorFitError",
    "certificate_frf",
    "identification_text",
    "identify_plant",
]

#: fit band of model (2), Hz: the paper's band of reliable sensing
DEFAULT_FIT_BAND_HZ = (1.0, 80.0)
#: band where a chirp's FRF is trusted as a measurement for the certificate, Hz
DEFAULT_FRF_BAND_HZ = (1.0, 100.0)


class PoorFitError(InputError):
    """The fit cannot be trusted (``reasons``, one sentence each).

    Attributes
    ----------
    path : str
        The log or FRF file.
    reasons : tuple of str
    static_gain : bool
        One of the reasons is a static gain other than the model's fixed 1 (fitting the gain
        too is the remedy).
    """

    def __init__(self, path: str, reasons) -> None:
        from rdht.ident.fit import STATIC_GAIN_REASON

        self.path = os.fspath(path)
        self.reasons = tuple(reasons)
        self.static_gain = any(STATIC_GAIN_REASON in r for r in self.reasons)
        super().__init__(f"{self.path}: the fit cannot be trusted: {'; '.join(self.reasons)}")


@dataclass(frozen=True)
class IdentifiedPlant:
    """What :func:`identify_plant` found.

    Attributes
    ----------
    result : rdht.ident.identify.IdentifyResult
        The identification (fit, both conventions, FRFs, verdict, source).
    plant_file : rdht.model.plantfile.PlantFile
        The self-contained plant file, carrying :attr:`frf`.
    frf : rdht.ident.frf.FrequencyResponse
        The measured FRF a certificate is computed from (:func:`certificate_frf`).
    """

    result: object
    plant_file: object
    frf: object


def certificate_frf(result, frf_band_hz=DEFAULT_FRF_BAND_HZ):
    """The measured FRF a robustness certificate needs, from an identification.

    For a log: the H1 estimate of the whole record with its FFT bins merged into log-spaced
    bands of at least four bins (:func:`rdht.control.robust.coherent_grid`), so every point
    has averages, hence a coherence and an error bar; for an FRF file: its points.

    Parameters
    ----------
    result : rdht.ident.identify.IdentifyResult
    frf_band_hz : (float, float)
        Band kept, Hz, 0 < low < high; for a log its top is capped at 0.45 times its rate.

    Returns
    -------
    rdht.ident.frf.FrequencyResponse
        At least 4 points.
    """
    from rdht.control import robust
    from rdht.ident.frf import estimate_frf

    lo, hi = (float(x) for x in frf_band_hz)
    if not (0 < lo < hi):
        raise InputError(f"frf_band_hz must be (low, high) with 0 < low < high, got ({lo:g}, {hi:g})")
    log, path = result.log, result.source.get("path")
    if log is None:
        frf = result.frf.band(lo, hi)
    else:
        top = min(hi, 0.45 * log.fs_hz)
        if not top > lo:
            raise InputError(
                f"{path}: the FRF band {lo:g}-{hi:g} Hz lies above the log's Nyquist frequency {0.5 * log.fs_hz:g} Hz"
            )
        u, y = log[result.source["input"]], log[result.source["output"]]
        grid = robust.coherent_grid(lo, top, u.size / log.fs_hz)
        frf = estimate_frf(u, y, log.fs_hz, freq_hz=grid, warn=False).band(lo, hi)
    if frf.freq_hz.size < 4:
        raise InputError(f"{path}: only {frf.freq_hz.size} FRF points in the FRF band {lo:g}-{hi:g} Hz; 4 are needed")
    return frf


def identify_plant(
    path,
    input_col: str = "T_d",
    output_col: str = "T_p",
    band_hz=DEFAULT_FIT_BAND_HZ,
    *,
    time_column: str | None = "t",
    fs_hz: float | None = None,
    model: str | None = None,
    free_gain: bool = False,
    segment_s: float | None = None,
    fill_gaps: bool = False,
    frf_band_hz=None,
    allow_poor_fit: bool = False,
) -> IdentifiedPlant:
    """Identify model (2) from a log or FRF file into a self-contained plant file.

    Parameters
    ----------
    path : str or PathLike
        .csv, .mat or .npz log, or an FRF file (columns freq_hz, re, im).
    input_col, output_col : str
        Input and output columns.
    band_hz : (float, float)
        Fit band, Hz.
    time_column, fs_hz, model, free_gain, segment_s, fill_gaps
        As :func:`rdht.ident.identify.identify_log` (how the log is read and fitted); the plant
        file records them.
    frf_band_hz : (float, float), optional
        Band of the stored FRF, Hz (:func:`certificate_frf`); default :data:`DEFAULT_FRF_BAND_HZ`
        widened to hold the fit band.
    allow_poor_fit : bool
        Keep a fit marked poor instead of raising :class:`PoorFitError`.

    Returns
    -------
    IdentifiedPlant
    """
    from rdht.ident.identify import identify_log, plant_file

    res = identify_log(
        path,
        input_col,
        output_col,
        tuple(band_hz),
        time_column=time_column,
        fs_hz=fs_hz,
        model=model,
        free_gain=free_gain,
        segment_s=segment_s,
        fill_gaps=fill_gaps,
    )
    if res.fit_quality == "poor" and not allow_poor_fit:
        raise PoorFitError(res.source["path"], res.reasons)
    if frf_band_hz is None:
        lo, hi = (float(b) for b in band_hz)
        frf_band_hz = (
            min(DEFAULT_FRF_BAND_HZ[0], lo) if lo > 0 else DEFAULT_FRF_BAND_HZ[0],
            max(DEFAULT_FRF_BAND_HZ[1], hi),
        )
    frf = certificate_frf(res, frf_band_hz)
    band = (float(frf_band_hz[0]), float(frf_band_hz[1]))
    if res.log is not None:
        band = (band[0], min(band[1], 0.45 * res.log.fs_hz))
    return IdentifiedPlant(result=res, plant_file=plant_file(res, frf, band), frf=frf)


def identification_text(found: IdentifiedPlant, source: str, plot: str | None = None, saved: str | None = None) -> str:
    """The identification as ``rdht identify`` prints it: the fit of model (2) with its standard
    errors, the other delay convention, the low-coherence bands and the verdict.

    Parameters
    ----------
    found : IdentifiedPlant
        From :func:`identify_plant`.
    source : str
        The log or FRF file, as the report names it.
    plot, saved : str, optional
        The Bode plot and the plant file written, named at the end.
    """
    res = found.result
    fit, cont = res.fit, res.fit_continuous
    lines = []
    p = fit.plant
    lines.append(
        f"{source}: {fit.n_points} FRF points in {fit.band_hz[0]:g}-{fit.band_hz[1]:g} Hz, model {fit.model}"
        + (f", {res.periods_used} periods of {res.as_dict()['period_s']:g} s averaged" if res.period_samples else "")
    )
    lines.append(f"  w    = {p.freq_hz:.4f} +/- {fit.freq_hz_std:.4f} Hz")
    lines.append(f"  zeta = {p.zeta:.5f} +/- {fit.zeta_std:.5f}")
    lines.append(f"  tau  = {p.delay_s * 1e3:.4f} +/- {fit.delay_s_std * 1e3:.4f} ms ({fit.model} convention)")
    if fit.gain_std > 0:
        lines.append(f"  gain = {p.gain:.4f} +/- {fit.gain_std:.4f}")
    lines.append(f"  std of complex error: {fit.residual_std:.4g}")
    if cont is not None:
        lines.append(
            f"  continuous model (the paper's convention, includes the hold's half sample): "
            f"w = {cont.plant.freq_hz:.4f} Hz, zeta = {cont.plant.zeta:.5f}, tau = {cont.plant.delay_s * 1e3:.4f} ms"
        )
    if res.low_coherence_bands_hz:
        lines.append(
            "  low coherence (< 0.9): " + ", ".join(f"{a:.3g}-{b:.3g} Hz" for a, b in res.low_coherence_bands_hz)
        )
    lines.append(f"  fit quality: {res.fit_quality}" + (": " + "; ".join(res.reasons) if res.reasons else ""))
    if plot:
        lines.append(f"  plot: {plot}")
    if saved:
        lines.append(f"  plant file: {saved}")
    return "\n".join(lines)
