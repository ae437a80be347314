"""The filtered Smith predictor: the paper's loop (3) with a filter F(z) on the model-error
path, designed analytically so that an input disturbance no longer rings at the plant's
open-loop damping, while the setpoint response G_t e^{-s tau} of (4) is left exactly as it is.

The paper's tuning (7) cancels the plant poles p, p* with the controller zeros. Setpoints
never excite them, but anything entering at the plant input does, and then rings at the
plant's own damping (a lightly damped pair): the Smith predictor feeds back only y - yd, which carries
the disturbance's full response through the slow plant poles. Filtering that feedback with
F(z) and choosing F's zeros so that the closed loop's disturbance response has zeros at p, p*
removes those modes from it.

Equations (sampled, z = e^{s dt}, q = 1/z; M0 the delay-free and Md the delayed ZOH model, P
the true plant, C the tuned PID of :func:`rdht.control.tuning.tune_discrete`, C M0 = K N0 /
((z-1)(z-a)) because C's numerator is K A(z), the model's denominator)::

    e  = r - (y0 + F(z) [y - yd]),      y0 = M0 u,  yd = Md u,  u = C e
    y  = P (u + d)

    setpoint:     y / r = P C / (1 + C M0)               (= T0 Md when P = Md: F is absent)
    disturbance:  y / d = P (1 - F Q),   Q = T0 Md / M0,  T0 = C M0 / (1 + C M0)
                        = K N0 / ((z-1)(z-a) + K N0)  (the sampled target, poles e^{s_t dt})

    F(z) = (b0 + b1 q + b2 q^2) / D(q)^2,  D(q) = 1 + a1 q + a2 q^2      (kernel: F1 F2 with
           F1 = (b0 + b1 q + b2 q^2) / D,  F2 = 1 / D)

    interpolation:  F(p) Q(p) = 1        (one complex condition: the disturbance response
                                          has zeros at the plant poles p, p*)
                    F(1) = 1             (with Q(1) = 1: no steady-state error of y to d,
                                          and the loop still integrates a model mismatch)
    F's poles:      a double pair e^{s_f dt}, s_f = w_f (-zeta_f +/- j sqrt(1 - zeta_f^2)),
                    w_f = FILTER_FREQ_RATIO w (the plant's frequency, default 1.2),
                    zeta_f = FILTER_ZETA (default 0.5)

The three conditions are linear in (b0, b1, b2): a 3x3 real system, solved exactly, from the
plant model and the PID alone (the target is implicit in them). The disturbance response is
then y/d = Nd S / (Tchar D^2): the plant poles are gone, and what is left decays with the
target's poles (xi_t) and F's (zeta_f = 0.5): a damping >= 0.5 instead of the plant's.
Robust stability against a multiplicative model error Delta = P / Md - 1 becomes
|Q F| |Delta| < 1 (the paper's loop: |Q| |Delta| < 1), which :mod:`rdht.control.robust`
evaluates per structure.

Why these poles. F(p) = 1 / Q(p) must undo the phase of the delay and of T0 at the plant
frequency, so F leads the model error there; above it F must fall off, because that is where
a fitted second-order model is wrong (a second mode, the hose line). A numerator of degree 2
over a double pole pair rolls off as q^-2 / q^-4, much faster than a single biquad with the
target's poles. The default pair (FILTER_FREQ_RATIO, FILTER_ZETA) is the one of the pairs
swept by ``studies/filter_poles.py`` whose loop survives the widest range of true delays on the
paper's plant; a lower zeta_f widens the delay range further but lets F's own poles ring below
the damping asked for. The rule was chosen on the paper's plant and target; on other plants it
can be less robust than the paper's loop, so :func:`choose_structure` (``structure="auto"``)
designs F's pair per plant from a grid and keeps the fastest-settling F that is no less robust
than smith, or smith (``studies/structure_auto.py`` compares them on random plants).

This module also holds the registry of structures (:data:`STRUCTURES`): each is a function
designing F for a plant and a PID, so a structure is a coefficient choice of the one set of
difference equations, never an ``if`` in them.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from rdht import _validate
from rdht._memo import cached_call
from rdht.control import margins
from rdht.control.filters import Biquad, ErrorFilter, filter_den_q, filter_num_q, filter_transfer
from rdht.control.loop import (
    LoopPolynomials,
    LoopTransfer,
    characteristic,
    disturbance_damping,
    disturbance_step,
    is_stable_with,
    loop_polynomials,
    loop_responses,
    loop_transfer,
    model_polynomials,
    pid_polynomials,
    plant_q,
    poles_z,
    q_transfer,
    stable_q,
)
from rdht.control.margins import Robustness
from rdht.control.tuning import DiscretePid, tune_discrete
from rdht.model.plant import DiscretePlant, PlantModel

#: the loop algebra and the F polynomials, importable from here as before they moved to
#: :mod:`rdht.control.loop` and :mod:`rdht.control.filters`
__all__ = [
    "AUTO_FREQ_RATIOS",
    "AUTO_ZETAS",
    "FILTER_FREQ_RATIO",
    "FILTER_ZETA",
    "STRUCTURES",
    "Biquad",
    "Candidate",
    "ErrorFilter",
    "FilteredSmithDesign",
    "LoopPolynomials",
    "LoopTransfer",
    "Robustness",
    "StructureChoice",
    "StructureSummary",
    "characteristic",
    "choose_structure",
    "design",
    "design_filter",
    "disturbance_damping",
    "disturbance_step",
    "filter_den_q",
    "filter_for",
    "filter_num_q",
    "filter_poles",
    "filter_transfer",
    "is_stable_with",
    "loop_polynomials",
    "loop_responses",
    "loop_transfer",
    "model_polynomials",
    "pid_polynomials",
    "plant_q",
    "poles_z",
    "q_transfer",
    "register_structure",
    "robustness",
    "stable_q",
    "summarize",
]

#: default w_f / w of F's double pole pair, w the plant's natural frequency (module docstring)
FILTER_FREQ_RATIO = 1.2
#: default damping of F's double pole pair: the least damping the disturbance response may have
FILTER_ZETA = 0.5

# ---------------------------------------------------------------------------------------------


def filter_poles(
    plant: PlantModel, dt_s: float, freq_ratio: float = FILTER_FREQ_RATIO, zeta: float = FILTER_ZETA
) -> tuple[float, float]:
    """(a1, a2) of D(q) = 1 + a1 q + a2 q^2, one of F's two identical pole pairs: the sampled
    pair e^{s_f dt} of frequency ``freq_ratio`` x the plant's and damping ``zeta``."""
    freq_ratio = _validate.positive("freq_ratio", freq_ratio)
    zeta = _validate.positive("zeta", zeta)
    if freq_ratio > 10.0 or zeta > 10.0:
        raise _validate.InputError(f"freq_ratio and zeta must be <= 10, got {freq_ratio!r} and {zeta!r}")
    w = 2.0 * math.pi * plant.freq_hz * freq_ratio
    if w * dt_s >= math.pi:
        raise _validate.InputError(
            f"F's pole pair at freq_ratio x {plant.freq_hz:g} Hz = {w / (2 * math.pi):g} Hz is at or above the "
            f"Nyquist frequency {0.5 / dt_s:g} Hz of dt = {dt_s:g} s: choose a lower freq_ratio"
        )
    if zeta < 1.0:
        s_f = complex(-zeta * w, w * math.sqrt(1.0 - zeta * zeta))
        r, th = math.exp(s_f.real * dt_s), s_f.imag * dt_s
        return -2.0 * r * math.cos(th), r * r
    root = math.sqrt(zeta * zeta - 1.0)
    z1, z2 = math.exp((-zeta + root) * w * dt_s), math.exp((-zeta - root) * w * dt_s)
    return -(z1 + z2), z1 * z2


def design_filter(
    plant: PlantModel,
    pid: DiscretePid,
    freq_ratio: float = FILTER_FREQ_RATIO,
    zeta: float = FILTER_ZETA,
    dp: DiscretePlant | None = None,
    pairs: int = 2,
) -> ErrorFilter:
    """F(z) of the filtered Smith predictor (module docstring): numerator from F(p) Q(p) = 1
    at the sampled plant pole p and F(1) = 1, over a double pole pair.

    Parameters
    ----------
    plant : PlantModel
        The model of the predictor (sampled convention).
    pid : DiscretePid
        The PID designed for it by :func:`rdht.control.tuning.tune_discrete`.
    freq_ratio : float
        w_f / w of F's pole pair, > 0 (default 1.2). Lower: F falls off earlier (less
        high-frequency gain) but must lead more at the plant frequency; higher: the reverse.
    zeta : float
        Damping of F's pole pair, > 0 (default 0.5). The disturbance response decays with
        min(zeta, xi_t): below 0.5 it rings more, above it the delay range narrows.
    dp : DiscretePlant, optional
        ``plant.discretize(pid.dt_s)`` if already at hand.
    pairs : {2, 1}
        How many times F has the pole pair: 2 (the structure's), or 1 (a single biquad;
        studies/filter_poles.py compares the two).

    Returns
    -------
    ErrorFilter
        F1 = (b0 + b1 q + b2 q^2) / D, F2 = 1 / D (with ``pairs=1``: F2 = 1).
    """
    if pairs not in (1, 2) or isinstance(pairs, bool):
        raise _validate.InputError(f"pairs must be 1 or 2, got {pairs!r}")
    dt = pid.dt_s
    dp = plant.discretize(dt) if dp is None else dp
    a1, a2 = filter_poles(plant, dt, freq_ratio, zeta)
    poles = dp.poles
    p = poles[np.argmax(poles.imag)]
    if abs(p.imag) < 1e-12:
        raise _validate.InputError(
            f"plant zeta={plant.zeta!r} gives real sampled poles: there is no "
            "lightly damped pair for the filter to remove"
        )
    qp = q_transfer(pid, dp, p)[()]
    if not (abs(qp) > 0.0 and math.isfinite(abs(qp))):  # e.g. a PID of zero gain
        raise _validate.InputError(
            f"this PID gives Q(p) = {complex(qp):.3g} at the plant pole: no F can make F(p) Q(p) = 1"
        )
    d = 1.0 + a1 / p + a2 / (p * p)
    rhs = d**pairs / qp  # N(p) = D(p)^pairs / Q(p)
    row = np.array([1.0, 1.0 / p, 1.0 / (p * p)])
    m = np.array([row.real, row.imag, [1.0, 1.0, 1.0]])
    b = np.array([rhs.real, rhs.imag, (1.0 + a1 + a2) ** pairs])
    n0, n1, n2 = np.linalg.solve(m, b)
    second = Biquad(1.0, 0.0, 0.0, a1, a2) if pairs == 2 else Biquad()
    return ErrorFilter(first=Biquad(float(n0), float(n1), float(n2), a1, a2), second=second)


def filter_for(structure: str, plant: PlantModel, pid: DiscretePid) -> ErrorFilter:
    """The model-error filter of a registered ``structure`` (:data:`STRUCTURES`), default options."""
    if structure not in STRUCTURES:
        raise ValueError(f"structure must be one of {tuple(STRUCTURES)}, got {structure!r}")
    return ErrorFilter.of(STRUCTURES[structure](plant, pid, pid.dt_s))


@dataclass(frozen=True)
class FilteredSmithDesign:
    """A filtered Smith predictor: the paper's PID (7) plus the model-error filter F."""

    pid: DiscretePid
    filter: ErrorFilter
    model: PlantModel
    target_freq_hz: float
    target_zeta: float


def design(
    plant: PlantModel,
    target_freq_hz: float,
    target_zeta: float,
    dt_s: float,
    freq_ratio: float = FILTER_FREQ_RATIO,
    zeta: float = FILTER_ZETA,
) -> FilteredSmithDesign:
    """PID by (7) on the sampled plant, F by :func:`design_filter`."""
    pid = tune_discrete(plant, target_freq_hz, target_zeta, dt_s)
    return FilteredSmithDesign(
        pid=pid,
        filter=design_filter(plant, pid, freq_ratio, zeta),
        model=plant,
        target_freq_hz=float(target_freq_hz),
        target_zeta=float(target_zeta),
    )


# ---------------------------------------------------------------------------------------------
# the registry: structure name -> the design of its F(z)
# ---------------------------------------------------------------------------------------------


def _smith_filter(plant, pid, dt_s: float, **options) -> ErrorFilter:
    """The paper's Smith predictor: the model error enters unfiltered (F = 1)."""
    if options:
        raise _validate.InputError(f"structure 'smith' takes no options, got {sorted(options)}")
    return ErrorFilter()


def _filtered_smith_filter(plant, pid, dt_s: float, **options) -> ErrorFilter:
    """Filtered Smith predictor: F from interpolation at the sampled plant poles
    (:func:`design_filter`; options ``freq_ratio`` and ``zeta``)."""
    unknown = set(options) - {"freq_ratio", "zeta"}
    if unknown:
        raise _validate.InputError(
            f"structure 'filtered_smith' takes only the options 'freq_ratio' and 'zeta', got {sorted(unknown)}"
        )
    return design_filter(plant, pid, **options)


#: structure name -> function(plant, pid, dt_s, **options) -> ErrorFilter giving F(z), "smith"
#: (the default) first. A structure appears in TorqueController.structures,
#: TorqueController.design(..., structure=name, structure_options={...}), ctl.json and every
#: export, with no change to the equations or the generated code.
STRUCTURES: dict = {"smith": _smith_filter, "filtered_smith": _filtered_smith_filter}


def register_structure(name: str, design_filter) -> None:
    """Add a structure: ``design_filter(plant, pid, dt_s, **options) -> ErrorFilter``."""
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"structure name must be an identifier, got {name!r}")
    if name in STRUCTURES:
        raise ValueError(f"structure {name!r} is already registered")
    STRUCTURES[name] = design_filter


# ---------------------------------------------------------------------------------------------
# what a structure designed on a model survives, and how it rejects an input disturbance
# ---------------------------------------------------------------------------------------------


def robustness(
    pid: DiscretePid,
    filt: Biquad | ErrorFilter,
    model: PlantModel,
    search_s: float | None = None,
    resolution_s: float = 1e-6,
    target_freq_hz: float | None = None,
) -> Robustness:
    """Delay range and +/-10 % frequency robustness of the loop designed on ``model`` with
    this PID and F(z) (:func:`rdht.control.margins.robustness`). ``search_s`` is absolute here:
    the farthest true delay searched; by default :func:`rdht.control.margins.default_delay_search_s`
    beyond the model's delay (for ``target_freq_hz``, the design's target: then the real edge
    is found). ValueError when the loop is unstable even on its own model.

    Memoized on its whole input (all frozen: a PID, F, the model and three numbers; the result
    is a frozen :class:`Robustness`): a tune report, the studio and the certificates ask for
    the same design's robustness again."""
    return cached_call(_robustness, pid, filt, model, search_s, resolution_s, target_freq_hz)


#: designs whose :func:`robustness` is kept (each a few hundred bytes)
_ROBUSTNESS_CACHE_SIZE = 256


@functools.lru_cache(maxsize=_ROBUSTNESS_CACHE_SIZE)
def _robustness(pid, filt, model, search_s, resolution_s, target_freq_hz) -> Robustness:
    """:func:`robustness`, computed."""
    loop = margins.design_loop(pid, filt, model)
    if not margins.is_stable(loop, model, pid.dt_s):
        raise ValueError("the loop is not stable even with the exact model; nothing to measure")
    if search_s is None:
        offset_s = margins.default_delay_search_s(model, target_freq_hz)
        search_s = model.delay_s + offset_s
    else:
        offset_s = max(search_s - model.delay_s, 0.0)
    rob = margins.robustness(loop, model, pid.dt_s, margins.FREQ_ERRORS, offset_s, resolution_s)
    return dataclasses.replace(rob, search_s=search_s)


@dataclass(frozen=True)
class StructureSummary:
    """One structure designed on a model: its robustness and its response, on the model, to a
    1 Nm input-disturbance step (peak of y, time to stay within 2 % of that peak)."""

    structure: str
    filter: ErrorFilter
    robustness: Robustness
    disturbance_peak: float
    disturbance_settling_s: float

    def to_dict(self) -> dict:
        """The summary's JSON object (``rdht tune``'s "structures" entries), times in ms."""
        r = self.robustness
        return {
            "structure": self.structure,
            "filter": self.filter.first.to_dict(),
            "filter_2": self.filter.second.to_dict(),
            "delay_min_ms": r.delay_min_s * 1e3,
            "delay_max_ms": r.delay_max_s * 1e3,
            "delay_searched_ms": r.search_s * 1e3,
            "stable_with_freq_error": {"-10%": r.stable_freq_minus_10, "+10%": r.stable_freq_plus_10},
            "input_disturbance_peak_nm_per_nm": self.disturbance_peak,
            "input_disturbance_settling_ms": (
                self.disturbance_settling_s * 1e3 if math.isfinite(self.disturbance_settling_s) else None
            ),
        }


def _settling(y: np.ndarray, exact: bool, dt: float) -> tuple[float, float]:
    """(peak, settling time) of a disturbance step: the largest |y| and the time from which y
    stays within 2 % of it (NaN when it has not settled within the record, or is not exact)."""
    peak = float(np.max(np.abs(y)))
    out = np.nonzero(np.abs(y) > 0.02 * peak)[0]
    settled = exact and math.isfinite(peak) and peak > 0 and out.size and out[-1] < y.size - 1
    return peak, ((out[-1] + 1) * dt if settled else math.nan)


def _step_samples(plant: PlantModel, dt: float, duration_s: float | None) -> int:
    """Samples of a disturbance step of ``duration_s`` (default 1.5 s after the plant's delay)."""
    if duration_s is None:
        duration_s = 1.5 + plant.delay_s
    return max(1, round(duration_s / dt))


def summarize(
    plant: PlantModel,
    pid: DiscretePid,
    structure: str,
    search_s: float | None = None,
    duration_s: float | None = None,
    filt: ErrorFilter | None = None,
    target_freq_hz: float | None = None,
) -> StructureSummary:
    """Robustness (:func:`robustness`, to ``search_s``; by default to the real edge for the
    design's ``target_freq_hz``) and the input-disturbance step of ``structure``
    (:func:`disturbance_step`) over ``duration_s`` (default 1.5 s after the plant's delay); the
    settling time is NaN when the response has not settled by then. ``filt``: F when already
    designed (default: the registered structure's, default options)."""
    filt = filter_for(structure, plant, pid) if filt is None else ErrorFilter.of(filt)
    dt = pid.dt_s
    dp = plant.discretize(dt)  # the model, and the true plant of this summary
    y, exact = disturbance_step(pid, filt, dp, _step_samples(plant, dt, duration_s))
    peak, settle = _settling(y, exact, dt)
    return StructureSummary(
        structure=structure,
        filter=filt,
        robustness=robustness(pid, filt, plant, search_s, target_freq_hz=target_freq_hz),
        disturbance_peak=peak,
        disturbance_settling_s=float(settle),
    )


# ---------------------------------------------------------------------------------------------
# the structure for a plant: F designed per plant, never less robust than the paper's loop
# ---------------------------------------------------------------------------------------------

#: F's pole pair candidates of the per-plant design: w_f / w and zeta_f (a double pair each),
#: the rule's own (1.2, 0.5) among them (studies/structure_auto.py)
AUTO_FREQ_RATIOS = (0.6, 0.8, 1.0, 1.2, 1.5, 2.0, 2.5, 3.0)
AUTO_ZETAS = (0.5, 0.7, 1.0)
#: a delay edge this close to smith's counts as the same (the scan's resolution, 1 us, x 10)
_DELAY_TOL_S = 1e-5


@dataclass(frozen=True)
class Candidate:
    """One design compared by :func:`choose_structure`: its structure and options, F, its
    disturbance step on the model (peak, 2 % settling, NaN when not settled), its index on the
    measured FRF at the target (None without one) and, when it was checked, whether it is no
    less robust than smith (None: not checked, a faster candidate was chosen first)."""

    structure: str
    options: dict
    filter: ErrorFilter
    disturbance_peak: float
    disturbance_settling_s: float
    frf_index: float | None
    no_less_robust: bool | None
    why_not: str | None = None

    def to_dict(self) -> dict:
        """The candidate's JSON object (an entry of ctl.json's "structure_choice.candidates")."""
        return {
            "structure": self.structure,
            "structure_options": dict(self.options),
            "input_disturbance_peak_nm_per_nm": self.disturbance_peak,
            "input_disturbance_settling_ms": (
                self.disturbance_settling_s * 1e3 if math.isfinite(self.disturbance_settling_s) else None
            ),
            "frf_index_at_target": self.frf_index,
            "no_less_robust_than_smith": self.no_less_robust,
            "why_not": self.why_not,
        }


@dataclass(frozen=True)
class StructureChoice:
    """What ``structure="auto"`` chose and why: the structure, its options and F, one sentence
    of reason, and every candidate compared (smith first)."""

    structure: str
    options: dict
    filter: ErrorFilter
    reason: str
    candidates: tuple

    def to_dict(self) -> dict:
        """The choice's JSON object (ctl.json's "structure_choice")."""
        return {
            "requested": "auto",
            "structure": self.structure,
            "structure_options": dict(self.options),
            "reason": self.reason,
            "candidates": [c.to_dict() for c in self.candidates],
        }


@dataclass(frozen=True)
class _SmithReference:
    """What every candidate of :func:`choose_structure` is compared with: the paper's loop on
    the same plant and PID (its candidate, robustness, frequency range and FRF index)."""

    candidate: Candidate
    robustness: Robustness
    freq_range: tuple[float, float]


def _smith_reference(plant: PlantModel, pid: DiscretePid, target_freq_hz: float, frf_index, dp, n: int):
    """The smith design's disturbance step, its robustness to the real delay edge (1 us), its
    natural-frequency range and (with ``frf_index``) its index on the measured FRF."""
    dt = pid.dt_s
    smith_f = ErrorFilter()
    y, exact = disturbance_step(pid, smith_f, dp, n)
    peak, settle = _settling(y, exact, dt)
    loop = margins.design_loop(pid, smith_f, plant)
    try:  # the kept robustness (delay edges and +/-10 %), which the structures' report asks for again
        rob = robustness(pid, smith_f, plant, target_freq_hz=target_freq_hz)
    except ValueError:  # unstable on its own model: measured all the same, as the candidates are
        search_s = margins.default_delay_search_s(plant, target_freq_hz)
        rob = margins.robustness(loop, plant, dt, margins.FREQ_ERRORS, search_s, 1e-6)
    freq_range = margins.frequency_margins(loop, plant, dt)
    index = None if frf_index is None else float(frf_index(smith_f))
    return _SmithReference(Candidate("smith", {}, smith_f, peak, settle, index, True), rob, freq_range)


def _trials(plant: PlantModel, pid: DiscretePid, dp, n: int) -> list:
    """Every filtered_smith F of the grid :data:`AUTO_FREQ_RATIOS` x :data:`AUTO_ZETAS` whose
    disturbance step settles, as (settling, peak, ratio, zeta, F), fastest first."""
    trials = []
    for ratio in AUTO_FREQ_RATIOS:
        for zeta in AUTO_ZETAS:
            try:
                filt = design_filter(plant, pid, freq_ratio=ratio, zeta=zeta, dp=dp)
            except (_validate.InputError, np.linalg.LinAlgError):
                continue  # no F with this pair for this plant (e.g. at or above Nyquist)
            y, exact = disturbance_step(pid, filt, dp, n)
            peak, settle = _settling(y, exact, pid.dt_s)
            if math.isfinite(settle):
                trials.append((settle, peak, ratio, zeta, filt))
    trials.sort(key=lambda t: (t[0], t[1]))
    return trials


def _frequency_reason(loop: LoopPolynomials, plant: PlantModel, dt: float, smith: _SmithReference) -> str | None:
    """Why the candidate's loop is less robust in frequency than smith (None: it is not):
    unstable at -10 % or +10 % where smith is stable, on its own model, or anywhere on the 2 %
    grid of smith's frequency range (to +/- 50 %)."""
    for e, ok_smith in zip(margins.FREQ_ERRORS, smith.robustness.stable_with_freq_error, strict=True):
        if ok_smith and not margins.is_stable(loop, margins.with_freq(plant, plant.freq_hz * (1 + e)), dt):
            return f"unstable with the plant frequency {e:+.0%} off, where smith is stable"
    if not margins.is_stable(loop, plant, dt):
        return "unstable on its own model"
    for e in np.arange(0.02, 0.5 + 1e-12, 0.02):
        for sign, edge in ((-1.0, smith.freq_range[0]), (1.0, smith.freq_range[1])):
            if e <= abs(edge) + 1e-12:
                true = margins.with_freq(plant, plant.freq_hz * (1 + sign * e))
                if not margins.is_stable(loop, true, dt):
                    return f"unstable with the plant frequency {sign * e:+.0%} off, where smith is stable"
    return None


def _delay_reason(loop: LoopPolynomials, plant: PlantModel, dt: float, smith: _SmithReference) -> str | None:
    """Why the candidate's loop survives a narrower range of true delays than smith's (None:
    it does not), each side scanned to smith's edge (less :data:`_DELAY_TOL_S`)."""
    delay = smith.robustness.delay
    for sign, edge in ((1.0, delay.plus_s), (-1.0, delay.minus_s)):
        span = abs(edge) - _DELAY_TOL_S
        if span <= 0:
            continue
        at_edge = margins.with_delay(plant, max(plant.delay_s + sign * span, 0.0))
        if margins.is_stable(loop, at_edge, dt):  # unstable at smith's edge: no scan needed to reject it
            m = margins.delay_margins(loop, plant, dt, span, 1e-5)
            got = m.plus_s if sign > 0 else -m.minus_s
        else:
            got = -math.inf
        if got < min(span, plant.delay_s if sign < 0 else math.inf) - 1e-12:
            return (
                f"survives a true delay {'up' if sign > 0 else 'down'} to "
                + ("less than " if got == -math.inf else f"{(plant.delay_s + sign * got) * 1e3:.2f} ms, ")
                + ("" if got != -math.inf else f"{(plant.delay_s + sign * span) * 1e3:.2f} ms, ")
                + f"smith to {(plant.delay_s + edge) * 1e3:.2f} ms"
            )
    return None


def _check_candidate(plant, pid, trial, smith: _SmithReference, frf_index) -> Candidate:
    """A filtered_smith trial checked against smith: frequency range, FRF index, delay range,
    in that order (the cheapest test first); the first failure is its ``why_not``."""
    settle, peak, ratio, zeta, filt = trial
    dt = pid.dt_s
    loop = margins.design_loop(pid, filt, plant)
    why = _frequency_reason(loop, plant, dt, smith)
    index = None
    if why is None and frf_index is not None:
        index = float(frf_index(filt))
        if not index <= smith.candidate.frf_index:
            why = f"index {index:.3f} on the measured FRF above smith's {smith.candidate.frf_index:.3f}"
    if why is None:
        why = _delay_reason(loop, plant, dt, smith)
    options = {"freq_ratio": ratio, "zeta": zeta}
    return Candidate("filtered_smith", options, filt, peak, settle, index, why is None, why)


def _kept_smith_reason(trials: list, checked: list, with_frf: bool) -> str:
    """The sentence of a choice that keeps smith."""
    if not trials:
        return "no filtered_smith F settles an input disturbance on this plant: smith kept"
    if not checked:
        return "no filtered_smith F settles an input disturbance faster than smith on this plant: smith kept"
    return (
        f"each of the {len(checked)} filtered_smith F that settle faster than smith is less robust "
        "than smith (delay or frequency range" + (", index on the measured FRF" if with_frf else "") + "): smith kept"
    )


def _chosen_reason(chosen: Candidate, smith_settle: float, with_frf: bool) -> str:
    """The sentence of a choice of filtered_smith."""
    s_txt = f"{smith_settle * 1e3:.0f} ms" if math.isfinite(smith_settle) else "not settled"
    return (
        f"filtered_smith with F's pole pair at {chosen.options['freq_ratio']:g} w, zeta "
        f"{chosen.options['zeta']:g}: the fastest input-disturbance settling ({chosen.disturbance_settling_s * 1e3:.0f} ms "
        f"against smith's {s_txt}) among the F no less robust than smith (its whole delay and frequency ranges"
        + (", index on the measured FRF" if with_frf else "")
        + ")"
    )


def choose_structure(
    plant: PlantModel,
    pid: DiscretePid,
    target_freq_hz: float,
    frf_index=None,
    duration_s: float | None = None,
) -> StructureChoice:
    """The structure and options with the best disturbance rejection among those no less robust
    than the paper's loop: smith, or filtered_smith with F's double pole pair chosen for this
    plant from :data:`AUTO_FREQ_RATIOS` x :data:`AUTO_ZETAS`.

    "No less robust than smith" is checked, for a candidate, as: stable for every true delay in
    smith's surviving range (:func:`rdht.control.margins.delay_margins` scanned to smith's
    edges); stable with the true frequency off by -10 % and +10 % wherever smith is, and at
    every point of smith's frequency range (:func:`rdht.control.margins.frequency_margins`,
    2 % grid to +/- 50 %); and with a measured FRF (``frf_index``: ErrorFilter -> the
    robustness index at the target, e.g. :func:`rdht.control.robust.filter_index`; smaller is
    more robust) an index no larger than smith's. Candidates are tried fastest-settling first
    (2 % settling of a 1 Nm input-disturbance step on the model, then its peak); the first that
    passes and settles faster than smith is chosen; when none does, smith is kept, and the
    reason says so.

    Parameters
    ----------
    plant : PlantModel
        The model (sampled convention).
    pid : DiscretePid
        The PID of :func:`rdht.control.tuning.tune_discrete` for the target.
    target_freq_hz : float
        The design's target, Hz (bounds the delay search: the real edge).
    frf_index : callable, optional
        ErrorFilter -> index on the measured FRF at the target.
    duration_s : float, optional
        Length of the disturbance step (default 1.5 s after the plant's delay).

    Returns
    -------
    StructureChoice
        The structure, its options and F, the reason, and every candidate checked.
    """
    dp = plant.discretize(pid.dt_s)
    n = _step_samples(plant, pid.dt_s, duration_s)
    smith = _smith_reference(plant, pid, target_freq_hz, frf_index, dp, n)
    s_settle = smith.candidate.disturbance_settling_s
    trials = _trials(plant, pid, dp, n)
    checked = []
    for trial in trials:
        if math.isfinite(s_settle) and trial[0] >= s_settle:
            break  # no faster than the paper's loop: nothing left to gain
        cand = _check_candidate(plant, pid, trial, smith, frf_index)
        checked.append(cand)
        if cand.no_less_robust:
            listed = (smith.candidate, *checked)
            reason = _chosen_reason(cand, s_settle, frf_index is not None)
            return StructureChoice("filtered_smith", dict(cand.options), cand.filter, reason, listed)
    reason = _kept_smith_reason(trials, checked, frf_index is not None)
    return StructureChoice("smith", {}, smith.candidate.filter, reason, (smith.candidate, *checked))
