"""The comparisons with the paper, as one declarative table evaluated by one loop.

Each :class:`Comparison` names a quantity, the paper's value (a number from
:mod:`rdht.model.constants`, or the paper's words where it gives none), an extractor that reads
the reproduced value from the run's :class:`Results`, a rule, and the reason for the rule's
tolerance. Where the reference is a theoretical value (the target G_t of (8)) rather than a
measurement of the paper, the comparison says so and the report labels it "theory".

Tolerances come from two places only, and each says which:
- the paper's reading precision: half a unit of the last printed digit for numbers in the
  text; a quarter of the tick spacing for values read off a figure (the axes are listed in
  :data:`PAPER_TICKS`);
- the uncertainty of the measurement on the twin (seed spread, grid resolution), or the
  scatter of the paper's own Table I about the laws the paper states for it.
None is set from the reproduced value.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from rdht.model import constants as C
from rdht.paper import experiments as X
from rdht.twin.checks import STIFFNESS_TOLERANCE
from rdht.twin.params import TransmissionParams

# ---------------------------------------------------------------------------------------------
# reading precision of the paper
# ---------------------------------------------------------------------------------------------

# Tick spacing of the paper's axes, as printed (paper, figs. 3, 5-9).
PAPER_TICKS = {
    "fig3 magnitude": 2.0,  # 0 2 4 6 (abs)
    "fig5 magnitude, inset": 0.5,  # 0.5 1 1.5 (abs), 3-30 Hz
    "fig6 torque": 0.2,  # 0 0.2 ... 1.4 (Nm), the step responses
    "fig7 magnitude": 0.5,  # 0 0.5 1 (abs)
    "fig8 torque error": 0.2,  # -0.6 ... 0.6 (Nm)
    "fig9 torque per amplitude": 0.5,  # ticks of 1 Nm at A = 2 Nm, of 2 Nm at A = 4 Nm
}


def read(axis: str) -> float:
    """Reading precision of a value read off the paper's ``axis``: a quarter tick."""
    return PAPER_TICKS[axis] / 4.0


SAMPLE_MS = C.SAMPLE_PERIOD_S * 1e3


def _table_i_scatter() -> dict[str, float]:
    """How far the paper's Table I departs from the laws the paper states for it: the delay is
    "a constant software contribution and a physical component" (linear in L), the resonance
    falls with the hose's compliance (1/w^2 linear in L), the damping has no stated trend. The
    residual standard deviation (1 degree of freedom for the linear laws) estimates the
    identification scatter of the bench itself."""
    lengths = sorted(C.TABLE_I)
    x = np.array(lengths, float)
    w, z, d = (np.array([C.TABLE_I[k][i] for k in lengths]) for i in range(3))

    def resid_sd(y):
        fit = np.polyval(np.polyfit(x, y, 1), x)
        return float(np.sqrt(np.sum((y - fit) ** 2) / (y.size - 2)))

    inv_w2 = 1.0 / w**2
    return {
        "w_rel": 0.5 * resid_sd(inv_w2) / float(np.mean(inv_w2)),  # d(1/w^2)/(1/w^2) = -2 dw/w
        "zeta_rel": float(np.std(z, ddof=1) / np.mean(z)),
        "tau_ms": resid_sd(d),
    }


SCATTER = _table_i_scatter()
TOL_W_REL = 2.0 * SCATTER["w_rel"]
TOL_ZETA_REL = 2.0 * SCATTER["zeta_rel"]
TOL_TAU_MS = 2.0 * SCATTER["tau_ms"]

# ---------------------------------------------------------------------------------------------
# rules
# ---------------------------------------------------------------------------------------------


def _value(b, res) -> float:
    return float(b(res)) if callable(b) else float(b)


def _g(v: float) -> str:
    return f"{v:.3g}"


@dataclass(frozen=True)
class Near:
    """|reproduced - reference| <= tol (tol relative to the reference when ``relative``)."""

    tol: float | Callable
    relative: bool = False

    def check(self, v, ref, res) -> bool:
        """Whether the reproduced ``v`` is within the tolerance of the reference ``ref``."""
        tol = _value(self.tol, res)
        return abs(v - ref) <= (tol * abs(ref) if self.relative else tol)

    def describe(self, res, unit="") -> str:
        """The tolerance in words, for the report's tolerance column."""
        tol = _value(self.tol, res)
        return f"+/- {100 * tol:.3g} %" if self.relative else f"+/- {_g(tol)}{(' ' + unit) if unit else ''}"


@dataclass(frozen=True)
class AtMost:
    """reproduced <= bound (a number, or Results -> number)."""

    bound: float | Callable

    def check(self, v, ref, res) -> bool:
        """Whether ``v`` is at most the bound."""
        return v <= _value(self.bound, res)

    def describe(self, res, unit="") -> str:
        """The requirement in words, for the report's tolerance column."""
        return f"<= {_g(_value(self.bound, res))}{(' ' + unit) if unit else ''}"


@dataclass(frozen=True)
class AtLeast:
    """reproduced >= bound (a number, or Results -> number)."""

    bound: float | Callable

    def check(self, v, ref, res) -> bool:
        """Whether ``v`` is at least the bound."""
        return v >= _value(self.bound, res)

    def describe(self, res, unit="") -> str:
        """The requirement in words, for the report's tolerance column."""
        return f">= {_g(_value(self.bound, res))}{(' ' + unit) if unit else ''}"


@dataclass(frozen=True)
class Between:
    """lo <= reproduced <= hi."""

    lo: float
    hi: float

    def check(self, v, ref, res) -> bool:
        """Whether ``v`` lies in the interval."""
        return self.lo <= v <= self.hi

    def describe(self, res, unit="") -> str:
        """The requirement in words, for the report's tolerance column."""
        return f"{_g(self.lo)} to {_g(self.hi)}{(' ' + unit) if unit else ''}"


@dataclass(frozen=True)
class CoveredBySpread:
    """The paper's value lies within the range of the reproduced values over seeds, widened
    by ``margin`` (the paper's one record is one draw of its noise)."""

    values: Callable[[object], tuple]
    margin: float

    def check(self, v, ref, res) -> bool:
        """Whether the paper's ``ref`` lies in the seeds' range widened by the margin."""
        vals = [x for x in self.values(res) if math.isfinite(x)]
        return bool(vals) and min(vals) - self.margin <= ref <= max(vals) + self.margin

    def describe(self, res, unit="") -> str:
        """The requirement in words, for the report's tolerance column."""
        vals = [x for x in self.values(res) if math.isfinite(x)]
        rng = f"{_g(min(vals))}-{_g(max(vals))}" if vals else "n/a"
        return f"paper inside the twin's {len(self.values(res))}-seed range {rng} +/- {_g(self.margin)}"


# ---------------------------------------------------------------------------------------------
# the table
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Comparison:
    """One comparison with the paper: what is compared (``extract`` reads it from the run's
    Results), the paper's number or words, the rule with its reason, and the physical cause
    where the twin differs."""

    section: str
    quantity: str
    unit: str
    paper: float | str  # the paper's number, or its words where it prints none
    extract: Callable = field(repr=False)  # Results -> reproduced value
    rule: object = None
    reason: str = ""  # why the tolerance is what it is, one line
    theory: Callable | None = field(default=None, repr=False)  # Results -> G_t's value
    implied: float | None = None  # the number the paper's words stand for ("restored": 1)
    # the physical reason the twin differs, when it does: what the twin does not model, or what
    # the paper's measurement includes (text, or Results -> text for numbers from the run)
    cause: str | Callable = field(default="", repr=False)

    def cause_text(self, res) -> str:
        """The cause as text for the run ``res`` (a callable cause reads the run's numbers)."""
        return str(self.cause(res)) if callable(self.cause) else self.cause

    def reference(self, res) -> float:
        """What the reproduced value is held against: G_t's value (theory), else the paper's
        number, else the number its words stand for (NaN when none)."""
        if self.theory is not None:
            return float(self.theory(res))
        if isinstance(self.paper, (int, float)):
            return float(self.paper)
        return math.nan if self.implied is None else float(self.implied)


@dataclass(frozen=True)
class Verdict:
    """A comparison evaluated on one run: the reproduced value, its reference, whether it passed,
    the tolerance in words and, when it did not, the cause."""

    comparison: Comparison
    reproduced: float
    reference: float
    passed: bool
    tolerance: str
    cause: str = ""  # why it differs (empty when it passes)

    @property
    def paper_text(self) -> str:
        """The paper column: the paper's number or words; a theoretical reference is labelled."""
        c = self.comparison
        p = c.paper if isinstance(c.paper, str) else f"{c.paper:.5g}"
        if c.theory is not None:
            return f"{p}; G_t (theory): {self.reference:.4g}"
        return p

    def as_dict(self) -> dict:
        """The verdict as metrics.json stores it."""
        c = self.comparison
        return {
            "section": c.section,
            "quantity": c.quantity + (f" ({c.unit})" if c.unit else ""),
            "paper": c.paper if c.theory is None else self.paper_text,
            "reference": self.reference,
            "reference_kind": "theory" if c.theory is not None else "paper",
            "reproduced": self.reproduced,
            "tolerance": self.tolerance,
            "reason": c.reason,
            "pass": bool(self.passed),
            "cause": None if self.passed else (self.cause or NO_CAUSE),
        }


def evaluate(res, table=None) -> tuple[Verdict, ...]:
    """Every comparison of ``table`` (default :func:`table`) on the run's results."""
    out = []
    for c in table if table is not None else TABLE:
        v = float(c.extract(res))
        ref = c.reference(res)
        ok = math.isfinite(v) and bool(c.rule.check(v, ref, res))
        out.append(Verdict(c, v, ref, ok, c.rule.describe(res, c.unit), "" if ok else c.cause_text(res)))
    return tuple(out)


HOSES = tuple(sorted(C.TABLE_I))  # the hose lengths of Table I, cm
NO_CAUSE = "not identified: no physical reason has been found in the twin or the paper"
R_TABLE_W = (
    f"twice the scatter of the paper's own w about 1/w^2 linear in L (compliance growing with the "
    f"hose): {100 * SCATTER['w_rel']:.2g} %"
)
R_TABLE_Z = (
    f"twice the scatter of the paper's three zeta values, which show no trend in L: {100 * SCATTER['zeta_rel']:.2g} %"
)
R_TABLE_T = (
    f"twice the scatter of the paper's delays about 'constant + linear in L', the law it states: "
    f"{SCATTER['tau_ms']:.2g} ms"
)
R_FIG3 = "a quarter of fig. 3's magnitude tick (2): curves closer than that look like one"
R_INSET = "a quarter of the magnitude tick (0.5) of fig. 5's inset, where the paper reads the match"
R_FIG6 = "a quarter of fig. 6's torque tick (0.2 Nm) on a 1 Nm step: the closeness the figure shows"
R_FIG7 = "a quarter of fig. 7's magnitude tick (0.5)"
R_FIG8 = "half the last printed digit of the paper's value, also a quarter of fig. 8's 0.2 Nm tick"
R_FIG9 = "a quarter of fig. 9's torque tick relative to the amplitude (1 Nm at 2 Nm, 2 Nm at 4 Nm)"
R_VIB = (
    "a quarter of fig. 6's torque tick (0.2 Nm): an oscillation smaller than that would not show on the "
    "paper's torque plots"
)
_VB = "in {:g}-{:g} Hz".format(*X.VIBRATION_BAND_HZ)


def _row(res, cm):
    return res.table1[cm]


# Table I's columns (w in Hz, zeta, tau in ms) read off a fitted plant, in the paper's order
_TABLE_I_FIELDS = (
    lambda plant: plant.freq_hz,
    lambda plant: plant.zeta,
    lambda plant: plant.delay_s * 1e3,
)


def _gain(key):
    return lambda r: next(g for g in r.gains if g["hose_cm"] == 150)[key]


def _bounds_at(res, f_hz, mode):
    return max(v[mode].bound_nm for k, v in res.fig8.items() if k[1] == f_hz)


# ---------------------------------------------------------------------------------------------
# why the twin differs where it does (each names a physical reason; numbers from the run)
# ---------------------------------------------------------------------------------------------
def _cause_second_peak_p(r) -> str:
    o, t = r.config.params.output, r.config.params.transmission
    k_rot = o.load_cell_stiffness_n_m * o.lever_m**2
    j = o.link_inertia_kg_m2
    f_link = math.sqrt(k_rot / j) / (2 * math.pi)
    bench = TransmissionParams()
    return (
        f"the mode above 80 Hz is the link's inertia ({j:.3g} kg m^2) on the load cell's spring ({k_rot:.0f} Nm/rad "
        f"at the lever; {f_link:.0f} Hz on its own, {100 * o.link_mode_damping_ratio:.1f} % of critical damping from its bolted joints, "
        "rdht/twin/params.py), which the pressure sensors see through the output pistons' motion; the longer the "
        "hose, the nearer the line's next fluid-column mode comes to it and the more it lifts |P_p| in 80-100 Hz. "
        "The hose's friction barely damps it; what damps it is the hose wall's viscoelastic loss, whose loss factor "
        f"at {f_link:.0f} Hz is {t.hose_wall_loss_factor(f_link):.2f} in this twin (loss time "
        f"{1e3 * t.hose_wall_loss_s:.2g} ms, relaxation {1e3 * t.hose_wall_relaxation_s:.2g} ms) against "
        f"{bench.hose_wall_loss_factor(f_link):.2f} for the paper bench's standard-linear-solid wall "
        f"({1e3 * bench.hose_wall_loss_s:.2g} ms / {1e3 * bench.hose_wall_relaxation_s:.2g} ms, rdht/twin/params.py). "
        "A lighter link (above the 0-100 Hz "
        "chirp) would lower the excess too, but then the robust certificate from that "
        "chirp would no longer bound the twin's onset (studies/second_resonance.py)"
    )


def _cause_settling(r) -> str:
    p = r.design_plant
    band = r.settling.band
    t_model = math.log(1.0 / band) / (p.zeta * 2 * math.pi * p.freq_hz)
    t_g = r.fig5.cases["smith"].metrics.target_settling_time_s
    return (
        f"the twin's open loop settles as its identified damping says (zeta {p.zeta:.3f} at {p.freq_hz:.1f} Hz: "
        f"ln(1/{band:g}) / (zeta w) = {1e3 * t_model:.0f} ms to {100 * band:.0f} %), and the closed loop cannot beat "
        f"G_t ({1e3 * t_g:.0f} ms to 2 %); the paper's 95 % needs an open loop about 20x slower than its closed "
        "loop, i.e. a 1 Nm step on its bench ringing longer than its own Table I damping implies (an "
        "amplitude-dependent damping of the bench that neither the paper's model nor the twin has)"
    )


CAUSE_BANDWIDTH = (
    "the design model (2) is not the twin: the twin's distributed line, friction and link mode make "
    "|T_p/T_sp| depart from G_t near w_t by more than the tolerance, which is only the FRF grid's half step "
    "(the paper too notes an inexact pole-zero cancellation)"
)


def _cause_vibration(r) -> str:
    v = r.fig6.vibration[30.0].output
    return (
        "the twin's loop is still stable at w_t = 30 Hz (its onset in the w_t sweep of 'Beyond the paper' lies "
        f"higher; its largest line is {1e3 * v.peak_amplitude:.1f} mNm at {v.peak_hz:.0f} Hz, the link's mode on the "
        "load cell): the bench has more phase lag near its second resonance than the twin models (the twin's drive is "
        "a first-order 0.2 ms current loop and its delay a constant; the drive's higher-order dynamics and delay "
        "jitter are not modelled; a sensor filter is not it: with Table I's delay held, a lag of 0.2-1 ms gives "
        f"less phase lag at {v.peak_hz:.0f} Hz, not more)"
    )


def _cause_posture_tp(r) -> str:
    tips = ", ".join(f"{k}: {X.hand_on_load_cell_hz(r.config.params, k):.0f} Hz" for k in (1, 2, 3))
    return (
        "the hands of rdht/twin/human.py are literature impedances, not the paper's subject: the handle and the "
        f"hand's mass resonate on the load cell's spring (postures {tips}) below the plant's resonance, so the "
        "loaded plant's resonance moves from the clamped one the controller cancels, and |T_p/T_sp| differs from "
        "the clamped loop's near 25-35 Hz by more than a quarter tick; the lighter the hand's mass, the more"
    )


CAUSE_POSTURE_PO = (
    "the hand's assumed impedance (rdht/twin/human.py, literature values, not the paper's subject) sets how "
    "far the link moves against it, and so how much of T_p the link's inertia and the friction after the "
    "sensing point take before the load cell: the twin's hands let the link move too little for that share "
    "to bring |P_o| visibly below 1"
)


def _cause_backdrive(r) -> str:
    p = r.config.params
    t, o = p.transmission, p.output
    after = t.output_coulomb_friction_nm + o.bearing_coulomb_friction_nm
    amp = math.radians(C.PAPER_BACKDRIVE_AMPLITUDE_DEG)
    inertial = o.link_inertia_kg_m2 * amp * (2 * math.pi * 1.0) ** 2
    return (
        f"torque between the pressure sensors and the load cell, which a loop on T_p cannot remove: the output "
        f"side's Coulomb friction ({after:.2f} Nm, growing {100 * t.output_friction_per_nm:.0f} %/Nm with the "
        f"transmitted torque; rdht/twin/params.py) and the link's inertia ({o.link_inertia_kg_m2:.3g} kg m^2, inside "
        f"its geometric range: {inertial:.2f} Nm at 1 Hz, +/- {C.PAPER_BACKDRIVE_AMPLITUDE_DEG:g} deg); and the loop's own "
        "T_p error where the input side's friction reverses with the motion (the paper's structure rejects a "
        "motor-side disturbance with the plant's own ringing); the paper's bench has less after its sensing point"
    )


def _cause_backdrive_open(r) -> str:
    p = r.config.params
    m, t, o = p.motor, p.transmission, p.output
    total = (
        m.coulomb_friction_nm
        + t.input_coulomb_friction_nm
        + t.output_coulomb_friction_nm
        + o.bearing_coulomb_friction_nm
    )
    return (
        f"the twin's friction on both sides ({total:.2f} Nm of Coulomb friction at no load, growing with the torque "
        "at the output) differs from the bench's: the open loop feels all of it"
    )


TABLE: tuple[Comparison, ...] = (
    # ---- Table I and fig. 3 ----------------------------------------------------------------
    *(
        c
        for cm in HOSES
        for c in (
            *(
                Comparison(
                    "table1",
                    f"{name}, L = {cm} cm",
                    unit,
                    C.TABLE_I[cm][i],
                    lambda r, cm=cm, i=i: _TABLE_I_FIELDS[i](_row(r, cm).fit_paper.plant),
                    rule,
                    reason,
                )
                for i, (name, unit, rule, reason) in enumerate(
                    (
                        ("w", "Hz", Near(TOL_W_REL, relative=True), R_TABLE_W),
                        ("zeta", "", Near(TOL_ZETA_REL, relative=True), R_TABLE_Z),
                        ("tau", "ms", Near(TOL_TAU_MS), R_TABLE_T),
                    )
                )
            ),
            Comparison(
                "fig3",
                f"family spread of |P_p| below 60 Hz, L = {cm} cm",
                "abs",
                "curves overlap",
                lambda r, cm=cm: _row(r, cm).spread_abs_to_60_hz,
                AtMost(read("fig3 magnitude")),
                R_FIG3,
            ),
            *(
                Comparison(
                    "fig3",
                    f"{what}, L = {cm} cm",
                    "abs",
                    words,
                    lambda r, cm=cm, peak=peak: getattr(_row(r, cm), peak).excess_abs,
                    rule(read("fig3 magnitude")),
                    R_FIG3,
                    cause=cause,
                )
                for what, words, peak, rule, cause in (
                    (
                        "second resonance: |P_o| above the model at its 80-100 Hz peak",
                        "visible",
                        "second_peak_o",
                        AtLeast,
                        "",
                    ),
                    (
                        "same band: |P_p| above the model",
                        "hardly visible",
                        "second_peak_p",
                        AtMost,
                        _cause_second_peak_p,
                    ),
                )
            ),
        )
    ),
    # ---- gains of (7) -------------------------------------------------------------------------
    Comparison(
        "gains",
        "kb_p, L = 150 cm",
        "",
        C.PAPER_PRINTED_GAINS_150["kb_p"],
        _gain("kb_p"),
        Near(TOL_ZETA_REL + TOL_W_REL + 0.00005 / C.PAPER_PRINTED_GAINS_150["kb_p"], relative=True),
        "(7): kb_p ~ zeta/w, so Table I's zeta and w tolerances add; plus half the printed digit",
    ),
    Comparison(
        "gains",
        "kb_i, L = 150 cm",
        "1/s",
        C.PAPER_PRINTED_GAINS_150["kb_i"],
        _gain("kb_i"),
        Near(0.005),
        "depends on the target only: half the printed last digit (111.07)",
    ),
    Comparison(
        "gains",
        "kb_d, L = 150 cm",
        "s",
        C.PAPER_PRINTED_GAINS_150["kb_d"],
        _gain("kb_d"),
        Near(2 * TOL_W_REL + 0.00005 / C.PAPER_PRINTED_GAINS_150["kb_d"], relative=True),
        "(7): kb_d ~ 1/w^2, twice Table I's w tolerance; plus half the printed digit (0.0027)",
    ),
    Comparison(
        "gains",
        "T_f, L = 150 cm",
        "s",
        C.PAPER_PRINTED_GAINS_150["tf_s"],
        _gain("tf_s"),
        Near(0.00005),
        "depends on the target only: half the printed last digit (0.0045)",
    ),
    # ---- static checks (sec. II) ------------------------------------------------------------------
    Comparison(
        "static",
        "accuracy of the pressure torque vs the load cell, of 20 Nm",
        "%",
        100 * C.TORQUE_ESTIMATE_ACCURACY_FRACTION,
        lambda r: 100 * r.static.accuracy_fraction_of_max,
        Between(0.5, 1.5),
        "'in the range of 1 %', one printed digit: 0.5-1.5 %",
    ),
    Comparison(
        "static",
        "quasi-static stiffness motor -> output",
        "Nm/rad",
        C.MEASURED_STIFFNESS_NM_PER_RAD,
        lambda r: r.static.stiffness_nm_per_rad,
        Near(STIFFNESS_TOLERANCE, relative=True),
        "the twin's own check (rdht.twin.checks.STIFFNESS_TOLERANCE): its calibration residual and the slow "
        "sweep's friction and pressure nonlinearity; the paper gives no uncertainty",
    ),
    # ---- fig. 5 ------------------------------------------------------------------------------------
    Comparison(
        "fig5",
        "settling time reduction, open -> closed loop (median over seeds)",
        "%",
        C.PAPER_SETTLING_REDUCTION_PERCENT,
        lambda r: float(np.median(r.settling.reduction_percent)),
        CoveredBySpread(lambda r: r.settling.reduction_percent, 0.5),
        "the paper's one noisy step is one draw: its 95 % (printed to 1 %) must fall in the twin's spread",
        cause=_cause_settling,
    ),
    Comparison(
        "fig5",
        "closed-loop -3 dB bandwidth with predictor",
        "Hz",
        "close to the open-loop w",
        lambda r: r.fig5.cases["smith"].metrics.bandwidth_hz,
        Near(0.5 * (10 ** (1 / 60) - 1), relative=True),
        "half a step of the FRF's 60-per-decade grid: the resolution of the -3 dB crossing",
        theory=lambda r: r.fig5.cases["smith"].metrics.target_bandwidth_hz,
        cause=CAUSE_BANDWIDTH,
    ),
    Comparison(
        "fig5",
        "largest | |T_p/T_sp| - |G_t| | over 1-25 Hz, with predictor",
        "abs",
        "close match up to 25 Hz",
        lambda r: r.fig5.cases["smith"].metrics.max_abs_dev_to_25_hz,
        AtMost(read("fig5 magnitude, inset")),
        R_INSET,
    ),
    Comparison(
        "fig5",
        "peak |T_p/T_sp| at 20-45 Hz, with predictor",
        "abs",
        "no overshoot at the resonance",
        lambda r: r.fig5.cases["smith"].metrics.peak_abs_20_45_hz,
        AtMost(1.0 + read("fig5 magnitude, inset")),
        R_INSET,
    ),
    Comparison(
        "fig5",
        "peak at 20-45 Hz without minus with predictor",
        "abs",
        "resonance removed by the predictor",
        lambda r: r.fig5.cases["no_smith"].metrics.peak_abs_20_45_hz - r.fig5.cases["smith"].metrics.peak_abs_20_45_hz,
        AtLeast(read("fig5 magnitude, inset")),
        R_INSET,
    ),
    Comparison(
        "fig5",
        "step overshoot with predictor (mean of fig. 5's noisy 1 Nm steps)",
        "%",
        "close to G_t",
        lambda r: r.fig5.cases["smith"].metrics.overshoot_percent,
        Near(100 * read("fig6 torque")),
        R_FIG6,
        theory=lambda r: r.fig5.cases["smith"].metrics.target_overshoot_percent,
    ),
    Comparison(
        "fig5",
        "time delay of the step, closed minus open loop",
        "ms",
        "the same time delay",
        lambda r: 1e3 * (r.fig5.cases["smith"].metrics.dead_time_s - r.fig5.cases["open"].metrics.dead_time_s),
        Near(0.5 * SAMPLE_MS),
        "half a sample: fig. 5 marks the samples (circles) the paper reads it from",
        implied=0.0,
    ),
    # ---- fig. 6 ------------------------------------------------------------------------------------
    *(
        Comparison(
            "fig6",
            f"step overshoot, {name.format(v)}",
            "%",
            "close to G_t",
            lambda r, kind=kind, v=v: getattr(r.fig6, kind)[v].metrics.overshoot_percent,
            Near(100 * read("fig6 torque")),
            R_FIG6,
            theory=lambda r, kind=kind, v=v: getattr(r.fig6, kind)[v].metrics.target_overshoot_percent,
        )
        for kind, name, values in (("freq", "w_t = {:g} Hz", X.FREQ_SWEEP_HZ), ("zeta", "xi_t = {:.2f}", X.ZETA_SWEEP))
        for v in values
    ),
    *(
        Comparison(
            "fig6",
            f"vibration of T_o in a steady hold, largest line {_VB}, w_t = {wt:g} Hz",
            "Nm",
            words,
            lambda r, wt=wt: r.fig6.vibration[wt].output.peak_amplitude,
            rule(read("fig6 torque")),
            R_VIB,
            cause=_cause_vibration if wt == 30.0 else "",
        )
        for wt, words, rule in ((25.0, "none", AtMost), (30.0, "some vibrations occur", AtLeast))
    ),
    # ---- fig. 7 ------------------------------------------------------------------------------------
    *(
        c
        for k in (1, 2, 3)
        for c in (
            Comparison(
                "fig7",
                f"largest | |T_p/T_sp| - clamped | over 1-100 Hz, posture {k}",
                "abs",
                "pressure tracking almost unaffected",
                lambda r, k=k: r.fig7.postures[k].max_abs_dev_from_clamped,
                AtMost(read("fig7 magnitude")),
                R_FIG7 + ", against the same loop clamped (fig. 5)",
                cause=_cause_posture_tp,
            ),
            Comparison(
                "fig7",
                f"|P_o| at 1-5 Hz, posture {k}",
                "abs",
                "< 1" if k < 3 else "close to 1",
                lambda r, k=k: r.fig7.postures[k].p_o_low_freq_abs,
                AtMost(1.0 - read("fig7 magnitude")) if k < 3 else Near(read("fig7 magnitude")),
                R_FIG7 + (": visibly below 1" if k < 3 else ""),
                implied=None if k < 3 else 1.0,
                cause=CAUSE_POSTURE_PO,
            ),
        )
    ),
    # ---- fig. 8 ------------------------------------------------------------------------------------
    Comparison(
        "fig8",
        "closed-loop torque error bound, f = 0.25 Hz",
        "Nm",
        C.PAPER_BACKDRIVE_CLOSED_LOOP_NM,
        lambda r: _bounds_at(r, 0.25, "closed"),
        Near(0.05),
        R_FIG8,
        cause=_cause_backdrive,
    ),
    Comparison(
        "fig8",
        "open-loop torque error bound, f = 0.25 Hz",
        "Nm",
        C.PAPER_BACKDRIVE_OPEN_LOOP_NM,
        lambda r: _bounds_at(r, 0.25, "open"),
        Near(0.05),
        R_FIG8,
        cause=_cause_backdrive_open,
    ),
    Comparison(
        "fig8",
        "open / closed bound, f = 0.25 Hz",
        "",
        C.PAPER_BACKDRIVE_RATIO,
        lambda r: _bounds_at(r, 0.25, "open") / _bounds_at(r, 0.25, "closed"),
        Near(0.5),
        "half the last printed digit of the paper's '~3'",
    ),
    Comparison(
        "fig8",
        "closed-loop bound over all cases (0.25-1 Hz)",
        "Nm",
        C.PAPER_BACKDRIVE_CLOSED_LOOP_NM,
        lambda r: max(v["closed"].bound_nm for v in r.fig8.values()),
        Near(0.05),
        R_FIG8 + " ('in all of the considered cases')",
        cause=_cause_backdrive,
    ),
    # ---- fig. 9 ------------------------------------------------------------------------------------
    *(
        c
        for key in X.SINE_CASES
        for c in (
            Comparison(
                "fig9",
                f"closed-loop amplitude T_o / T_sp, A = {key[0]:g} Nm, f = {key[1]:g} Hz",
                "",
                "desired amplitude restored",
                lambda r, key=key: r.fig9[key].closed.amplitude_ratio,
                Near(read("fig9 torque per amplitude")),
                R_FIG9,
                implied=1.0,
            ),
            Comparison(
                "fig9",
                f"closed minus open-loop amplitude, A = {key[0]:g} Nm, f = {key[1]:g} Hz",
                "",
                "open loop below closed loop",
                lambda r, key=key: r.fig9[key].closed.amplitude_ratio - r.fig9[key].open.amplitude_ratio,
                AtLeast(0.0),
                "any positive difference agrees: the paper gives no open-loop amplitude",
            ),
        )
    ),
    Comparison(
        "fig9",
        "closed-loop amplitude error at 4 Nm minus at 2 Nm (0.5 Hz)",
        "",
        "does not grow",
        lambda r: (
            abs(1 - r.fig9[(4.0, 0.5)].closed.amplitude_ratio) - abs(1 - r.fig9[(2.0, 0.5)].closed.amplitude_ratio)
        ),
        AtMost(read("fig9 torque per amplitude")),
        R_FIG9,
    ),
)
