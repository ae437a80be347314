"""The paper's figures, drawn from the results of :mod:`rdht.paper.experiments` (drawing only)."""

from __future__ import annotations

import os

import numpy as np

from rdht.model import constants as C
from rdht.paper import experiments as X
from rdht.paper import plots
from rdht.paper.plots import new_figure, phase_deg, save

# one colour per hose length, in every figure that shows them
L_COLORS = {100: "tab:purple", 150: "tab:red", 200: "tab:green"}
# fig. 6: one distinguishable colour per case; each target is drawn dash-dot in its case's colour
FREQ_COLORS = {10.0: "tab:blue", 15.0: "tab:orange", 20.0: "tab:green", 25.0: "tab:red", 30.0: "tab:purple"}
ZETA_COLORS = {0.4: "tab:blue", 0.7: "tab:red", 1.0: "tab:green", 1.3: "tab:orange"}


def _bode_axes(ax_mag, ax_ph):
    for a in (ax_mag, ax_ph):
        a.set_xscale("log")
        a.grid(True, which="both", alpha=0.3)
        a.set_xlim(1, 100)
    ax_mag.set_ylabel("Magnitude (abs)")
    ax_ph.set_ylabel("Phase (deg)")
    ax_ph.set_xlabel("Frequency (Hz)")


def _finish_bode_pair(fig, ax, titles, suptitle: str, legend_loc: str):
    """Axes, legends and titles of a 2 x 2 Bode grid (magnitude over phase, two columns)."""
    for j in range(2):
        _bode_axes(ax[0, j], ax[1, j])
        ax[0, j].legend(fontsize=8, loc=legend_loc)
        ax[0, j].set_title(titles[j])
    fig.suptitle(suptitle)
    fig.tight_layout()
    return fig


def _bode_line(ax_mag, ax_ph, f, h, **style):
    """One response on a magnitude and a phase axis."""
    label = style.pop("label", None)
    ax_mag.plot(f, np.abs(h), label=label, **style)
    ax_ph.plot(f, phase_deg(h), **style)


def _bode_band(ax_mag, ax_ph, frfs, color, label):
    """A family of records as a band (min to max over the records) around its median line."""
    f = frfs[0].freq_hz
    mags = np.array([np.abs(r.response) for r in frfs])
    phs = np.array([phase_deg(r.response) for r in frfs])
    for a, v in ((ax_mag, mags), (ax_ph, phs)):
        a.fill_between(f, v.min(axis=0), v.max(axis=0), color=color, alpha=0.3, lw=0)
        a.plot(f, np.median(v, axis=0), color=color, lw=1.0, label=label if a is ax_mag else None)


def fig3(results: dict):
    """Fig. 3: |P_p| and |P_o| with phase per hose length, each family as a band around its
    median, with the identified models (2)."""
    fig = new_figure((11, 7))
    ax = fig.subplots(2, 2, sharex=True)
    for cm in sorted(results):
        r = results[cm]
        n = len(r.frf_p)
        for j, frfs in enumerate((r.frf_p, r.frf_o)):
            _bode_band(ax[0, j], ax[1, j], frfs, L_COLORS.get(cm), f"L = {cm} cm ({n} records: band and median)")
    for cm in sorted(results):
        r = results[cm]
        f = r.frf_p[0].freq_hz
        for j in range(2):
            _bode_line(
                ax[0, j],
                ax[1, j],
                f,
                r.fit_paper.model_response(f),
                ls="-.",
                color="k",
                lw=1.0,
                label="Identified model (2)" if cm == min(results) else None,
            )
    return _finish_bode_pair(
        fig,
        ax,
        ("P_p: T_d -> T_p (pressure)", "P_o: T_d -> T_o (load cell)"),
        "Fig. 3 (twin): open-loop frequency responses, families of bias x amplitude",
        "upper left",
    )


def linearity(results: dict):
    """The linearity bars of the fig. 3 families, in fig. 3's colours."""
    fams = {f"L = {cm} cm": [vars(b) for b in r.linearity] for cm, r in sorted(results.items())}
    colors = {f"L = {cm} cm": L_COLORS.get(cm) for cm in results}
    return plots.linearity(fams, "Linearity: spread of |P_p| over the bias x amplitude family, per band", colors)


def fig5(data):
    """Fig. 5: closed-loop FRF and averaged 1 Nm step of the open loop and the PID without and
    with the Smith predictor, against the target G_t."""
    cases = data.cases
    target = data.target
    fig = new_figure((12, 6))
    gm = fig.add_subplot(2, 2, 1)
    gp = fig.add_subplot(2, 2, 3, sharex=gm)
    st = fig.add_subplot(1, 2, 2)
    colors = {"open": "tab:purple", "no_smith": "tab:blue", "smith": "tab:red"}
    for key, c in cases.items():
        _bode_line(gm, gp, c.frf.freq_hz, c.frf.response, color=colors[key], lw=1.0, label=c.label)
        st.plot(c.step_t_s, c.step, color=colors[key], lw=1.0, label=c.label)
        st.plot(c.step_t_s[:30], c.step[:30], "o", color=colors[key], ms=3, mfc="none")
    f = cases["smith"].frf.freq_hz
    _bode_line(gm, gp, f, target.frequency_response(f), ls="-.", color="k", label="Desired response G_t")
    t = cases["smith"].step_t_s
    st.plot(t, target.step_response(t), "-.", color="k", label="Desired response G_t")
    _bode_axes(gm, gp)
    gm.legend(fontsize=7)
    st.set_xlim(0, 0.12)
    st.set_xlabel("Time (s)")
    st.set_ylabel("Torque (Nm)")
    st.grid(True, alpha=0.3)
    st.legend(fontsize=7)
    st.set_title("1 Nm step, T_p (circles: first 30 samples)")
    fig.suptitle(
        "Fig. 5 (twin): effect of the Smith predictor, L = 150 cm, "
        f"w_t = {C.PAPER_TARGET_FREQ_HZ:g} Hz, xi_t = {C.PAPER_TARGET_ZETA:.3f}"
    )
    fig.tight_layout()
    return fig


def fig6(data):
    """Fig. 6: closed-loop FRF and step per target frequency and per target damping, each against
    its own G_t (dash-dot)."""
    fig = new_figure((12, 7))
    ax = fig.subplots(2, 2)
    for row, (cases, colors) in enumerate(((data.freq, FREQ_COLORS), (data.zeta, ZETA_COLORS))):
        for v, c in cases.items():
            col = colors.get(v)
            lab = f"w_t = {v:g} Hz" if row == 0 else f"xi_t = {v:.2f}"
            f = c.frf.freq_hz
            ax[row, 0].semilogx(f, c.frf.magnitude, color=col, lw=1.1, label=lab)
            ax[row, 0].semilogx(f, np.abs(c.target.frequency_response(f)), "-.", color=col, lw=0.8)
            ax[row, 1].plot(c.step_t_s, c.step, color=col, lw=1.1, label=lab)
            ax[row, 1].plot(c.step_t_s, c.target.step_response(c.step_t_s), "-.", color=col, lw=0.8)
        ax[row, 0].set_xlim(1, 100)
        ax[row, 0].set_ylabel("Magnitude (abs)")
        ax[row, 0].set_xlabel("Frequency (Hz)")
        ax[row, 1].set_xlim(0, 0.1)
        ax[row, 1].set_xlabel("Time (s)")
        ax[row, 1].set_ylabel("Torque (Nm)")
        for a in ax[row]:
            a.grid(True, which="both", alpha=0.3)
        ax[row, 0].legend(fontsize=7, loc="lower left")
        ax[row, 1].legend(fontsize=7, loc="lower right")
    ax[0, 0].set_title(f"w_t sweep, xi_t = {C.PAPER_TARGET_ZETA:.3f} (dash-dot: each target G_t)")
    ax[1, 0].set_title(f"xi_t sweep, w_t = {C.PAPER_TARGET_FREQ_HZ:g} Hz")
    fig.suptitle("Fig. 6 (twin): closed-loop responses for several targets")
    fig.tight_layout()
    return fig


def vibration(vib: dict, plant_freq_hz: float, band_hz):
    """Amplitude spectra of a steady hold, load-cell torque T_o and command T_d, per target w_t."""
    fig = new_figure((11, 4.6))
    ax = fig.subplots(1, 2, sharex=True)
    for wt, v in vib.items():
        col = FREQ_COLORS.get(wt)
        for a, asd, m in ((ax[0], v.output_asd, v.output), (ax[1], v.command_asd, v.command)):
            a.semilogy(
                v.freq_hz,
                asd * 1e3,
                color=col,
                lw=1.0,
                label=f"w_t = {wt:g} Hz: {1e3 * m.rms:.1f} mNm RMS, line {1e3 * m.peak_amplitude:.1f} mNm "
                f"at {m.peak_hz:.0f} Hz",
            )
    for a, what in zip(ax, ("load-cell torque T_o", "command T_d"), strict=True):
        a.axvspan(*band_hz, color="0.92", zorder=-1)
        a.axvline(plant_freq_hz, color="0.5", ls=":", lw=1.0)
        a.set_xlim(0, 300)
        a.set_xlabel("Frequency (Hz)")
        a.set_ylabel("ASD (mNm/sqrt(Hz))")
        a.set_title(what)
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.2))  # below: never on a curve
    fig.suptitle(
        "Vibration (twin): spectra of a steady 1 Nm hold per target w_t (grey: the band of the metric; "
        "dotted: the plant's w)"
    )
    fig.tight_layout()
    return fig


def fig7(data):
    """Fig. 7: pressure and load-cell tracking with a hand in each posture, against the clamped
    loop and the target."""
    fig = new_figure((11, 7))
    ax = fig.subplots(2, 2, sharex=True)
    colors = {1: "tab:green", 2: "tab:red", 3: "tab:blue"}
    target = data.target
    for k, p in data.postures.items():
        for j, fr in enumerate((p.frf_p, p.frf_o)):
            _bode_line(ax[0, j], ax[1, j], fr.freq_hz, fr.response, color=colors[k], lw=0.9, label=f"Posture {k}")
    f = data.postures[1].frf_p.freq_hz
    _bode_line(
        ax[0, 0], ax[1, 0], data.clamped.freq_hz, data.clamped.response, color="0.55", lw=0.9, label="Clamped (fig. 5)"
    )
    for j in range(2):
        _bode_line(ax[0, j], ax[1, j], f, target.frequency_response(f), ls="-.", color="k", label="Desired response")
    return _finish_bode_pair(
        fig,
        ax,
        ("T_sp -> T_p (pressure tracking)", "T_sp -> T_o (load cell)"),
        "Fig. 7 (twin): closed loop with a human holding the handle",
        "lower left",
    )


def fig8(data: dict, lever_m: float | None = None):
    """Fig. 8: torque error against the imposed angle, open and closed loop, by backdriving
    frequency (left) and by setpoint (right)."""
    fig = new_figure((12, 5.6))
    ax = fig.subplots(1, 2, sharey=True)
    left = [(0.0, 0.25), (0.0, 0.5), (0.0, 1.0)]
    right = [(0.0, 0.25), (2.0, 0.25), (4.0, 0.25)]
    for a, keys in ((ax[0], left), (ax[1], right)):
        for i, key in enumerate(keys):
            r = data[key]
            c = f"C{i}"
            lab = f"Tsp = {key[0]:g} Nm, f = {key[1]:.2f} Hz"
            # the last cycle only (retraced cycles would fill the dashes in), every 10th sample of the
            # 20 Hz low-passed error: enough to draw it, sparse enough for the open loop's dashes to show
            last = slice(-round(1000.0 / key[1]) - 10, None, 10)  # one point more: the loop closes
            for mode, style in (
                ("closed", {"ls": "-", "lw": 1.3}),
                ("open", {"ls": "--", "lw": 1.0, "dashes": (4, 3)}),
            ):
                run = r[mode]
                a.plot(run.angle_deg[last], run.error_display_nm[last], color=c, label=f"{lab} ({mode})", **style)
        a.set_xlabel("Displacement (deg)")
        a.grid(True, alpha=0.3)
        # below the axes, so the legend never covers a curve
        a.legend(fontsize=7, ncol=2, loc="upper center", bbox_to_anchor=(0.5, -0.14))
        a.set_xlim(-25, 25)
    ax[0].set_ylabel("Torque error T_o - T_sp (Nm)")
    if lever_m:
        sec = ax[1].secondary_yaxis("right", functions=(lambda x: x / lever_m, lambda x: x * lever_m))
        sec.set_ylabel("Force error at the hand (N)")
    fig.suptitle(
        "Fig. 8 (twin): backdrivability, the link moved +/- 20 deg (solid: closed loop, dashed: open; "
        "last cycle, low-passed at 20 Hz for display)"
    )
    fig.tight_layout()
    return fig


def fig9(data: dict):
    """Fig. 9: the load-cell torque tracking a sine setpoint, open and closed loop, per case."""
    fig = new_figure((14, 4.2))
    ax = fig.subplots(1, 3)
    for a, (key, c) in zip(ax, data.items(), strict=True):
        s, e = c.window
        t = c.t_s[s:e]
        a.plot(t, c.open.t_o[s:e], color="tab:blue", lw=1.0, label="Open-loop")
        a.plot(t, c.closed.t_o[s:e], color="tab:red", lw=1.0, label="Closed-loop")
        a.plot(t, c.desired[s:e], "-.", color="k", lw=1.0, label="Desired")
        a.set_title(f"A = {key[0]:g} Nm, f = {key[1]:g} Hz")
        a.set_xlabel("Time (s)")
        a.set_ylabel("Torque T_o (Nm)")
        a.grid(True, alpha=0.3)
    # one legend for the three panels, below them: inside a panel it covers the sine's peaks
    handles, labels = ax[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=9, frameon=False)
    fig.suptitle("Fig. 9 (twin): sinusoidal setpoint tracking, link held at 0 deg by the user")
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    return fig


def write_all(res, out_dir: str) -> tuple[str, ...]:
    """Draw every figure of the paper's experiments from the run ``res`` (a
    :class:`rdht.paper.results.Results`) into ``out_dir``; returns their file names."""
    figs = {
        "fig3.png": lambda: fig3(res.table1),
        "linearity.png": lambda: linearity(res.table1),
        "fig5.png": lambda: fig5(res.fig5),
        "fig6.png": lambda: fig6(res.fig6),
        "vibration.png": lambda: vibration(res.fig6.vibration, res.design_plant.freq_hz, X.VIBRATION_BAND_HZ),
        "fig7.png": lambda: fig7(res.fig7),
        "fig8.png": lambda: fig8(res.fig8, C.LOAD_CELL_LEVER_M),
        "fig9.png": lambda: fig9(res.fig9),
    }
    for name, draw in figs.items():
        save(draw(), os.path.join(out_dir, name))
    return tuple(figs)
