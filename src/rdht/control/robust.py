"""Robustness certificate of the Smith-predictor loop from a measured FRF, and the fastest
target it certifies.

The paper found w_t = 25 Hz as the practical maximum by trial (30 Hz vibrated). Here the
maximum is predicted from the open-loop chirp that identified the plant, before closing the
loop:

1. Multiplicative model error of the fitted model, with a confidence band::

       dM(w) = P_meas(jw) / P_model(jw) - 1
       eps(w) = sqrt(1 - coh^2) / (|coh| sqrt(2 n_avg))     random error of |H1|
                                                             (Bendat & Piersol, Random Data,
                                                              4th ed., eq. 9.90; coh^2 the
                                                              magnitude-squared coherence)
       |dM_true| <= |dM| + k eps |1 + dM| + 2 |sin(w d_tau / 2)|

   the last term for a delay known to +/- d_tau (it is |exp(-j w d_tau) - 1|, capped at 2).
   eps is the standard error of |H1| relative to |H1| and, in radians, of its phase; the
   complex error is then about circular with that standard deviation per component, so the
   k-sigma disc is exceeded with probability exp(-k^2 / 2) at a frequency (13.5 % for the
   default k = 2; the index looks at the worst frequency only through this band).

2. Robust-stability index of a design. With the Smith predictor (filter F = 1 for the
   paper's structure) and a true plant P = Md (1 + Delta), the sampled loop's characteristic
   equation factors as (1 + C M0)(1 + Q F Delta) with Q = T0 Md / M0,
   T0 = C M0 / (1 + C M0) the delay-free complementary function of the sampled loop. The
   nominal loop being stable, the loop is robustly stable for every Delta with
   |Delta| <= bound iff (small-gain theorem)::

       index = max_w |Q(e^{jw dt}) F(e^{jw dt})| bound(w) < 1

   (|Q| = |T0| up to the fractional-delay sampling; for the filtered structure F is its
   model-error filter F = F1 F2). The frequency of the maximum is the tightest frequency.

3. Predicted maximum target: the largest w_t (for the given xi_t) whose design has
   index <= 1 / safety, found by a scan and bisection over w_t. Frequencies the FRF does not
   cover get ``beyond_band_error`` (default: the largest bound over the top 10 % of the
   band, at least 1: the plant is assumed no better known above the chirp than at its edge;
   the roll-off of T0 makes this rarely binding, but a mode well above the chirp is invisible
   to any FRF-based certificate).

Small gain is sufficient only: the prediction is a lower bound of the true onset, and the set
it certifies is stated whole (:attr:`MaxTarget.intervals`, ``certified_target_freq_hz``): the
filtered structure fails at low targets too, so the certified targets need not start at the
search's low end. A point estimate of the onset itself uses the measured phase too:
:func:`estimated_onset` is the w_t at which Q F dM, with dM the measured error, first reaches -1
(gain margin 1); it ignores the FRF's error band and can lie above the true onset, so it is an
estimate, never a certificate, wherever it is reported.
"""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass

import numpy as np

from rdht import _validate
from rdht.control import structures
from rdht.control.tuning import tune_discrete
from rdht.model.plant import PlantModel
from rdht.model.sampling import van_loan_delayed

#: default safety factor on the index (the certified design keeps index <= 1 / SAFETY)
SAFETY = 1.2
#: default width of the confidence band, in standard errors of the H1 estimate
SIGMAS = 2.0
#: default range of targets searched for the maximum target and the onsets, Hz
SEARCH_HZ = (5.0, 150.0)


# ---------------------------------------------------------------------------------------------
# 1. model error
# ---------------------------------------------------------------------------------------------


def h1_relative_error(coherence, n_averages) -> np.ndarray:
    """Normalized random error of |H1|: sqrt(1 - coh) / (sqrt(coh) sqrt(2 n)), with ``coherence``
    the magnitude-squared coherence in (0, 1] and ``n`` the number of averages (Bendat &
    Piersol eq. 9.90). NaN where the coherence is NaN; inf where it is 0."""
    g2 = np.asarray(coherence, dtype=float)
    n = np.asarray(n_averages, dtype=float)
    if np.any(n < 1):
        raise ValueError(f"n_averages must be >= 1, got {np.min(n)!r}")
    if np.any(g2[np.isfinite(g2)] < 0) or np.any(g2[np.isfinite(g2)] > 1):
        raise ValueError("coherence must lie in [0, 1]")
    with np.errstate(divide="ignore"):
        return np.sqrt((1.0 - g2) / (2.0 * n * g2))


@dataclass(frozen=True)
class ModelError:
    """Multiplicative error of a model against a measured FRF, with its bound.

    Attributes
    ----------
    freq_hz : ndarray
    error : ndarray of complex
        dM = P_meas / P_model - 1.
    rel_std : ndarray
        Random error of |P_meas| relative to it (0 where no coherence was available).
    bound : ndarray
        |dM| + sigmas rel_std |1 + dM| + 2 |sin(w delay_error_s / 2)|.
    sigmas : float
    delay_error_s : float
    """

    freq_hz: np.ndarray
    error: np.ndarray
    rel_std: np.ndarray
    bound: np.ndarray
    sigmas: float
    delay_error_s: float


def model_error(
    frf, model_response, *, delay_error_s: float = 0.0, sigmas: float = SIGMAS, n_averages=None
) -> ModelError:
    """dM and its bound (module docstring, step 1).

    Parameters
    ----------
    frf : FrequencyResponse
        Measured FRF with coherence (magnitude-squared) and averages.
    model_response : ndarray of complex
        The model's response at ``frf.freq_hz``, in the same convention as the measurement
        (e.g. ``FitResult.model_response(frf.freq_hz)``).
    delay_error_s : float
        Uncertainty of the model delay, s, >= 0.
    sigmas : float
        Width of the confidence band, in standard errors, >= 0.
    n_averages : int, optional
        Overrides ``frf.n_averages`` (an FRF file does not record them).
    """
    delay_error_s = _validate.non_negative("delay_error_s", delay_error_s)
    sigmas = _validate.non_negative("sigmas", sigmas)
    f = frf.freq_hz
    hm = np.asarray(model_response, dtype=complex)
    if hm.shape != f.shape:
        raise ValueError(f"model_response must have one value per FRF point ({f.size}), got shape {hm.shape}")
    if not np.all(np.abs(hm) > 0):
        raise ValueError("model_response must be nonzero at every FRF frequency")
    dm = frf.response / hm - 1.0
    navg = frf.n_averages if n_averages is None else np.full(f.shape, n_averages)
    eps = h1_relative_error(frf.coherence, navg)
    if np.any(np.isnan(eps)):
        warnings.warn(
            f"no coherence at {int(np.sum(np.isnan(eps)))} of {f.size} FRF points: the "
            "model error there has no confidence band",
            stacklevel=2,
        )
        eps = np.where(np.isnan(eps), 0.0, eps)
    w = 2.0 * np.pi * f
    delay_term = 2.0 * np.sin(np.minimum(w * delay_error_s / 2.0, np.pi / 2.0))
    bound = np.abs(dm) + sigmas * eps * np.abs(1.0 + dm) + delay_term
    return ModelError(freq_hz=f, error=dm, rel_std=eps, bound=bound, sigmas=sigmas, delay_error_s=delay_error_s)


def coherent_grid(
    f_lo_hz: float, f_hi_hz: float, record_s: float, points_per_decade: int = 60, min_bins: int = 4
) -> np.ndarray:
    """Log-spaced band centres (Hz) whose bands hold at least ``min_bins`` FFT bins of a record
    of ``record_s`` seconds: every band then has averages, hence a coherence and an error bar."""
    f_lo_hz = _validate.positive("f_lo_hz", f_lo_hz)
    f_hi_hz = _validate.positive("f_hi_hz", f_hi_hz)
    record_s = _validate.positive("record_s", record_s)
    if not f_hi_hz > f_lo_hz:
        raise ValueError(f"f_hi_hz must exceed f_lo_hz, got {f_lo_hz!r} and {f_hi_hz!r}")
    ratio = 10.0 ** (1.0 / points_per_decade)
    step = min_bins / record_s
    out = [f_lo_hz]
    while True:
        nxt = max(out[-1] * ratio, out[-1] + step)
        if nxt > f_hi_hz:
            return np.asarray(out)
        out.append(nxt)


# ---------------------------------------------------------------------------------------------
# 2. index of a design
# ---------------------------------------------------------------------------------------------


def loop_weight(
    model: PlantModel,
    target_freq_hz: float,
    target_zeta: float,
    dt_s: float,
    freq_hz,
    structure: str = "smith",
    options: tuple = (),
) -> np.ndarray:
    """Q F at ``freq_hz``: what multiplies the model error in the loop's characteristic
    equation, for the design of ``structure`` ("smith" or "filtered_smith") with its
    ``options`` (the structure_options, as ((name, value), ...); default: the structure's)."""
    pid, filt = _design(model, target_freq_hz, target_zeta, dt_s, structure, options)
    z = np.exp(2j * np.pi * np.asarray(freq_hz, float) * dt_s)
    return structures.q_transfer(pid, model.discretize(dt_s), z) * structures.filter_transfer(filt, z)


def _design(model: PlantModel, wt: float, zeta: float, dt_s: float, structure: str, options: tuple):
    """(PID, F) of ``structure`` at the target; ValueError when it cannot be designed."""
    pid = tune_discrete(model, wt, zeta, dt_s)
    if structure == "filtered_smith":  # the same filter as the registry's, with the options given
        return pid, structures.design_filter(model, pid, dp=model.discretize(dt_s), **dict(options))
    return pid, structures.filter_for(structure, model, pid)


#: designs whose Q F on a frequency grid :func:`design_weight` keeps
_WEIGHT_CACHE_SIZE = 512


def design_weight(model, target_freq_hz, target_zeta, dt_s, freq_hz, structure="smith", options=()):
    """:func:`loop_weight` (Q F, complex, read-only) of a design on ``freq_hz``, or None when
    the target cannot be designed (:func:`_feasible`). Kept per design and grid: a target scan
    and its bisections, the certificate's index at the kept maximum, and an adaptive
    supervisor judging its installed design window after window ask for the same one again."""
    f = np.ascontiguousarray(freq_hz, dtype=float)
    key = (f.shape, f.tobytes())  # float64: the bytes and the shape are the grid
    options = tuple(dict(options).items())  # ((name, value), ...) or a dict: the same key
    return _weight_on(model, float(target_freq_hz), float(target_zeta), float(dt_s), structure, options, key)


@functools.lru_cache(maxsize=_WEIGHT_CACHE_SIZE)
def _weight_on(model, target_freq_hz, target_zeta, dt_s, structure, options, grid) -> np.ndarray | None:
    """:func:`design_weight` on the grid given by its key (shape, float64 bytes)."""
    shape, raw = grid
    freq_hz = np.frombuffer(raw, dtype=float).reshape(shape)
    try:
        out = loop_weight(model, target_freq_hz, target_zeta, dt_s, freq_hz, structure, options)
    except ValueError:
        return None
    out.setflags(write=False)
    return out


def filter_index(
    err: ModelError, model: PlantModel, pid, filt, dt_s: float, beyond_band_error: float | None = None
) -> float:
    """The index max |Q F| bound (module docstring, step 2) of a design given by its PID and
    any model-error filter ``filt`` (not only a registered structure's default one): how a
    per-plant F is compared with the paper's loop on the measured FRF."""
    f, bound = _full_bound(err, dt_s, beyond_band_error)
    z = np.exp(2j * np.pi * f * dt_s)
    weight = np.abs(structures.q_transfer(pid, model.discretize(dt_s), z) * structures.filter_transfer(filt, z))
    return float(np.max(weight * bound))


@dataclass(frozen=True)
class RobustIndex:
    """Robust-stability index of one design: ``index`` = max |Q F| bound, at ``tightest_freq_hz``."""

    structure: str
    target_freq_hz: float
    target_zeta: float
    index: float
    tightest_freq_hz: float
    freq_hz: np.ndarray
    weight: np.ndarray
    bound: np.ndarray


def default_beyond_band_error(err: ModelError) -> float:
    """max(1, the largest bound over the top 10 % of the FRF's frequencies): above the band the
    plant is assumed no worse known than at its measured edge, and never better than its own size."""
    f = err.freq_hz
    top = f >= f[-1] - 0.1 * (f[-1] - f[0])
    return float(max(1.0, np.max(err.bound[top])))


def _full_bound(err: ModelError, dt_s: float, beyond_band_error: float | None) -> tuple[np.ndarray, np.ndarray]:
    """The bound on the FRF's frequencies plus a grid up to Nyquist beyond them."""
    if beyond_band_error is None:
        beyond_band_error = default_beyond_band_error(err)
    beyond_band_error = _validate.non_negative("beyond_band_error", beyond_band_error)
    nyq = 0.5 / dt_s
    f_top = float(err.freq_hz[-1])
    if f_top >= nyq:
        return err.freq_hz, err.bound
    extra = np.linspace(f_top, nyq * 0.999, 400)[1:]
    w = 2.0 * np.pi * extra
    delay_term = 2.0 * np.sin(np.minimum(w * err.delay_error_s / 2.0, np.pi / 2.0))
    return (
        np.concatenate([err.freq_hz, extra]),
        np.concatenate([err.bound, np.full(extra.size, beyond_band_error) + delay_term]),
    )


def robust_index(
    err: ModelError,
    model: PlantModel,
    target_freq_hz: float,
    target_zeta: float,
    dt_s: float,
    structure: str = "smith",
    beyond_band_error: float | None = None,
    options: tuple = (),
) -> RobustIndex:
    """Index of the design (module docstring, step 2).

    Parameters
    ----------
    err : ModelError
        From :func:`model_error` for ``model``.
    model : PlantModel
        The fitted model in the sampled convention (what the predictor uses).
    target_freq_hz, target_zeta : float
        The design's target.
    dt_s : float
        Sample period of the loop, s.
    structure : {"smith", "filtered_smith"}
    beyond_band_error : float, optional
        Bound on |dM| above the FRF's highest frequency, >= 0; default
        :func:`default_beyond_band_error`.
    """
    f, bound = _full_bound(err, dt_s, beyond_band_error)
    qf = design_weight(model, target_freq_hz, target_zeta, dt_s, f, structure, options)
    if qf is None:  # not designable: the design's own error
        _design(model, target_freq_hz, target_zeta, dt_s, structure, options)
    weight = np.abs(qf)
    prod = weight * bound
    i = int(np.argmax(prod))
    return RobustIndex(
        structure=structure,
        target_freq_hz=float(target_freq_hz),
        target_zeta=float(target_zeta),
        index=float(prod[i]),
        tightest_freq_hz=float(f[i]),
        freq_hz=f,
        weight=weight,
        bound=bound,
    )


def design_index(
    err, model, target_freq_hz, target_zeta, dt_s, *, structure="smith", beyond_band_error=None, options=()
):
    """The index (float) of :func:`robust_index`, with its arguments, alone; inf when the
    target cannot be designed (no design, so nothing certified): what a target scan and an
    adaptive supervisor compare with 1 / safety, from the kept Q F of :func:`design_weight`."""
    f, bound = _full_bound(err, dt_s, beyond_band_error)
    return _index_on(f, bound, model, target_freq_hz, target_zeta, dt_s, structure, options)


def _index_on(f, bound, model, target_freq_hz, target_zeta, dt_s, structure, options) -> float:
    """:func:`design_index` with the bound on its grid ``f`` already formed (:func:`_full_bound`,
    the same for every target of a scan)."""
    qf = design_weight(model, target_freq_hz, target_zeta, dt_s, f, structure, options)
    return math.inf if qf is None else float(np.max(np.abs(qf) * bound))


# ---------------------------------------------------------------------------------------------
# 3. predicted maximum target
# ---------------------------------------------------------------------------------------------


def _target_grid(lo_hz: float, hi_hz: float, step_hz: float) -> np.ndarray:
    """The scan's targets: ``step_hz`` apart from ``lo_hz``, ending exactly at ``hi_hz``."""
    grid = np.arange(lo_hz, hi_hz + 1e-9, step_hz)
    if grid[-1] < hi_hz - 1e-9:
        grid = np.append(grid, hi_hz)
    return grid


def _bisect(ok, good: float, bad: float, resolution_hz: float) -> float:
    """The edge between a passing target ``good`` and a failing ``bad`` (either order), to
    ``resolution_hz``, on the passing side."""
    while abs(bad - good) > resolution_hz:
        mid = 0.5 * (good + bad)
        if ok(mid):
            good = mid
        else:
            bad = mid
    return good


def _scan_edge(ok, lo_hz: float, hi_hz: float, step_hz: float, resolution_hz: float) -> float:
    """Upper edge of the first interval of [lo, hi] where ``ok`` holds: scan upward on a
    ``step_hz`` grid to the first passing point, on to the first failing one, then bisect.
    NaN when no grid point passes, ``hi`` when none fails after the first pass. (The filtered
    structure fails at very low targets too, where F must undo a slow T0: hence the first
    interval, not the interval from ``lo``.)"""
    grid = _target_grid(lo_hz, hi_hz, step_hz)
    last = None
    for x in grid:
        if ok(float(x)):
            last = float(x)
        elif last is not None:
            return _bisect(ok, last, float(x), resolution_hz)
    return math.nan if last is None else float(grid[-1])


def _scan_intervals(ok, lo_hz: float, hi_hz: float, step_hz: float, resolution_hz: float) -> tuple:
    """Every interval of [lo, hi] where ``ok`` holds, as ((lo, hi), ...): the grid of
    :func:`_scan_edge`, each run of passing points widened by bisection to ``resolution_hz``
    on both sides (an edge at the search's own end stays there). A passing region narrower
    than the grid step can be missed (it is then not certified: the safe side); the index
    varies smoothly with the target, so a failing region inside a passing run narrower than
    2 Hz is not expected, and each interval's ends are where the test itself was made."""
    grid = _target_grid(lo_hz, hi_hz, step_hz)
    passed = [bool(ok(float(x))) for x in grid]

    def bisect(good: float, bad: float) -> float:
        return _bisect(ok, good, bad, resolution_hz)

    out = []
    i = 0
    while i < grid.size:
        if not passed[i]:
            i += 1
            continue
        j = i
        while j + 1 < grid.size and passed[j + 1]:
            j += 1
        a = float(grid[i]) if i == 0 else bisect(float(grid[i]), float(grid[i - 1]))
        b = float(grid[j]) if j == grid.size - 1 else bisect(float(grid[j]), float(grid[j + 1]))
        out.append((a, b))
        i = j + 1
    return tuple(out)


def _check_structure(structure: str) -> str:
    if structure not in structures.STRUCTURES:
        raise ValueError(f"structure must be one of {tuple(structures.STRUCTURES)}, got {structure!r}")
    return structure


def _feasible(
    model: PlantModel, wt: float, zeta: float, dt_s: float, structure: str = "smith", options: tuple = ()
) -> bool:
    """Can ``structure`` be designed for this target (PID reachable at dt_s, filter defined)?"""
    try:
        _design(model, wt, zeta, dt_s, structure, options)
    except ValueError:
        return False
    return True


@dataclass(frozen=True)
class MaxTarget:
    """Predicted maximum target of one structure: index <= 1 / safety up to
    ``max_target_freq_hz``; ``at_max`` is the index at that target."""

    structure: str
    target_zeta: float
    max_target_freq_hz: float
    safety: float
    at_max: RobustIndex | None
    search_hz: tuple[float, float]
    #: every certified interval of targets within ``search_hz``, ((lo, hi), ...), Hz
    intervals: tuple = ()

    def certifies(self, target_freq_hz: float) -> bool:
        """Whether ``target_freq_hz`` lies in one of the certified :attr:`intervals`."""
        return any(lo <= target_freq_hz <= hi for lo, hi in self.intervals)


def max_target(
    err: ModelError,
    model: PlantModel,
    target_zeta: float,
    dt_s: float,
    structure: str = "smith",
    safety: float = SAFETY,
    beyond_band_error: float | None = None,
    search_hz: tuple[float, float] = SEARCH_HZ,
    resolution_hz: float = 0.05,
    options: tuple = (),
) -> MaxTarget:
    """Largest w_t (Hz) with index <= 1 / ``safety`` (module docstring, step 3), and every
    interval of ``search_hz`` that is certified (:attr:`MaxTarget.intervals`).

    The maximum is the upper edge of the first passing interval of ``search_hz`` (see
    :func:`true_onset`); NaN when no target passes. ``options``: the structure's options as
    ((name, value), ...) (a per-plant F; default the structure's own).
    """
    _check_structure(structure)
    safety = _validate.positive("safety", safety)
    if safety < 1.0:
        raise ValueError(f"safety must be >= 1 (the index must stay below 1 / safety), got {safety!r}")
    lo, hi = (float(x) for x in search_hz)
    if not (0 < lo < hi):
        raise ValueError(f"search_hz must be (low, high) with 0 < low < high, got {search_hz!r}")

    f, bound = _full_bound(err, dt_s, beyond_band_error)  # design_index's, formed once for the scan

    def ok(wt: float) -> bool:
        return _index_on(f, bound, model, wt, target_zeta, dt_s, structure, options) * safety <= 1.0

    cache: dict = {}

    def ok_cached(wt: float) -> bool:
        if wt not in cache:
            cache[wt] = ok(wt)
        return cache[wt]

    intervals = _scan_intervals(ok_cached, lo, hi, 2.0, resolution_hz)
    best = intervals[0][1] if intervals else math.nan  # the first interval's edge, as _scan_edge finds it
    at = (
        None
        if math.isnan(best)
        else robust_index(err, model, best, target_zeta, dt_s, structure, beyond_band_error, options)
    )
    return MaxTarget(
        structure=structure,
        target_zeta=float(target_zeta),
        max_target_freq_hz=best,
        safety=safety,
        at_max=at,
        search_hz=(lo, hi),
        intervals=intervals,
    )


def _gain_margin_ok(loop: np.ndarray) -> bool:
    """No crossing of the negative real axis at or beyond -1 by the curve 1 + loop = 0 test:
    every sign change of Im(loop) with Re(loop) < 0 must cross at |loop| < 1."""
    im = loop.imag
    i = np.nonzero(np.sign(im[:-1]) != np.sign(im[1:]))[0]
    for j in i:
        t = im[j] / (im[j] - im[j + 1])
        x = loop[j].real + t * (loop[j + 1].real - loop[j].real)
        if x <= -1.0:
            return False
    return True


def estimated_onset(
    err: ModelError,
    model: PlantModel,
    target_zeta: float,
    dt_s: float,
    structure: str = "smith",
    search_hz: tuple[float, float] = SEARCH_HZ,
    resolution_hz: float = 0.05,
) -> float:
    """Point estimate of the onset: the first w_t at which Q F dM (dM the measured complex error,
    zero beyond the FRF) reaches -1 on the negative real axis, i.e. its gain margin drops to 1."""

    _check_structure(structure)

    def ok(wt: float) -> bool:
        qf = design_weight(model, wt, target_zeta, dt_s, err.freq_hz, structure)
        return qf is not None and _gain_margin_ok(qf * err.error)

    return _scan_edge(ok, *search_hz, 2.0, resolution_hz)


# ---------------------------------------------------------------------------------------------
# exact onset for a known true plant (the reference the prediction is tested against)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LinearPlant:
    """A continuous linear plant x' = A x + B u(t - delay), y = C x, for plants richer than (2)
    (a second mode, an antiresonance-resonance pair). ``from_tf`` takes num/den in descending s."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    delay_s: float

    @classmethod
    def from_tf(cls, num, den, delay_s: float) -> LinearPlant:
        """The plant num(s) / den(s) e^{-s delay_s} (descending powers of s), in controllable form."""
        from scipy.signal import tf2ss

        a, b, c, d = tf2ss(num, den)
        if np.any(np.abs(d) > 0):
            raise ValueError("the plant must be strictly proper (no direct feed-through)")
        return cls(a=a, b=b[:, 0], c=c[0], delay_s=_validate.non_negative("delay_s", delay_s))

    def frequency_response(self, freq_hz) -> np.ndarray:
        """The continuous response at ``freq_hz`` (Hz), delay included."""
        s = 2j * np.pi * np.asarray(freq_hz, float)
        n = self.a.shape[0]
        out = np.array([self.c @ np.linalg.solve(si * np.eye(n) - self.a, self.b) for si in s.ravel()])
        return out.reshape(s.shape) * np.exp(-s * self.delay_s)

    def sampled_q(self, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(num, den) in ascending q = 1/z of the exact ZOH sampling, fractional delay kept
        (the same modified z-transform as :class:`rdht.model.plant.DiscretePlant`)."""
        from scipy.signal import ss2tf  # scipy only for a plant richer than (2)

        ratio = self.delay_s / dt_s
        d = math.floor(ratio + 1e-12)
        eps = max(0.0, ratio - d) * dt_s
        phi, _, gamma_a, gamma_b = van_loan_delayed(self.a, self.b, dt_s, eps)
        nb, den = ss2tf(phi, gamma_b[:, None], self.c[None, :], np.zeros((1, 1)))
        na, _ = ss2tf(phi, gamma_a[:, None], self.c[None, :], np.zeros((1, 1)))
        # descending z of degree n == ascending q after dividing by z^n
        num = np.concatenate([np.zeros(d), nb[0], [0.0]]) + np.concatenate([np.zeros(d + 1), na[0]])
        return num, np.asarray(den, float)

    def sampled_response(self, freq_hz, dt_s: float) -> np.ndarray:
        """The exactly ZOH-sampled response at ``freq_hz`` (Hz), period ``dt_s`` (:meth:`sampled_q`)."""
        num, den = self.sampled_q(dt_s)
        q = np.exp(-2j * np.pi * np.asarray(freq_hz, float) * dt_s)
        return np.polynomial.polynomial.polyval(q, num) / np.polynomial.polynomial.polyval(q, den)


def true_onset(
    plant_q: tuple[np.ndarray, np.ndarray],
    model: PlantModel,
    target_zeta: float,
    dt_s: float,
    structure: str = "smith",
    search_hz: tuple[float, float] = SEARCH_HZ,
    resolution_hz: float = 0.02,
) -> float:
    """The w_t at which the sampled loop designed on ``model`` gets a pole on the unit circle
    with the true plant ``plant_q`` = (Np, Dp) in q: the upper edge of the first interval of
    ``search_hz`` (scanned upward in 0.5 Hz steps) where it is stable. Exact (closed-loop poles)."""

    _check_structure(structure)

    def ok(wt: float) -> bool:
        try:
            pid, filt = _design(model, wt, target_zeta, dt_s, structure, ())
        except ValueError:  # not designable (:func:`_feasible`)
            return False
        return structures.is_stable_with(pid, filt, model, *plant_q)

    return _scan_edge(ok, *search_hz, 0.5, resolution_hz)


# ---------------------------------------------------------------------------------------------
# the certificate of a measured plant, per structure (what ``rdht robust`` reports)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DesignCertificate:
    """One structure: its index at the requested target, and its predicted maximum target
    (safe lower bound) beside the point estimate of the onset."""

    structure: str
    at_target: RobustIndex | None
    max_target: MaxTarget
    estimated_onset_hz: float

    def to_dict(self) -> dict:
        """This design's JSON object (an entry of the certificate's "designs"), NaN as null."""
        a = self.at_target
        m = self.max_target
        return {
            "structure": self.structure,
            "target_freq_hz": None if a is None else a.target_freq_hz,
            "index": None if a is None else a.index,
            "tightest_freq_hz": None if a is None else a.tightest_freq_hz,
            "max_target_freq_hz": _num(m.max_target_freq_hz),
            "index_at_max": None if m.at_max is None else m.at_max.index,
            "tightest_freq_hz_at_max": None if m.at_max is None else m.at_max.tightest_freq_hz,
            "certified_target_freq_hz": [[lo, hi] for lo, hi in m.intervals],
            "estimated_onset_hz": _num(self.estimated_onset_hz),
            "search_hz": list(m.search_hz),
        }


def _num(x: float):
    return None if not math.isfinite(x) else float(x)


@dataclass(frozen=True)
class Certificate:
    """Model error of a measured plant and the certificate of every structure."""

    model: PlantModel
    dt_s: float
    target_freq_hz: float
    target_zeta: float
    error: ModelError
    designs: tuple[DesignCertificate, ...]
    safety: float
    beyond_band_error: float | None

    def design(self, structure: str) -> DesignCertificate:
        """The certificate of ``structure``; KeyError when it was not certified."""
        for d in self.designs:
            if d.structure == structure:
                return d
        raise KeyError(structure)

    def to_dict(self) -> dict:
        """The certificate's JSON object (``rdht robust --json``), the first design at the top level."""
        first = self.designs[0]
        return {
            "max_target_freq_hz": _num(first.max_target.max_target_freq_hz),
            "structure": first.structure,
            "tightest_freq_hz": None if first.at_target is None else first.at_target.tightest_freq_hz,
            "index": None if first.at_target is None else first.at_target.index,
            "target_freq_hz": self.target_freq_hz,
            "target_zeta": self.target_zeta,
            "safety": self.safety,
            "sigmas": self.error.sigmas,
            "delay_error_ms": self.error.delay_error_s * 1e3,
            "beyond_band_error": (
                default_beyond_band_error(self.error) if self.beyond_band_error is None else self.beyond_band_error
            ),
            "model": {
                "freq_hz": self.model.freq_hz,
                "zeta": self.model.zeta,
                "delay_ms_sampled": self.model.delay_s * 1e3,
                "gain": self.model.gain,
            },
            "frf_band_hz": [float(self.error.freq_hz[0]), float(self.error.freq_hz[-1])],
            "max_model_error": float(np.max(np.abs(self.error.error))),
            "max_model_error_freq_hz": float(self.error.freq_hz[int(np.argmax(np.abs(self.error.error)))]),
            "designs": [d.to_dict() for d in self.designs],
        }


def certify(
    frf,
    model_response,
    model: PlantModel,
    target_zeta: float,
    dt_s: float,
    target_freq_hz: float | None = None,
    structures_: tuple[str, ...] | None = None,
    delay_error_s: float = 0.0,
    safety: float = SAFETY,
    sigmas: float = SIGMAS,
    beyond_band_error: float | None = None,
    n_averages=None,
    search_hz: tuple[float, float] = SEARCH_HZ,
) -> Certificate:
    """Model error of ``model`` against ``frf`` and, per structure (default: every registered
    one, the paper's first), the index at ``target_freq_hz`` and the predicted maximum target.

    ``model`` is in the sampled convention (what the predictor uses); ``model_response`` is the
    fitted model's response at ``frf.freq_hz`` in the FRF's own convention.
    """
    target_zeta = _validate.positive("target_zeta", target_zeta)
    dt_s = _validate.positive("dt_s", dt_s)
    err = model_error(frf, model_response, delay_error_s=delay_error_s, sigmas=sigmas, n_averages=n_averages)
    names = tuple(_check_structure(n) for n in (structures_ or structures.STRUCTURES))
    designs = []
    for name in names:
        at = None
        if target_freq_hz is not None and _feasible(model, target_freq_hz, target_zeta, dt_s, name):
            at = robust_index(err, model, target_freq_hz, target_zeta, dt_s, name, beyond_band_error)
        mt = max_target(err, model, target_zeta, dt_s, name, safety, beyond_band_error, search_hz)
        est = estimated_onset(err, model, target_zeta, dt_s, name, search_hz)
        designs.append(DesignCertificate(structure=name, at_target=at, max_target=mt, estimated_onset_hz=est))
    return Certificate(
        model=model,
        dt_s=dt_s,
        target_freq_hz=None if target_freq_hz is None else float(target_freq_hz),
        target_zeta=target_zeta,
        error=err,
        designs=tuple(designs),
        safety=safety,
        beyond_band_error=beyond_band_error,
    )
