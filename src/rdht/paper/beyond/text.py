"""The words of the report's "Beyond the paper" subsections: what each run measured and what it
means, every number read from the runs of :mod:`rdht.paper.beyond.experiments`."""

from __future__ import annotations

import math

from rdht.control import robust, structures
from rdht.paper.beyond.experiments import BACKDRIVE_CYCLES, CHIRP_S, HF_CUT_HZ, HF_FLOOR_NM, SWEEP_FREQS_HZ, W_T_HZ


def hz_or_none(x: float) -> str:
    """An onset in Hz, or that the sweep found none."""
    return "none in sweep" if not math.isfinite(x) else f"{x:.1f} Hz"


def _estimate(x: float, cert: robust.Certificate) -> str:
    """A point estimate of the onset, or that there is none below the search's top."""
    top = cert.designs[0].max_target.search_hz[1]
    if not math.isfinite(x) or x >= top:
        return f"none below {top:g} Hz"
    return f"{x:.1f} Hz"


def prediction_notes(runs) -> list[str]:
    """How the certificate predicts the fastest safe target, and the point estimates of the
    onset from the two chirps."""
    cert, wide = runs.certificate, runs.certificate_wide
    return [
        f"Prediction: the small-gain certificate max |T0 F| |dM| <= 1/{cert.safety:g}, with dM the design "
        f"model's multiplicative error on the twin's {CHIRP_S:g} s chirp and a {cert.error.sigmas:g}-sigma H1 "
        f"band, certifies the paper's structure up to w_t = "
        f"{hz_or_none(cert.design('smith').max_target.max_target_freq_hz)} "
        f"and the filtered one up to {hz_or_none(cert.design('filtered_smith').max_target.max_target_freq_hz)}. "
        "The point estimate (the measured complex error's Nyquist crossing) needs the error where the loop "
        "crosses: from a 0-200 Hz chirp it is smith "
        f"{_estimate(wide.design('smith').estimated_onset_hz, wide)}, filtered_smith "
        f"{_estimate(wide.design('filtered_smith').estimated_onset_hz, wide)} (from the 0-100 Hz chirp: "
        f"{_estimate(cert.design('smith').estimated_onset_hz, cert)} and "
        f"{_estimate(cert.design('filtered_smith').estimated_onset_hz, cert)})."
    ]


def sweep_notes(runs) -> list[str]:
    """The twin's onset rule, the onsets it found, and how they stand against the paper's bench."""
    s0, s1 = runs.sweeps["smith"], runs.sweeps["filtered_smith"]
    step = SWEEP_FREQS_HZ[1] - SWEEP_FREQS_HZ[0]
    return [
        f"Twin onset rule: sweep w_t in {step:g} Hz steps, clamped 1 Nm steps; the first w_t "
        f"whose settled command RMS above {HF_CUT_HZ:g} Hz exceeds {HF_FLOOR_NM:g} Nm after more than "
        f"doubling, or that saturates. Onsets: smith {hz_or_none(s0.onset_hz)}, filtered_smith "
        f"{hz_or_none(s1.onset_hz)}. " + _against_the_paper(s0.onset_hz)
    ]


def _against_the_paper(onset_hz: float) -> str:
    if math.isfinite(onset_hz) and onset_hz <= 35.0:
        return (
            f"Like the paper's bench (25 Hz fine, 30 Hz vibrating), the twin's paper-structure loop "
            f"loses stability at {onset_hz:.1f} Hz."
        )
    return (
        "The paper's bench vibrated at 30 Hz; this twin's paper-structure loop does not lose stability "
        f"{'below ' + format(onset_hz, '.1f') + ' Hz' if math.isfinite(onset_hz) else 'in the sweep'}: "
        "it lacks whatever unmodelled dynamics made the bench vibrate, and its certificate is "
        "correspondingly higher."
    )


def disturbance_notes(runs) -> list[str]:
    """The disturbance steps' peaks and settling on the design model and on the twin, what F
    does, and why the setpoint steps on the twin miss G_t."""
    dist = runs.disturbance
    sm, fs = dist[("smith", "motor")], dist[("filtered_smith", "motor")]
    sl, fl = dist[("smith", "link")], dist[("filtered_smith", "link")]
    rs, rf = runs.robustness["smith"], runs.robustness["filtered_smith"]
    return [
        f"Peaks of T_p for a 1 Nm step (noise-free twin, T_sp = 0): at the motor smith "
        f"{sm['peak_nm']:.2f} Nm, filtered_smith {fs['peak_nm']:.2f} Nm; at the link smith "
        f"{sl['peak_nm']:.2f} Nm, filtered_smith {fl['peak_nm']:.2f} Nm. The filtered predictor trades a "
        "higher first peak for the removal of the 0.08-damped ringing: F's zeros cancel the plant poles "
        f"in the disturbance response, F's poles are a double pair at {structures.FILTER_FREQ_RATIO:g} x the "
        f"plant's frequency with damping {structures.FILTER_ZETA:g}. On the design model the step settles "
        f"in {rf['disturbance_settling_ms']:.0f} ms against {rs['disturbance_settling_ms']:.0f} ms "
        f"({rs['disturbance_settling_ms'] / rf['disturbance_settling_ms']:.1f}x); on the twin, which is not "
        f"its fitted model, {fs['settling_s'] * 1e3:.0f} against {sm['settling_s'] * 1e3:.0f} ms "
        f"({sm['settling_s'] / fs['settling_s']:.1f}x): what is left there is the twin's mismatch to the "
        "model (a later, steeper onset through the hose line, its link's mode on the load cell), not the plant's mode.",
        "Setpoint steps: with the exact model (y = yd) F never acts and both structures give G_t "
        "exactly (tests/control/test_structures.py: overshoot within 1 point, RMS <= 0.003). On the twin the "
        "fitted model is not exact, so even the paper's structure misses those bounds, and F, which "
        "acts on y - yd, moves the filtered structure's step further from G_t.",
    ]


def cost_notes(runs) -> list[str]:
    """Why the filtered predictor tracks worse when the plant changes, and the delay ranges."""
    rs, rf = runs.robustness["smith"], runs.robustness["filtered_smith"]
    phase = rf["filter_phase_deg_1_10_20_hz"]
    return [
        "Both structures ran in the same runs, designed from the same model. Where they differ, "
        "the filtered predictor feeds the model error back through F, whose phase lag (about "
        f"{-phase[1]:.0f} deg at 10 Hz, {-phase[2]:.0f} "
        f"deg at 20 Hz for the {W_T_HZ:g} Hz design; it must lead at the plant's frequency and fall off above it) "
        "corrects a wrong model later than the unfiltered predictor: a hand on the link or a "
        "backdriving user changes the plant, and the tracking of T_sp suffers. The range of true "
        f"delays survived is wider: {rf['delay_min_ms']:.1f}-{rf['delay_max_ms']:.1f} ms against "
        f"{rs['delay_min_ms']:.1f}-{rs['delay_max_ms']:.1f} ms.",
        f"The backdrive rows are this section's own runs ({BACKDRIVE_CYCLES} cycles after a dropped first, "
        "T_sp = 0, their own noise streams), not fig. 8's: smith's bounds here and fig. 8's closed-loop bounds "
        "at T_sp = 0 are two measurements of the same loop.",
    ]
