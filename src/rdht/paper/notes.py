"""The words of the ``rdht reproduce`` report on the paper's own experiments: the introduction
and, per section of the paper, the notes that say how each number was measured and what it
means. Every number in them is read from the run's :class:`~rdht.paper.results.Results`."""

from __future__ import annotations

import math
import os
import platform

import numpy as np

from rdht.model import constants as C
from rdht.paper import experiments as X
from rdht.paper.results import Results
from rdht.paper.section import Section
from rdht.twin.linear import linear_model


def intro(cfg: X.Config, verdicts, run_s: float, stage: dict) -> list[str]:
    """The report's opening paragraphs: how the run was made (seed, machine, the time of each
    stage) and how to read the comparisons."""
    n_pass = sum(v.passed for v in verdicts)
    stages = ", ".join(f"{k} {v:.1f} s" for k, v in stage.items())
    return [
        f"Run {'--quick ' if cfg.quick else ''}with seed {cfg.seed} on {os.cpu_count()} cores, Python "
        f"{platform.python_version()}: {run_s:.1f} s measured in this run ({stages}). {n_pass} of "
        f"{len(verdicts)} comparisons fall within their tolerance; every one that does not is listed first, "
        "and its section gives the measurements behind it.",
        "Every reproduced number was computed by this run on the digital twin, through the real controller "
        "at 1 kHz; the controller was designed from the model identified on the twin's own chirps, never from "
        "Table I. Tolerances come from the paper's reading precision (half its last printed digit; a quarter "
        "tick of its figures) or from the measurement's own uncertainty, each with its reason; none was set "
        "from a reproduced value. The paper column holds the paper's numbers or words; values of the target "
        "G_t are labelled theory.",
    ]


def sections(res: Results) -> list[Section]:
    """The report's sections on the paper's experiments, in the paper's order, with their
    figures and notes (their comparisons are tabled under them by key)."""
    return [
        _table1(res),
        Section(
            "gains",
            f"Gains of (7) for w_t = {C.PAPER_TARGET_FREQ_HZ:g} Hz, xi_t = {C.PAPER_TARGET_ZETA:.3f}",
            (),
            ("Gains for every length: metrics.json 'gains'. kb_i and T_f depend only on the target.",),
        ),
        _fig3(res),
        _static(res),
        _fig5(res),
        _fig6(res),
        _fig7(res),
        Section("fig8", "Fig. 8: backdrivability", ("fig8.png",), (_backdrive_note(res),)),
        Section(
            "fig9",
            "Fig. 9: sinusoidal setpoint tracking",
            ("fig9.png",),
            ("Amplitudes are least-squares sine fits of the load-cell torque over the plotted window.",),
        ),
    ]


def _table1(res: Results) -> Section:
    dp = res.design_plant
    return Section(
        "table1",
        "Table I: identified plant per hose length",
        (),
        (
            "w, zeta and tau are fitted to the twin's clamped P_p family by the paper's criterion (standard deviation "
            "of the complex error over 1-80 Hz, continuous model (2)), jointly over the family; tau is in the paper's "
            "continuous convention (it includes the zero-order hold's half sample).",
            "The controller is designed from the same data fitted with the exactly sampled model (its delay excludes "
            f"the half sample, which the predictor adds back): w = {dp.freq_hz:.2f} Hz, zeta = {dp.zeta:.4f}, "
            f"tau (sampled) = {dp.delay_s * 1e3:.2f} ms for 150 cm.",
            _delay_budget_note(res.delay_budget),
        ),
    )


def _fig3(res: Results) -> Section:
    return Section(
        "fig3",
        "Fig. 3: open-loop frequency responses",
        ("fig3.png", "linearity.png"),
        (
            f"Each colour is a hose length; the band is the range of the {len(res.config.family)} bias x amplitude "
            "records of its family and the line their median; black dash-dot: the identified models. A thin band "
            "means a linear plant.",
            "The second resonance (the link on the load cell), measured on one more record per length, a {:g} s "
            "chirp of {:g} Nm at {:g} Nm bias, the same in the quick and the full run: ".format(*X.SECOND_PEAK_RECORD)
            + "; ".join(
                f"{cm} cm: {r.second_peak_o.excess_abs:.2f} above the model in P_o at "
                f"{r.second_peak_o.freq_hz:.0f} Hz, {r.second_peak_p.excess_abs:.2f} in P_p"
                for cm, r in res.table1.items()
            )
            + f". The mode itself, on the linearised twin (rdht.twin.linear): {_second_modes(res)}; where it lies "
            "above 100 Hz the band holds its flank.",
            "Linearity: the largest deviation of |P_p| of any record from the family median, per band (FRFs on bands "
            "of 1/8 decade, so sensor noise averages out at 1 Hz).",
        ),
    )


def _second_modes(res: Results) -> str:
    """The twin's second mode (the link on the load cell) per hose length of Table I."""
    params = res.config.params
    return ", ".join(
        f"{cm} cm {linear_model(params.with_hose(cm / 100.0)).modes()[0][1]:.0f} Hz" for cm in sorted(res.table1)
    )


def _static(res: Results) -> Section:
    return Section(
        "static",
        "The twin's static checks (paper sec. II)",
        (),
        (
            f"A slow +/-15 Nm sweep on the clamped twin: the pressure torque matches the load cell to "
            f"{100 * res.static.accuracy_fraction_of_max:.2f} % of 20 Nm; the slope of the pressure torque over the "
            f"motor-to-output angle is {res.static.stiffness_nm_per_rad:.0f} Nm/rad (the bench measured "
            f"{C.MEASURED_STIFFNESS_NM_PER_RAD:.0f} Nm/rad).",
        ),
    )


def _fig5(res: Results) -> Section:
    cfg = res.config
    st = res.settling
    med = float(np.median(st.reduction_percent))
    lo, hi = float(np.min(st.reduction_percent)), float(np.max(st.reduction_percent))
    nf_o, nf_c = st.noise_free_open_s, st.noise_free_closed_s
    sm = res.fig5.cases["smith"].metrics
    return Section(
        "fig5",
        "Fig. 5: effect of the Smith predictor",
        ("fig5.png",),
        (
            f"Settling, measured as the bench would: one noisy 1 Nm step of the measured T_p per seed, "
            f"{cfg.settling_seeds} seeds, each run with its own noise. Assumed definition (the paper gives none): "
            f"within +/- {100 * st.band:.0f} % of the step's own final value (mean of its last 0.3 s, so sensor "
            "offsets do not count), after the figures' 150 Hz zero-phase low pass. Not a 2 % band: it lies inside "
            f"the noise of one step (T_p noise {1e3 * st.noise_rms_nm:.0f} mNm RMS), so its settling time is the "
            f"last noise excursion, {_late(st.open_2pct_s, st.record_s)} open loop and "
            f"{_late(st.closed_2pct_s, st.record_s)} closed loop: it measures the record, not the loop.",
            f"Reduction open -> closed loop: median {med:.1f} %, range {lo:.1f}-{hi:.1f} % over the seeds (paper "
            f"{C.PAPER_SETTLING_REDUCTION_PERCENT:.0f} %). Without sensor noise: open loop "
            f"{1e3 * nf_o[0.02]:.0f} ms / {1e3 * nf_o[st.band]:.0f} ms, closed loop {1e3 * nf_c[0.02]:.0f} ms / "
            f"{1e3 * nf_c[st.band]:.0f} ms (2 % / {100 * st.band:.0f} % band), reductions "
            f"{100 * (1 - nf_c[0.02] / nf_o[0.02]):.0f} % / {100 * (1 - nf_c[st.band] / nf_o[st.band]):.0f} %. The "
            f"target G_t itself needs {1e3 * sm.target_settling_time_s:.0f} ms (2 %), so 95 % would need an open loop "
            f"settling in {1e3 * sm.target_settling_time_s / 0.05:.0f} ms or more.",
            "Time delay of a step: its 5 % crossing minus that of the delay-free model of the same response (plant "
            "for the open loop, G_t with the predictor), so the slower rise of G_t is not read as delay.",
            _bandwidth_note(res),
        ),
    )


def _fig6(res: Results) -> Section:
    lo_hz, hi_hz = X.VIBRATION_BAND_HZ
    return Section(
        "fig6",
        "Fig. 6: target sweeps",
        ("fig6.png", "vibration.png"),
        (
            f"Vibration: a steady {res.config.vibration_hold_s:g} s hold at 1 Nm after a step, per w_t, measured by "
            f"the twin's metric (rdht.twin.checks.vibration_index): the content of the load-cell torque T_o and of the "
            f"command T_d in {lo_hz:g}-{hi_hz:g} Hz, above the closed loop's band, "
            "as an RMS and as the amplitude of its largest spectral line. "
            + "; ".join(
                f"w_t = {wt:g} Hz: T_o {1e3 * v.output.rms:.1f} mNm RMS, line {1e3 * v.output.peak_amplitude:.1f} mNm "
                f"at {v.output.peak_hz:.0f} Hz; T_d {1e3 * v.command.rms:.1f} mNm RMS"
                for wt, v in res.fig6.vibration.items()
            )
            + ".",
            *_fig6_against_fig5(res),
        ),
    )


def _fig6_against_fig5(res: Results) -> tuple[str, ...]:
    """Which run each overshoot of the paper's own target is: fig. 6 measures that design again."""
    again = res.fig6.freq.get(C.PAPER_TARGET_FREQ_HZ)
    if again is None:
        return ()
    return (
        f"Each case of the sweeps is its own run, with its own noise streams: the w_t = "
        f"{C.PAPER_TARGET_FREQ_HZ:g} Hz case is fig. 5's design measured again, so its overshoot "
        f"({again.metrics.overshoot_percent:.3g} %) differs from fig. 5's "
        f"({res.fig5.cases['smith'].metrics.overshoot_percent:.3g} %) by the scatter of the averaged noisy steps.",
    )


def _fig7(res: Results) -> Section:
    return Section(
        "fig7",
        "Fig. 7: closed loop with a human at the handle",
        ("fig7.png",),
        (
            "Hand impedances are literature values per posture (rdht/twin/human.py). The pressure tracking is "
            "compared with the same loop on the clamped bench (fig. 5) over the band the paper plots, 1-100 Hz. The "
            "compliant postures let the link move, so friction after the sensing point takes part of the torque: "
            "|P_o| < 1 while the pressure loop still tracks.",
            "The hand's mass sits behind the load cell's spring: with the handle it resonates at "
            + ", ".join(
                f"{X.hand_on_load_cell_hz(res.config.params, k):.0f} Hz (posture {k})" for k in res.fig7.postures
            )
            + ", below the plant's resonance, and moves the loaded plant's resonance away from the clamped one the "
            "controller cancels: the pressure tracking departs from the clamped loop near 25-35 Hz, the more the "
            "lighter the hand.",
            _posture_note(res),
        ),
    )


def _delay_budget_note(b) -> str:
    ms = 1e3
    return (
        f"Where the delay comes from (rdht.twin.checks.delay_budget, {100 * b.hose_length_m:.0f} cm, continuous "
        f"convention): the twin's {ms * b.identified_s:.2f} ms (paper {ms * b.paper_s:.2f} ms) = physics "
        f"{ms * b.physical_s:+.2f} (the line's wave propagation and higher modes {ms * b.line_s:+.2f}, the drive's "
        f"current loop {ms * b.drive_s:+.2f}, the cylinders' losses {ms * b.loss_s:+.2f}) + the zero-order hold "
        f"{ms * b.hold_s:.2f} + an explicit command-path delay {ms * b.explicit_s:.2f}: a constant "
        f"{ms * b.software_s:.2f} and a term growing with the hose {ms * b.length_term_s:.2f} that no modelled "
        f"physics produces (both calibrated), {ms * b.residual_s:+.2f} of fit non-additivity. The wave transit "
        f"L/c = {ms * b.wave_transit_s:.2f} ms is absorbed in the first mode, not seen as delay."
    )


def _late(times, record_s) -> str:
    """How a 2 % band's settling times sit in the record."""
    done = [t for t in times if math.isfinite(t)]
    text = f"{min(done):.2f}-{max(done):.2f} s of the {record_s:g} s record" if done else "never"
    never = len(times) - len(done)
    return text + (f" ({never} of {len(times)} never settled)" if never and done else "")


def _bandwidth_note(res: Results) -> str:
    c = res.fig5.cases["smith"]
    f = c.frf.freq_hz
    band = (f >= 10.0) & (f <= 30.0)
    dev = c.frf.magnitude[band] - np.abs(c.target.frequency_response(f[band]))
    i = int(np.argmin(dev))
    return (
        f"Closed-loop -3 dB bandwidth with the predictor: {c.metrics.bandwidth_hz:.1f} Hz, against "
        f"{c.metrics.target_bandwidth_hz:.1f} Hz for G_t (theory) and w = {res.design_plant.freq_hz:.1f} Hz for "
        f"the plant. Between 10 and 30 Hz the measured |T_p/T_sp| lies up to {-dev[i]:.3f} below |G_t| (at "
        f"{f[band][i]:.0f} Hz): the pole-zero cancellation of (7) is inexact on the twin, as the paper notes for "
        "its bench ('some mismatch occurs in the zero-pole cancellation strategy')."
    )


def _posture_note(res: Results) -> str:
    parts = []
    cl = res.fig7.clamped
    f = cl.freq_hz
    for k, p in res.fig7.postures.items():
        if p.frf_p.freq_hz.size != f.size:
            continue
        d = p.frf_p.magnitude - cl.magnitude
        i = int(np.argmax(np.abs(d)))
        low = f <= 15.0
        parts.append(
            f"posture {k}: largest difference {d[i]:+.2f} at {f[i]:.0f} Hz "
            f"(|T_p/T_sp| {p.frf_p.magnitude[i]:.2f} against {cl.magnitude[i]:.2f} clamped), "
            f"{np.max(np.abs(d[low])):.2f} at most below 15 Hz"
        )
    return "Against the clamped loop: " + "; ".join(parts) + "."


def _backdrive_note(res: Results) -> str:
    link_j = res.config.params.output.link_inertia_kg_m2
    by_f = {}
    for (tsp, f), r in res.fig8.items():
        if tsp == 0.0:
            by_f[f] = r["closed"].bound_nm
    amp = math.radians(C.PAPER_BACKDRIVE_AMPLITUDE_DEG)
    rows = ", ".join(f"{v:.2f} Nm at {f:g} Hz" for f, v in sorted(by_f.items()))
    inertial = ", ".join(f"{link_j * amp * (2 * math.pi * f) ** 2:.2f} Nm at {f:g} Hz" for f in sorted(by_f))
    return (
        f"Closed-loop error bounds at T_sp = 0: {rows}. The link's own inertia after the sensing point "
        f"({link_j:.3g} kg m^2, rdht/twin/params.py) needs J A (2 pi f)^2 = {inertial} to follow the "
        f"+/- {C.PAPER_BACKDRIVE_AMPLITUDE_DEG:g} deg motion, torque no pressure-fed loop can remove."
        + _largest_over_setpoints(res)
    )


def _largest_over_setpoints(res: Results) -> str:
    """Which run the table's per-frequency bounds come from, where a frequency has several
    setpoints (the table takes the largest, the sentence before it the T_sp = 0 run)."""
    parts = []
    for f in sorted({f for _, f in res.fig8}):
        runs = {tsp: r for (tsp, ff), r in res.fig8.items() if ff == f}
        if len(runs) < 2:
            continue
        setpoints = ", ".join(f"{k:g}" for k in sorted(runs))
        largest = []
        for mode in ("closed", "open"):
            tsp = max(runs, key=lambda k, mode=mode: runs[k][mode].bound_nm)
            largest.append(f"{mode} loop {runs[tsp][mode].bound_nm:.2f} Nm, at T_sp = {tsp:g} Nm")
        parts.append(
            f" The table's bounds at {f:g} Hz are the largest over T_sp = {setpoints} Nm: {'; '.join(largest)}."
        )
    return "".join(parts)
