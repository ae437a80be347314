"""The figures of the runs beyond the paper (drawing only: every number drawn is computed by
:mod:`rdht.paper.beyond.experiments`)."""

from __future__ import annotations

import math
import os

import numpy as np

from rdht.control import robust
from rdht.control.tuning import target_model
from rdht.model.plant import PlantModel
from rdht.paper.beyond.experiments import HF_CUT_HZ, STRUCTURES, W_T_HZ, ZETA_T, Runs
from rdht.paper.beyond.text import hz_or_none
from rdht.paper.plots import new_figure, save

#: the figures' file names
ROBUST_PNG = "beyond_robust.png"
SWEEP_PNG = "beyond_sweep.png"
DISTURBANCE_PNG = "beyond_disturbance.png"
POSTURES_PNG = "beyond_postures.png"


def write_all(runs: Runs, out_dir: str) -> None:
    """Draw the four figures of ``runs`` into ``out_dir``."""
    save(robust_figure(runs.certificate), os.path.join(out_dir, ROBUST_PNG))
    save(sweep_figure(runs.sweeps, runs.certificate), os.path.join(out_dir, SWEEP_PNG))
    save(disturbance_figure(runs.disturbance), os.path.join(out_dir, DISTURBANCE_PNG))
    save(posture_figure(runs.postures, runs.model), os.path.join(out_dir, POSTURES_PNG))


def robust_figure(cert: robust.Certificate):
    """Model error with its bound, and 1 / |T0 F| of each structure at its predicted maximum."""
    fig = new_figure((10.5, 4.5))
    ax = fig.subplots()
    err = cert.error
    ax.loglog(err.freq_hz, np.abs(err.error), color="k", label="|dM| measured")
    full = next((ri for d in cert.designs for ri in (d.at_target, d.max_target.at_max) if ri is not None), None)
    if full is not None:
        ax.loglog(
            full.freq_hz,
            full.bound,
            color="0.5",
            ls="--",
            label=f"bound ({err.sigmas:g} sigma; above the FRF: assumed)",
        )
    for d, color in zip(cert.designs, ("C0", "C3", "C2"), strict=False):
        for ri, ls, what in ((d.max_target.at_max, "-", "predicted max"), (d.at_target, ":", "requested")):
            if ri is None:
                continue
            ax.loglog(
                ri.freq_hz,
                cert.safety**-1 / np.maximum(ri.weight, 1e-12),
                color=color,
                ls=ls,
                label=f"{d.structure}: 1/(safety |T0 F|), {what} w_t = {ri.target_freq_hz:.1f} Hz",
            )
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("magnitude")
    ax.set_ylim(1e-3, 1e2)
    ax.grid(True, which="both", alpha=0.3)
    # the legend beside the axes: inside, it covers the curves near the targets
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    ax.set_title("Robustness certificate: robustly stable while the bound stays below each curve", fontsize=9)
    fig.tight_layout()
    return fig


def disturbance_figure(dist: dict):
    """T_p after the 1 Nm torque steps at the motor and at the link, both structures, with
    each one's peak and settling time in its legend."""
    fig = new_figure((9, 3.6))
    axes = fig.subplots(1, 2, sharey=False)
    for ax, where in zip(axes, ("motor", "link"), strict=False):
        for st, color in zip(STRUCTURES, ("C0", "C3"), strict=False):
            r = dist[(st, where)]
            ax.plot(
                r["t_s"] * 1e3,
                r["T_p"],
                color=color,
                label=f"{st}: peak {r['peak_nm']:.2f} Nm, settles {r['settling_s'] * 1e3:.0f} ms",
            )
        ax.set_title(f"1 Nm torque step at the {where}", fontsize=9)
        ax.set_xlabel("time (ms)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_ylabel("T_p (Nm), T_sp = 0")
    fig.tight_layout()
    return fig


def sweep_figure(sweeps: dict, certs: robust.Certificate):
    """The settled command's RMS above the onset rule's cut per target w_t on the twin, both
    structures, with each one's predicted maximum target and the paper's observation."""
    fig = new_figure((10, 4.2))
    ax = fig.subplots()
    for st, color in zip(STRUCTURES, ("C0", "C3"), strict=False):
        s = sweeps[st]
        ax.semilogy(s.freqs_hz, s.hf_rms_nm, "o-", color=color, label=f"{st}: twin onset {hz_or_none(s.onset_hz)}")
        m = certs.design(st).max_target.max_target_freq_hz
        if math.isfinite(m):
            ax.axvline(m, color=color, ls="--", label=f"{st}: predicted max {m:.1f} Hz")
    ax.axvspan(25.0, 30.0, color="0.9", label="paper: 25 Hz fine, 30 Hz vibrates")
    ax.set_xlabel("target w_t (Hz)", fontsize=10)
    ax.set_ylabel(f"command RMS above {HF_CUT_HZ:g} Hz,\nsettled (Nm)", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    # the legend beside the axes: inside, it covers the sweep's points
    ax.legend(fontsize=9, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.tight_layout()
    return fig


def posture_figure(post: dict, model: PlantModel):
    """Closed-loop |T_p/T_sp| and |T_o/T_sp| with a hand in each posture, both structures,
    against the target G_t of ``model``; one legend below the three panels."""
    target = target_model(model, W_T_HZ, ZETA_T)
    fig = new_figure((12, 4.4))
    axes = fig.subplots(1, 3, sharey=True)
    for ax, k in zip(axes, (1, 2, 3), strict=False):
        for st, color in zip(STRUCTURES, ("C0", "C3"), strict=False):
            r = post[(st, k)]
            ax.semilogx(
                r["frf_p"].freq_hz, 20 * np.log10(np.abs(r["frf_p"].response)), color=color, label=f"{st} |T_p/T_sp|"
            )
            ax.semilogx(
                r["frf_o"].freq_hz,
                20 * np.log10(np.abs(r["frf_o"].response)),
                color=color,
                ls=":",
                label=f"{st} |T_o/T_sp|",
            )
        f = post[(STRUCTURES[0], k)]["frf_p"].freq_hz
        ax.semilogx(f, 20 * np.log10(np.abs(target.frequency_response(f))), color="k", ls="--", label="G_t")
        ax.set_title(f"posture {k}", fontsize=10)
        ax.set_xlabel("frequency (Hz)", fontsize=10)
        ax.set_ylim(-30, 12)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("magnitude (dB)", fontsize=10)
    # one legend for the three panels, below them, readable
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=5, fontsize=9, frameon=False)
    fig.tight_layout(rect=(0, 0.09, 1, 1))
    return fig
