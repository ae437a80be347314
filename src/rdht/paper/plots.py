"""Figures: Bode plots of measured FRFs with fitted models, coherence, linearity spread.

Drawing only: every number drawn is computed elsewhere and passed in. Figures are
:class:`matplotlib.figure.Figure` objects on their own Agg canvas: nothing here touches pyplot's
global state or the user's backend. matplotlib is imported by the first figure, not with this
module, so a run stopped before its figures (``rdht reproduce`` interrupted in its experiments)
never loads it.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def new_figure(figsize=(8, 6)) -> Figure:
    """A figure with its own Agg canvas, outside pyplot."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def save(fig: Figure, path: str | os.PathLike) -> None:
    """Save atomically (a temporary file, then rename). The figure's own layout (tight_layout,
    which makes room for legends outside the axes) sets the margins: no second layout pass, and
    no layout engine left on the figure, whose placeholder would make ``savefig`` draw it once
    more before drawing it into the file."""
    import matplotlib
    from matplotlib.layout_engine import PlaceHolderLayoutEngine

    path = os.fspath(path)
    root, ext = os.path.splitext(path)
    tmp = root + ".part" + ext
    if isinstance(fig.get_layout_engine(), PlaceHolderLayoutEngine):  # what tight_layout() leaves
        with matplotlib.rc_context({"figure.autolayout": False, "figure.constrained_layout.use": False}):
            fig.set_layout_engine(None)  # with both off: no engine at all
    try:
        fig.savefig(tmp, dpi=130)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def phase_deg(h: np.ndarray) -> np.ndarray:
    """The unwrapped phase of a complex response, in degrees."""
    return np.degrees(np.unwrap(np.angle(h)))


def bode_fit(frf, fit, title: str = ""):
    """Magnitude, phase and coherence of a measured FRF with the fitted model (2)."""
    fig = new_figure((7.5, 8))
    ax = fig.subplots(3, 1, sharex=True, gridspec_kw={"height_ratios": [3, 3, 1.4]})
    f = frf.freq_hz
    m = f > 0
    f = f[m]
    h = frf.response[m]
    hm = fit.model_response(f)
    p = fit.plant
    label = f"fit: {p.freq_hz:.2f} Hz, zeta {p.zeta:.4f}, tau {p.delay_s * 1e3:.2f} ms ({fit.model})"
    ax[0].semilogx(f, np.abs(h), ".", ms=2.5, color="C0", label="measured")
    ax[0].semilogx(f, np.abs(hm), "-.", color="k", lw=1.2, label=label)
    ax[0].set_ylabel("Magnitude (abs)")
    ax[0].legend(loc="upper left", fontsize=8)
    ax[1].semilogx(f, phase_deg(h), ".", ms=2.5, color="C0")
    ax[1].semilogx(f, phase_deg(hm), "-.", color="k", lw=1.2)
    ax[1].set_ylabel("Phase (deg)")
    for a in ax[:2]:
        a.axvspan(*fit.band_hz, color="0.93", zorder=-1)
        a.grid(True, which="both", alpha=0.3)
    coh = frf.coherence[m]
    if np.any(np.isfinite(coh)):
        ax[2].semilogx(f, coh, color="C2")
        ax[2].set_ylim(0, 1.05)
    else:
        ax[2].text(
            0.5,
            0.5,
            "coherence needs averaging (bands, segments or records)",
            transform=ax[2].transAxes,
            ha="center",
            va="center",
            fontsize=8,
        )
    ax[2].set_ylabel("Coherence")
    ax[2].set_xlabel("Frequency (Hz)")
    ax[2].grid(True, which="both", alpha=0.3)
    if title:
        ax[0].set_title(title)
    fig.align_ylabels(ax)
    fig.tight_layout()
    return fig


def linearity(families: dict, title: str = "", colors: dict | None = None):
    """Spread of |P| across each family per band: one bar group per family (e.g. hose length),
    one bar per band, height = largest relative deviation from the family median. ``families``
    maps a label to a list of {"f_lo_hz", "f_hi_hz", "max_rel_mag_dev"}; ``colors`` a label to
    its colour."""
    fig = new_figure((7.5, 3.8))
    ax = fig.subplots()
    names = list(families)
    bands = [f"{b['f_lo_hz']:g}-{b['f_hi_hz']:.0f} Hz" for b in families[names[0]]]
    width = 0.8 / max(1, len(names))
    x = np.arange(len(bands))
    for i, name in enumerate(names):
        vals = [100 * b["max_rel_mag_dev"] for b in families[name]]
        ax.bar(x + i * width - 0.4 + width / 2, vals, width, label=str(name), color=(colors or {}).get(name))
    ax.set_xticks(x)
    ax.set_xticklabels(bands)
    ax.set_ylabel("max |P| deviation from family median (%)")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return fig
