"""What a designed loop survives: its stability against a true plant that differs from the
model, the delay margins and the natural-frequency range, and the :class:`Robustness` that
``rdht tune`` reports and the structures compare.

Everything here works on the loop's polynomials (:class:`rdht.control.loop.LoopPolynomials`)
and the plant model it was designed on; :mod:`rdht.control.analysis` offers the same for a
:class:`rdht.control.controller.TorqueController`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rdht._validate import InputError
from rdht.control.filters import Biquad, ErrorFilter
from rdht.control.loop import LoopPolynomials, delay_core, loop_polynomials, plant_q
from rdht.control.tuning import DiscretePid
from rdht.model.plant import PlantModel

#: delay offsets per batch of the delay scan (each batch stops at its first unstable point)
_DELAY_CHUNK = 64
#: the delay scan's grid: steps of _FINE_STEP_S up to _FINE_SPAN_S, then growing by _GROWTH
_FINE_STEP_S = 0.1e-3
_FINE_SPAN_S = 20e-3
_GROWTH = 1.02
#: the relative natural-frequency errors of the robustness report
FREQ_ERRORS = (-0.1, 0.1)


def design_loop(pid: DiscretePid, filt: Biquad | ErrorFilter, model: PlantModel) -> LoopPolynomials:
    """The loop of the predictor designed on ``model`` with ``pid`` and F = ``filt``, the model
    sampled at the PID's period with its exact fractional delay (what a controller runs)."""
    return loop_polynomials(pid, filt, model.discretize(pid.dt_s))


def with_freq(model: PlantModel, freq_hz: float) -> PlantModel:
    """``model`` with another natural frequency: the true plant of a frequency-error test."""
    return PlantModel(freq_hz=freq_hz, zeta=model.zeta, delay_s=model.delay_s, gain=model.gain)


def with_delay(model: PlantModel, delay_s: float) -> PlantModel:
    """``model`` with another delay: the true plant of a delay-error test."""
    return PlantModel(freq_hz=model.freq_hz, zeta=model.zeta, delay_s=delay_s, gain=model.gain)


def is_stable(loop: LoopPolynomials, plant: PlantModel, dt_s: float) -> bool:
    """Whether ``loop`` is stable with ``plant`` (ZOH-sampled at ``dt_s``) as the true plant:
    :meth:`rdht.control.loop.LoopPolynomials.is_stable`, the loop's one stability test."""
    return loop.is_stable(*plant_q(plant, dt_s))


@dataclass(frozen=True)
class DelayMargins:
    """How much the true delay may exceed (``plus_s``) or fall short of (``minus_s``, <= 0) the
    model's before the sampled loop goes unstable (searched up to +/- ``search_s``; an edge
    equal to the search's end means none was found before it)."""

    plus_s: float
    minus_s: float
    search_s: float


def default_delay_search_s(model: PlantModel, target_freq_hz: float | None) -> float:
    """How far from the model's delay the delay scan looks by default, s: max(20 ms, 4 tau,
    4 / f_t). The loop's delay margin scales with the target's period (the delay error turns
    the phase of Q F Delta at the target's bandwidth), so 4 / f_t reaches the real edge of any
    design, and 4 tau the whole range of a delay that is itself the uncertain part."""
    span = max(20e-3, 4.0 * model.delay_s)
    if target_freq_hz is not None and target_freq_hz > 0:
        span = max(span, 4.0 / float(target_freq_hz))
    return span


def _offset_grid(limit_s: float) -> np.ndarray:
    """Delay offsets (s, > 0) scanned outwards: fine steps up to the fine span, then growing by
    a fixed ratio (a phase step well below a tenth of a radian at the loop's bandwidth near its
    margin), ending at ``limit_s``: a few hundred points to any limit."""
    fine = _FINE_STEP_S * np.arange(1, math.floor(min(limit_s, _FINE_SPAN_S) / _FINE_STEP_S + 1e-9) + 1)
    if limit_s <= _FINE_SPAN_S:
        return fine if fine.size and fine[-1] >= limit_s - 1e-12 else np.append(fine, limit_s)
    n = math.ceil(math.log(limit_s / _FINE_SPAN_S) / math.log(_GROWTH))
    coarse = _FINE_SPAN_S * _GROWTH ** np.arange(1, n + 1)
    return np.append(fine, np.minimum(coarse, limit_s))


def _delay_stable(loop: LoopPolynomials, model: PlantModel, dt_s: float, dtaus: np.ndarray, first_unstable: bool):
    """Stability of ``loop`` with the model's plant at each delay offset of ``dtaus``: one
    vectorized test of the reduced characteristic polynomials (the true plant's sampled poles
    do not depend on its delay, so the model's pair is taken out exactly)."""
    taus = model.delay_s + dtaus
    ok = taus >= 0.0
    dps = [with_delay(model, float(t)).discretize(dt_s) for t in np.where(ok, taus, 0.0)]
    cores = [np.asarray(delay_core(dp)) for dp in dps]
    shifts = [dp.delay_samples + 1 for dp in dps]
    return ok & loop.stable_rows(shifts, cores, loop.a, first_unstable)


def _delay_edge(stable, sign: float, limit: float, resolution_s: float, chunk: int) -> float:
    """The last stable offset on the side ``sign`` of the model's delay, to ``limit``: the
    grid of :func:`_offset_grid` outwards in chunks to the first unstable point, then a
    bisection between it and the last stable one down to ``resolution_s``."""
    xs = _offset_grid(limit) if limit > 0 else np.zeros(0)
    if xs.size == 0:
        return sign * limit
    first = None
    for start in range(0, xs.size, chunk):
        bad = np.nonzero(~stable(sign * xs[start : start + chunk]))[0]
        if bad.size:
            first = start + int(bad[0])
            break
    if first is None:
        return sign * limit
    hi = xs[first]
    lo = xs[first - 1] if first > 0 else 0.0
    while hi - lo > resolution_s:  # bisection: one stability test per halving
        mid = 0.5 * (lo + hi)
        if stable(np.array([sign * mid]))[0]:
            lo = mid
        else:
            hi = mid
    return sign * lo


def delay_margins(
    loop: LoopPolynomials,
    model: PlantModel,
    dt_s: float,
    search_s: float,
    resolution_s: float = 1e-6,
    chunk: int = _DELAY_CHUNK,
) -> DelayMargins:
    """Delay margins of ``loop`` against a wrong plant delay (plant = model but tau), searched
    to +/- ``search_s`` from the model's delay (never below a zero delay) and refined to
    ``resolution_s``; the margin is the last stable offset. ``chunk`` delays are tested per
    batch, outwards, so a long search stops near the edge and bounds the memory."""
    search_s = float(search_s)

    def stable(dtaus: np.ndarray) -> np.ndarray:
        return _delay_stable(loop, model, dt_s, dtaus, True)

    plus = _delay_edge(stable, +1.0, search_s, resolution_s, chunk)
    minus = _delay_edge(stable, -1.0, min(search_s, model.delay_s), resolution_s, chunk)
    return DelayMargins(plus_s=float(plus), minus_s=float(minus), search_s=search_s)


@dataclass(frozen=True)
class Robustness:
    """What the predictor loop survives of a model error: its delay margins, and its stability
    when the true natural frequency is off by each of ``freq_errors`` (relative, -0.1 for 10 %
    low). ``model_delay_s`` is the model's delay and ``search_s`` the farthest true delay
    searched (absolute, s), so the surviving range of true delays is
    [:attr:`delay_min_s`, :attr:`delay_max_s`]."""

    delay: DelayMargins
    freq_errors: tuple[float, ...]
    stable_with_freq_error: tuple[bool, ...]
    model_delay_s: float
    search_s: float

    @property
    def delay_min_s(self) -> float:
        """The smallest true delay the loop survives, s (>= 0)."""
        return max(self.model_delay_s + self.delay.minus_s, 0.0)

    @property
    def delay_max_s(self) -> float:
        """The largest true delay the loop survives within the search, s."""
        return self.model_delay_s + self.delay.plus_s

    @property
    def delay_max_searched(self) -> bool:
        """True when no upper edge was found within the search."""
        return self.delay_max_s >= self.search_s

    def stable_with(self, freq_error: float) -> bool:
        """Stability with the true natural frequency off by ``freq_error`` (one of :attr:`freq_errors`)."""
        if freq_error not in self.freq_errors:
            raise InputError(f"freq_error {freq_error!r} was not tested (tested: {self.freq_errors})")
        return self.stable_with_freq_error[self.freq_errors.index(freq_error)]

    @property
    def stable_freq_minus_10(self) -> bool:
        """Stability with the true natural frequency 10 % below the model's."""
        return self.stable_with(-0.1)

    @property
    def stable_freq_plus_10(self) -> bool:
        """Stability with the true natural frequency 10 % above the model's."""
        return self.stable_with(0.1)


def robustness(
    loop: LoopPolynomials,
    model: PlantModel,
    dt_s: float,
    freq_errors=FREQ_ERRORS,
    search_s: float | None = None,
    resolution_s: float = 1e-6,
    target_freq_hz: float | None = None,
) -> Robustness:
    """Delay margins (searched to ``search_s`` from the model's delay; default
    :func:`default_delay_search_s` for ``target_freq_hz``) and stability for true natural
    frequencies model.freq_hz * (1 + e), e in ``freq_errors``."""
    errors = tuple(float(e) for e in freq_errors)
    for e in errors:
        if not (e > -1.0 and math.isfinite(e)):
            raise InputError(f"freq_errors must be finite and > -1 (relative errors), got {e!r}")
    ok = tuple(is_stable(loop, with_freq(model, model.freq_hz * (1.0 + e)), dt_s) for e in errors)
    if search_s is None:
        search_s = default_delay_search_s(model, target_freq_hz)
    delay = delay_margins(loop, model, dt_s, search_s, resolution_s)
    return Robustness(
        delay=delay,
        freq_errors=errors,
        stable_with_freq_error=ok,
        model_delay_s=model.delay_s,
        search_s=model.delay_s + delay.search_s,
    )


def frequency_margins(
    loop: LoopPolynomials, model: PlantModel, dt_s: float, step: float = 0.02, limit: float = 0.5
) -> tuple[float, float]:
    """(minus, plus): how far the true natural frequency may fall below (minus <= 0) or rise
    above (plus >= 0) the model's, relative, with the loop stable at every point of a ``step``
    grid from the model outwards (searched to +/- ``limit``; an edge equal to it: none found)."""
    out = []
    for sign in (-1.0, 1.0):
        edge = 0.0
        for e in np.arange(step, limit + 1e-12, step):
            if not is_stable(loop, with_freq(model, model.freq_hz * (1.0 + sign * e)), dt_s):
                break
            edge = float(e)
        out.append(sign * edge)
    return out[0], out[1]
