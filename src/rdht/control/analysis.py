"""Analysis of the sampled loop: simulation, closed-loop frequency response, step metrics,
stability and margins.

The loop analysed is the real one: the controller's compiled kernel at its sample period and
a continuous plant with its exact delay driven through a zero-order hold (sampled exactly, so
the sample values are those of the continuous plant, not of an approximation). Poles,
stability, frequency responses and margins are those of the controller's structure: its
model-error filter F(z) (``config.error_filter``, F = 1 for the paper's "smith") included,
through the one description of the loop's polynomials,
:class:`rdht.control.loop.LoopPolynomials`, and the robustness of :mod:`rdht.control.margins`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from rdht._validate import InputError
from rdht.control import kernel, loop, margins
from rdht.control.controller import TorqueController
from rdht.control.margins import DelayMargins, Robustness, default_delay_search_s
from rdht.control.tuning import KbPid, ParallelPid
from rdht.model.plant import DiscretePlant, PlantModel

#: delay offsets per batch of :func:`delay_mismatch_margins` (each batch stops at its first unstable)
_DELAY_CHUNK = margins._DELAY_CHUNK

#: the delay scan's and the robustness report's names, importable from here as before
__all__ = [
    "DelayMargins",
    "LoopResult",
    "Margins",
    "Robustness",
    "StepMetrics",
    "bandwidth_hz",
    "closed_loop_poles",
    "closed_loop_response",
    "default_delay_search_s",
    "delay_free_margins",
    "delay_mismatch_margins",
    "disturbance_response",
    "frequency_margins",
    "is_stable",
    "peak_prominence",
    "ringing",
    "robustness",
    "sampled_delay_free_margins",
    "schur_stable",
    "simulate_loop",
    "sine_fit",
    "step_metrics",
    "zero_phase_lowpass",
]

# ---------------------------------------------------------------------------------------------
# simulation
# ---------------------------------------------------------------------------------------------


def _closed_loop(s, phi, gamma_a, gamma_b, c, d, setpoint, disturbance, noise, y_out, u_out):
    """The controller's kernel against the true plant (ZOH-sampled, state-space): the plant's
    own input delay line holds u[k] + disturbance[k] at position k mod (d + 2), so u[k - d]
    sits at (k + 2) mod (d + 2) and u[k - d - 1] at (k + 1) mod (d + 2)."""
    n = setpoint.size
    nb = d + 2
    buf = np.zeros(nb)
    xa = 0.0
    xb = 0.0
    for k in range(n):
        y = c[0] * xa + c[1] * xb
        y_out[k] = y
        u = kernel.step(s, setpoint[k], y + noise[k])
        u_out[k] = u
        buf[k % nb] = u + disturbance[k]
        ua = buf[(k + 1) % nb]
        ub = buf[(k + 2) % nb]
        na = phi[0, 0] * xa + phi[0, 1] * xb + gamma_a[0] * ua + gamma_b[0] * ub
        xb = phi[1, 0] * xa + phi[1, 1] * xb + gamma_a[1] * ua + gamma_b[1] * ub
        xa = na


@functools.cache
def _compiled_closed_loop():
    """:func:`_closed_loop` compiled by numba (cached on disk), built on the first simulation:
    numba is not imported by the analyses that need none (``rdht tune``)."""
    from numba import njit

    return njit(cache=True, nogil=True)(_closed_loop)


@dataclass(frozen=True)
class LoopResult:
    """Sampled closed-loop run: time (s), setpoint, measured output and command (Nm)."""

    t_s: np.ndarray
    setpoint: np.ndarray
    output: np.ndarray
    command: np.ndarray


def simulate_loop(
    controller: TorqueController,
    plant: PlantModel,
    setpoint,
    input_disturbance=None,
    measurement_noise=None,
    *,
    controller_state: str = "rest",
) -> LoopResult:
    """Run ``controller`` against ``plant`` (continuous, exact delay, ZOH); the plant starts
    at rest.

    Parameters
    ----------
    controller : TorqueController
        Not touched: the loop steps a copy of its kernel array.
    plant : PlantModel
        The true plant.
    setpoint, input_disturbance, measurement_noise : array_like
        Per-sample sequences (Nm); the last two default to zero.
    controller_state : {"rest", "current"}
        "rest" (default): the copy starts with every state cleared (PID, predictor models,
        delay line, fault counters), whatever the controller has been through;
        "current": the copy starts from the controller's present state.
    """
    if controller_state not in ("rest", "current"):
        raise InputError(f"controller_state must be 'rest' or 'current', got {controller_state!r}")
    r = np.ascontiguousarray(setpoint, dtype=float)
    n = r.size
    dist = np.zeros(n) if input_disturbance is None else np.ascontiguousarray(input_disturbance, float)
    noise = np.zeros(n) if measurement_noise is None else np.ascontiguousarray(measurement_noise, float)
    dp = plant.discretize(controller.dt)
    s = controller.state.copy()
    if controller_state == "rest":
        s[kernel.STATE_SLICE] = 0.0  # what TorqueController.reset() clears
    y = np.empty(n)
    u = np.empty(n)
    _compiled_closed_loop()(s, dp.phi, dp.gamma_a, dp.gamma_b, dp.c, dp.delay_samples, r, dist, noise, y, u)
    return LoopResult(t_s=np.arange(n) * controller.dt, setpoint=r, output=y, command=u)


# ---------------------------------------------------------------------------------------------
# step metrics
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StepMetrics:
    """Metrics of a step response to a final value ``final``.

    overshoot_percent: peak above the final value, % of the final value;
    rise_time_s: 10 % to 90 %; settling_time_s: from t = 0 to the last exit of the 2 % band;
    delay_s: first time the response passes 2 % of the final value.
    """

    overshoot_percent: float
    rise_time_s: float
    settling_time_s: float
    peak_time_s: float
    delay_s: float


def step_metrics(t_s, y, final: float = 1.0, band: float = 0.02) -> StepMetrics:
    """:class:`StepMetrics` of the response ``y`` at times ``t_s`` (s) to a step of final value
    ``final``, the settling band ``band`` relative to it (crossings interpolated linearly)."""
    t = np.asarray(t_s, dtype=float)
    y = np.asarray(y, dtype=float) / final
    ipk = int(np.argmax(y))
    overshoot = max(0.0, (y[ipk] - 1.0) * 100.0)

    def first_cross(level: float) -> float:
        idx = np.nonzero(y >= level)[0]
        if idx.size == 0:
            return math.nan
        i = idx[0]
        if i == 0:
            return t[0]
        # linear interpolation between samples
        return t[i - 1] + (level - y[i - 1]) / (y[i] - y[i - 1]) * (t[i] - t[i - 1])

    outside = np.nonzero(np.abs(y - 1.0) > band)[0]
    if outside.size == 0:
        settle = t[0]
    elif outside[-1] == y.size - 1:
        settle = math.nan  # never settled within the record
    else:
        settle = t[outside[-1] + 1]
    return StepMetrics(
        overshoot_percent=overshoot,
        rise_time_s=first_cross(0.9) - first_cross(0.1),
        settling_time_s=settle,
        peak_time_s=t[ipk],
        delay_s=first_cross(band),
    )


# ---------------------------------------------------------------------------------------------
# transfer functions of the sampled loop (polynomials in q = 1/z, ascending powers)
# ---------------------------------------------------------------------------------------------


def _plant_q(dp: DiscretePlant) -> tuple[np.ndarray, np.ndarray]:
    """(num, den) of the sampled (delayed) plant in ascending powers of q = 1/z (2x2 algebra
    written out: no LAPACK in the stability checks)."""
    den, _, num = loop.model_polynomials(dp)
    return num, den


def _loop(controller: TorqueController) -> loop.LoopPolynomials:
    """The controller's loop polynomials: its PID, its predictor model (none without
    predictor) and its model-error filter F(z) (``config.error_filter``; F = 1 for "smith")."""
    return controller.config.loop


def _characteristic_q(controller: TorqueController, plant: PlantModel) -> np.ndarray:
    return _loop(controller).characteristic(*_plant_q(plant.discretize(controller.dt)))


def closed_loop_poles(controller: TorqueController, plant: PlantModel) -> np.ndarray:
    """Poles (in z) of the sampled loop with ``plant`` as the true plant, no saturation: the
    roots of each factor of :meth:`rdht.control.loop.LoopPolynomials.factors` (the plant's
    cancelled pair and the target's taken out exactly, not found again as roots of their
    product), by :func:`rdht.control.loop.poles_z`."""
    known, rest = _loop(controller).factors(*_plant_q(plant.discretize(controller.dt)))
    return np.concatenate([loop.poles_z(c).astype(complex) for c in (*known, rest)])


def schur_stable(char_z) -> np.ndarray:
    """True where every root of a real polynomial lies strictly inside the unit circle.

    ``char_z``: coefficients in descending powers of z, one polynomial per row (leading
    coefficient non-zero). Schur-Cohn-Jury recursion: with r = c_k / c_0 the polynomial is
    Schur stable iff |r| < 1 and (c_i - r c_(k-i)), i < k, is; no roots are computed, and a
    batch of polynomials is tested in one vectorized pass.
    """
    return loop.schur_cohn(np.array(char_z, dtype=float, ndmin=2))


def is_stable(controller: TorqueController, plant: PlantModel) -> bool:
    """Whether the sampled loop with ``plant`` as the true plant is stable
    (:func:`rdht.control.margins.is_stable`, the loop's one stability test)."""
    return margins.is_stable(_loop(controller), plant, controller.dt)


def _responses(controller: TorqueController, plant: PlantModel, freq_hz):
    """(setpoint -> y, input disturbance -> y) of the sampled loop at ``freq_hz``
    (:func:`rdht.control.loop.loop_responses`, the controller's F(z) included)."""
    f = np.asarray(freq_hz, dtype=float)
    z = np.exp(2j * np.pi * f * controller.dt)
    p = plant.discretize(controller.dt).transfer(z, delayed=True)
    cfg = controller.config
    ys, yd = loop.loop_responses(cfg.pid, cfg.error_filter, cfg.predictor(), p, z)
    return ys.reshape(f.shape), yd.reshape(f.shape)


def closed_loop_response(controller: TorqueController, plant: PlantModel, freq_hz) -> np.ndarray:
    """Frequency response setpoint -> measured output of the sampled loop (no saturation)."""
    return _responses(controller, plant, freq_hz)[0]


def disturbance_response(controller: TorqueController, plant: PlantModel, freq_hz) -> np.ndarray:
    """Frequency response input disturbance (added to the command) -> measured output."""
    return _responses(controller, plant, freq_hz)[1]


# ---------------------------------------------------------------------------------------------
# margins
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Margins:
    """Margins of an open loop L: phase margin (deg) at the gain crossover (Hz), gain margin
    (abs, inf if the phase never reaches -180 deg) at the phase crossover (Hz)."""

    phase_margin_deg: float
    crossover_hz: float
    gain_margin: float
    phase_crossover_hz: float


def _margins(loop, f_lo: float, f_hi: float) -> Margins:
    from scipy.optimize import (
        brentq,  # slow to import: only where a margin is searched
    )

    f = np.logspace(np.log10(f_lo), np.log10(f_hi), 4000)
    lf = loop(f)
    mag = np.abs(lf)
    ph = np.unwrap(np.angle(lf))
    pm, fc = math.nan, math.nan
    idx = np.nonzero((mag[:-1] >= 1.0) & (mag[1:] < 1.0))[0]
    if idx.size:
        i = idx[0]
        fc = brentq(lambda x: abs(loop(np.array([x]))[0]) - 1.0, f[i], f[i + 1])
        ang = np.interp(fc, f, ph)
        pm = math.degrees(ang) + 180.0
    gm, fp = math.inf, math.nan
    idx = np.nonzero((ph[:-1] > -np.pi) & (ph[1:] <= -np.pi))[0]
    if idx.size:
        i = idx[0]
        fp = brentq(lambda x: np.interp(x, f, ph) + np.pi, f[i], f[i + 1])
        gm = 1.0 / abs(loop(np.array([fp]))[0])
    return Margins(phase_margin_deg=pm, crossover_hz=fc, gain_margin=gm, phase_crossover_hz=fp)


def delay_free_margins(gains: KbPid | ParallelPid, plant: PlantModel) -> Margins:
    """Margins of the continuous delay-free loop C(s) P_p0(s) of the paper's design, exact:
    L = N/D is rational, so the crossovers are roots of |N(jw)|^2 - |D(jw)|^2 and of
    Im N(jw) conj(D(jw)), and the unwrapped phase is a sum of factor angles (searched, as the
    sampled margins are, from 0.01 Hz to 10 kHz)."""
    kb = gains.to_kb() if isinstance(gains, ParallelPid) else gains
    w = plant.omega_rad_s
    num = plant.gain * w * w * kb.numerator()
    den = np.polymul([kb.tf_s, 1.0, 0.0], [1.0, 2.0 * plant.zeta * w, w * w])
    return _rational_margins(num, den, 2 * math.pi * 0.01, 2 * math.pi * 1e4)


def _rational_margins(num, den, w_lo: float, w_hi: float) -> Margins:
    """Exact margins of L(s) = num(s) / den(s) (descending powers of s) for w in [w_lo, w_hi]."""
    num = np.trim_zeros(np.asarray(num, float), "f")
    den = np.trim_zeros(np.asarray(den, float), "f")
    zeros, poles = np.roots(num), np.roots(den)
    lead = num[0] / den[0]

    def on_jw(c):  # c(s) at s = j w as a complex polynomial in w (descending)
        return c * (1j) ** np.arange(c.size - 1, -1, -1)

    def mag(x):
        return np.abs(np.polyval(num, 1j * x) / np.polyval(den, 1j * x))

    def phase(x):  # continuous in w > 0: every factor (j w - r) keeps its angle branch
        x = np.asarray(x, float)[..., None]
        return np.angle(lead) + np.sum(np.angle(1j * x - zeros), axis=-1) - np.sum(np.angle(1j * x - poles), axis=-1)

    def positive_real_roots(c):
        r = np.roots(np.trim_zeros(c, "f"))
        r = r[np.abs(r.imag) <= 1e-9 * np.abs(r)].real
        return np.sort(r[(r >= w_lo) & (r <= w_hi)])

    nj, dj = on_jw(num), on_jw(den)
    pm, fc = math.nan, math.nan
    mag2 = np.polysub(np.polymul(nj, nj.conj()), np.polymul(dj, dj.conj())).real
    for x in positive_real_roots(mag2):
        if mag(x * (1 - 1e-7)) >= 1.0 > mag(x * (1 + 1e-7)):  # first crossing downwards
            fc = float(x) / (2 * math.pi)
            pm = math.degrees(float(phase(x))) + 180.0
            break
    gm, fp = math.inf, math.nan
    for x in positive_real_roots(np.polymul(nj, dj.conj()).imag):
        ph = float(phase(x))
        if abs(ph + math.pi) < 1e-6 and float(phase(x * (1 + 1e-7))) <= -math.pi:
            fp = float(x) / (2 * math.pi)
            gm = 1.0 / float(mag(x))
            break
    return Margins(phase_margin_deg=pm, crossover_hz=fc, gain_margin=gm, phase_crossover_hz=fp)


def sampled_delay_free_margins(controller: TorqueController) -> Margins:
    """Margins of the sampled delay-free loop C(z) P0(z) the Smith predictor realizes: the loop
    broken at the plant input, C (M0 + F (P - Md)), on the exact model (P = Md), so the same for
    every F(z)."""
    dm = controller.model.discretize(controller.dt)
    nyq = 0.5 / controller.dt
    return _margins(
        lambda f: controller.pid.frequency_response(f) * dm.frequency_response(f, delayed=False), 0.01, nyq * 0.999
    )


def delay_mismatch_margins(
    controller: TorqueController, search_s: float | None = None, resolution_s: float = 1e-6
) -> DelayMargins:
    """Delay margins of the predictor loop against a wrong plant delay (plant = model but tau):
    :func:`rdht.control.margins.delay_margins` of the controller's loop, searched to
    ``search_s`` (default :func:`rdht.control.margins.default_delay_search_s` for the
    controller's target)."""
    model = controller.model
    if search_s is None:
        target = controller.target
        search_s = default_delay_search_s(model, None if target is None else target[0])
    return margins.delay_margins(_loop(controller), model, controller.dt, search_s, resolution_s, _DELAY_CHUNK)


def _designed_model(controller: TorqueController, what: str) -> PlantModel:
    if controller.model is None:
        raise InputError(f"{what} needs the plant model the controller was designed from")
    return controller.model


def robustness(
    controller: TorqueController,
    freq_errors=margins.FREQ_ERRORS,
    search_s: float | None = None,
    resolution_s: float = 1e-6,
) -> Robustness:
    """Delay-mismatch margins (searched to ``search_s`` from the model's delay, default
    :func:`rdht.control.margins.default_delay_search_s` for the controller's target) and
    stability for true natural frequencies model.freq_hz * (1 + e), e in ``freq_errors``
    (:func:`rdht.control.margins.robustness` of the controller's loop)."""
    model = _designed_model(controller, "robustness")
    if search_s is None:
        target = controller.target
        search_s = default_delay_search_s(model, None if target is None else target[0])
    return margins.robustness(_loop(controller), model, controller.dt, freq_errors, search_s, resolution_s)


def frequency_margins(controller: TorqueController, step: float = 0.02, limit: float = 0.5) -> tuple[float, float]:
    """(minus, plus): how far the true natural frequency may fall below (minus <= 0) or rise
    above (plus >= 0) the model's, relative, with the loop stable at every point of a ``step``
    grid from the model outwards (searched to +/- ``limit``; an edge equal to it: none found)."""
    model = _designed_model(controller, "frequency_margins")
    return margins.frequency_margins(_loop(controller), model, controller.dt, step, limit)


def ringing(t_s, y, final: float, floor: float = 1e-3) -> tuple[float, float]:
    """(frequency Hz, damping ratio) of the oscillation of ``y`` about ``final``, from the
    successive extrema (logarithmic decrement) at least ``floor`` x the largest |y - final|
    (below it: rounding or noise, whose extrema say nothing of a mode's damping). NaN when
    fewer than four alternating extrema are that large: with the default 1e-3 a single mode
    of damping above ~0.65 decays below the floor within three half periods."""
    t = np.asarray(t_s, float)
    x = np.asarray(y, float) - final
    big = np.abs(x[1:-1]) >= floor * np.max(np.abs(x))
    i = (
        np.nonzero(
            big & (np.abs(x[1:-1]) >= np.abs(x[:-2])) & (np.abs(x[1:-1]) > np.abs(x[2:])) & (np.sign(x[1:-1]) != 0)
        )[0]
        + 1
    )
    # keep alternating-sign extrema only
    ext = []
    for j in i:
        if not ext or np.sign(x[j]) != np.sign(x[ext[-1]]):
            ext.append(j)
        elif abs(x[j]) > abs(x[ext[-1]]):
            ext[-1] = j
    ext = np.asarray(ext)
    if ext.size < 4:
        return math.nan, math.nan
    amp = np.abs(x[ext])
    half_periods = np.diff(t[ext])
    freq = 1.0 / (2.0 * np.mean(half_periods))
    # amplitude per half period: exp(-zeta w_n T/2); fit a line to log(amp)
    slope = np.polyfit(t[ext], np.log(amp), 1)[0]
    sigma = -slope
    wd = 2 * np.pi * freq
    zeta = sigma / math.hypot(sigma, wd)
    return freq, zeta


def sine_fit(t_s, y, freq_hz: float) -> tuple[float, float, float]:
    """Least-squares fit y ~ offset + a sin(2 pi f t) + b cos(2 pi f t); returns
    (amplitude, phase_rad, offset) of amplitude * sin(2 pi f t + phase) + offset."""
    t = np.asarray(t_s, float)
    w = 2 * np.pi * freq_hz
    m = np.column_stack([np.ones_like(t), np.sin(w * t), np.cos(w * t)])
    from threadpoolctl import threadpool_limits

    # a tall n x 3 least squares, called once per frequency of a sweep: one BLAS thread, as
    # threads only oversubscribe a busy machine at this size
    with threadpool_limits(limits=1, user_api="blas"):
        coef, *_ = np.linalg.lstsq(m, np.asarray(y, float), rcond=None)
    off, a, b = coef
    return float(math.hypot(a, b)), float(math.atan2(b, a)), float(off)


def bandwidth_hz(freq_hz, response, level: float = 1 / math.sqrt(2)) -> float:
    """First frequency where |response| falls below ``level`` times its low-frequency value
    (linear interpolation; NaN if it never does)."""
    f = np.asarray(freq_hz, float)
    mag = np.abs(np.asarray(response))
    ref = float(np.median(mag[: max(3, f.size // 50)]))
    below = np.nonzero(mag < level * ref)[0]
    if below.size == 0 or below[0] == 0:
        return math.nan
    i = below[0]
    x0, x1 = mag[i - 1] / ref, mag[i] / ref
    return float(f[i - 1] + (level - x0) / (x1 - x0) * (f[i] - f[i - 1]))


def zero_phase_lowpass(y, fs_hz: float, cutoff_hz: float, order: int = 4) -> np.ndarray:
    """Butterworth low-pass run forward and backward (no phase lag): measurement clean-up for
    step metrics of noisy records."""
    from scipy.signal import butter, sosfiltfilt

    sos = butter(order, cutoff_hz, fs=fs_hz, output="sos")
    return sosfiltfilt(sos, np.asarray(y, float))


def peak_prominence(freq_hz, response, lo_hz: float, hi_hz: float, base_lo_hz: float) -> tuple[float, float]:
    """(frequency, prominence) of the largest |response| in [lo, hi]: its ratio to the smallest
    |response| between ``base_lo_hz`` and the peak (1 means no peak)."""
    f = np.asarray(freq_hz, float)
    mag = np.abs(np.asarray(response))
    m = (f >= lo_hz) & (f <= hi_hz)
    if not np.any(m):
        return math.nan, math.nan
    i = np.nonzero(m)[0][np.argmax(mag[m])]
    base = (f >= base_lo_hz) & (f <= f[i])
    return float(f[i]), float(mag[i] / np.min(mag[base]))
