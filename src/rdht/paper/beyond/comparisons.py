"""The comparisons beyond the paper: the fastest target predicted from the chirp against the
twin's onset, and the filtered Smith predictor side by side with the paper's design. Each row
names what its two values are (the report's column heads) and the requirement it is held to;
every value is read from the runs of :mod:`rdht.paper.beyond.experiments`."""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass, fields

from rdht.paper.beyond.experiments import STRUCTURES, SWEEP_FREQS_HZ, Runs
from rdht.paper.beyond.text import hz_or_none

#: the default column heads: the paper's structure against the filtered one
SIDE_BY_SIDE = ("smith (the paper's design)", "filtered_smith")
#: the column heads of a structure's step against the target it is designed for
AGAINST_TARGET = ("G_t (the target)", "the structure on the twin")


@dataclass(frozen=True)
class Row:
    """One comparison beyond the paper.

    Parameters
    ----------
    section : str
        Key of the subsection it is tabled in.
    quantity : str
        What is compared, with its unit in parentheses when it has one.
    paper, reproduced : object
        The two values compared (named by ``columns``; ``paper`` is the paper's words or
        number only where ``columns`` says so).
    tolerance : str
        The requirement, in words.
    passed : bool
        Whether the requirement is met.
    columns : tuple of str
        What ``paper`` and ``reproduced`` are: the table's column heads.
    """

    section: str
    quantity: str
    paper: object
    reproduced: object
    tolerance: str
    passed: bool
    columns: tuple = SIDE_BY_SIDE

    def as_dict(self) -> dict:
        """The row as metrics.json stores it (``pass`` for ``passed``, columns as a list)."""
        out = {("pass" if f.name == "passed" else f.name): getattr(self, f.name) for f in fields(self)}
        out["pass"], out["columns"] = bool(self.passed), list(self.columns)
        return out


def _row(section, quantity, a, b, tolerance, ok, unit="", columns=SIDE_BY_SIDE) -> Row:
    return Row(section, quantity + (f" ({unit})" if unit else ""), a, b, tolerance, bool(ok), tuple(columns))


def table(runs: Runs) -> list[Row]:
    """Every comparison of ``runs``, in the report's order."""
    return [*_prediction(runs), *_disturbance(runs), *_costs(runs)]


def _prediction(runs: Runs) -> list[Row]:
    """The predicted maximum target of each structure against the twin's onset."""
    cert = runs.certificate
    rows = []
    for st in STRUCTURES:
        pred = cert.design(st).max_target.max_target_freq_hz
        s = runs.sweeps[st]
        onset = s.onset_hz if math.isfinite(s.onset_hz) else float(SWEEP_FREQS_HZ[-1])
        rows.append(
            _row(
                "beyond_robust",
                f"{st}: predicted max w_t from the twin's chirp (safety "
                f"{cert.safety:g}) <= twin onset {hz_or_none(s.onset_hz)}",
                "25 Hz fine, 30 Hz vibrates",
                pred,
                "<= onset",
                math.isfinite(pred) and pred <= onset,
                "Hz",
                columns=("the paper", "predicted max w_t"),
            )
        )
    return rows


def _disturbance(runs: Runs) -> list[Row]:
    """The filtered predictor's disturbance rejection on the design model and on the twin, and
    both structures' setpoint steps against G_t."""
    rs, rf = runs.robustness["smith"], runs.robustness["filtered_smith"]
    dist = runs.disturbance
    sm, fs = dist[("smith", "motor")], dist[("filtered_smith", "motor")]
    sl, fl = dist[("smith", "link")], dist[("filtered_smith", "link")]
    key = "beyond_disturbance"
    rows = [
        # the design target, on the design model the structures are designed from
        _row(
            key,
            "design model: 1 Nm input-disturbance step, 2 % settling, filtered_smith vs smith",
            rs["disturbance_settling_ms"],
            rf["disturbance_settling_ms"],
            ">= 3x faster",
            rs["disturbance_settling_ms"] >= 3 * rf["disturbance_settling_ms"],
            "ms",
        ),
        _row(
            key,
            "design model: least damping of the disturbance response's modes (plant poles cancelled)",
            rs["disturbance_least_damping"],
            rf["disturbance_least_damping"],
            ">= 0.5 (a double pair's roots: to 1e-4)",
            rf["disturbance_least_damping"] >= 0.5 - 1e-4,
        ),
        _row(
            key,
            "twin, 1 Nm motor torque step: 2 % settling, filtered_smith vs smith",
            sm["settling_s"] * 1e3,
            fs["settling_s"] * 1e3,
            ">= 3x faster",
            sm["settling_s"] >= 3 * fs["settling_s"],
            "ms",
        ),
        _row(
            key,
            f"twin, 1 Nm motor torque step: damping of the ringing above 0.1 % of the peak (smith at "
            f"{sm['ringing_hz']:.0f} Hz, filtered_smith "
            + ("none" if math.isnan(fs["ringing_hz"]) else f"at {fs['ringing_hz']:.0f} Hz")
            + ")",
            sm["ringing_zeta"],
            fs["ringing_zeta"],
            ">= 0.5 (none: fewer than 4 extrema above the floor)",
            math.isnan(fs["ringing_zeta"]) or fs["ringing_zeta"] >= 0.5,
        ),
    ]
    rows += [
        _row(
            key,
            f"1 Nm {where} torque step: RMS at the plant mode (0.7-1.3 x {runs.model.freq_hz:.1f} Hz) 50-300 ms after",
            a["plant_mode_residual_nm"],
            b["plant_mode_residual_nm"],
            "<= 1/3 of smith's",
            b["plant_mode_residual_nm"] <= a["plant_mode_residual_nm"] / 3.0,
            "Nm",
        )
        for where, a, b in (("motor", sm, fs), ("link", sl, fl))
    ]
    rows.append(
        _row(
            key,
            "1 Nm link torque step: 2 % settling, filtered_smith vs smith",
            sl["settling_s"] * 1e3,
            fl["settling_s"] * 1e3,
            "faster",
            sl["settling_s"] > fl["settling_s"],
            "ms",
        )
    )
    return rows + _setpoint(runs.setpoint)


def _setpoint(step: dict) -> list[Row]:
    """Each structure's noise-free setpoint step against G_t: overshoot and RMS deviation."""
    rows = []
    for st in STRUCTURES:
        over, rms = step[st]["overshoot_percent"], step[st]["rms_vs_target"]
        target = step["target_overshoot_percent"]
        rows += [
            _row(
                "beyond_disturbance",
                f"{st}: one 1 Nm setpoint step on the noise-free twin (not fig. 5's mean of noisy steps), overshoot",
                target,
                over,
                "+/- 1 point",
                abs(over - target) <= 1.0,
                "%",
                columns=AGAINST_TARGET,
            ),
            _row(
                "beyond_disturbance",
                f"{st}: the same step's RMS deviation from G_t",
                0.0,
                rms,
                "<= 0.003",
                rms <= 0.003,
                columns=AGAINST_TARGET,
            ),
        ]
    return rows


def _costs(runs: Runs) -> list[Row]:
    """What the filtered predictor costs against the paper's: delay and frequency robustness on
    the design model, backdriving and the postures on the twin; each "no worse"."""
    rob, back, post = runs.robustness, runs.backdrive, runs.postures
    key = "beyond_robustness"
    model_ms = runs.model.delay_s * 1e3
    # the filtered structure is no worse when it survives a delay at least as long, and as short
    rows = [
        _row(
            key,
            f"{label}, smith vs filtered_smith (model {model_ms:.2f} ms)",
            rob["smith"][k],
            rob["filtered_smith"][k],
            "no worse",
            no_worse(rob["filtered_smith"][k], rob["smith"][k]),
            "ms",
        )
        for k, label, no_worse in (
            ("delay_max_ms", "largest true delay survived", operator.ge),
            ("delay_min_ms", "smallest true delay survived", operator.le),
        )
    ]
    for sgn, sign in (("minus", "-"), ("plus", "+")):
        k = f"stable_freq_{sgn}_10"
        a, b = rob["smith"][k], rob["filtered_smith"][k]
        rows.append(_row(key, f"stable with w off by {sign}10 %", a, b, "no worse", b or not a))
    for f in (0.25, 1.0):
        a, b = back[("smith", f)]["bound_nm"], back[("filtered_smith", f)]["bound_nm"]
        rows.append(_row(key, f"backdrive +/-20 deg at {f:g} Hz: max |T_o - T_sp|", a, b, "no worse", b <= a, "Nm"))
    for k in (1, 2, 3):
        a = post[("smith", k)]["tracking_max_rel_dev_to_15_hz"]
        b = post[("filtered_smith", k)]["tracking_max_rel_dev_to_15_hz"]
        rows.append(_row(key, f"posture {k}: max |T_p/T_sp| deviation from G_t to 15 Hz", a, b, "no worse", b <= a))
    return rows
