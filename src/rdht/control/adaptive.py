"""Adaptive Smith predictor: closed-loop estimation of the plant (2) from a running loop, and
certified, bumpless installation of a new design.

Estimation (:func:`estimate_closed_loop`). In a closed loop the command u = C (r - ...) carries
the measurement noise back into the plant's input, so fitting y = P u directly is biased (the
fit explains part of the noise through u). The setpoint r (plus an optional dither, see
:func:`dither`) is independent of the noise and is used as the instrument, by the two-stage
method (Van den Hof & Schrama, Automatica 29(6), 1993):

1. the map r -> u is estimated as an FIR filter by linear least squares, and the part of u
   explained by r, u_r = G_ru r, is formed: it is a function of r only, uncorrelated with the
   noise;
2. equation (2), sampled exactly (fractional delay, :class:`~rdht.model.plant.DiscretePlant`),
   is fitted from u_r to the measured y by output error: frequency, damping and delay by
   nonlinear least squares, the gain, two initial conditions and an offset projected out
   linearly at each evaluation (variable projection). The noise in y is then orthogonal to the
   regressors, so the estimate is consistent whatever the noise's colour.

Standard errors come from the Jacobian at the optimum with the residual variance, inflated for
the residuals' correlation over time (effective sample size).

Certified updates (:class:`Supervisor`). A new design (same target) is installed only when the
robust-stability index of :mod:`rdht.control.robust` is below 1 / safety for every plant within
``sigmas`` standard errors of the estimate (the model error bound of :func:`estimate_error`);
an estimate that does not move the plant by more than its noise (hysteresis) installs nothing;
an estimate under which the installed design is no longer certified makes it fall back at once
to the fastest target that is.

Installation (:func:`set_coefficients`) is generated from the IR procedure
``rdht.control.equations.SET_COEFFICIENTS``, as the C export's ``rdht_ctl_set_coefficients``:
the integral state absorbs the change of the direct gain at the last error (the rule of
:meth:`TorqueController.retune <rdht.control.controller.TorqueController.retune>`), the
predictor models keep their states (output and its rate, the same quantities in any model)
and the delay line keeps its commands, so the next command is continuous.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from rdht import _validate
from rdht._validate import InputError
from rdht.control import equations as eq
from rdht.control import kernel
from rdht.model.plant import DiscretePlant, PlantModel

#: FIR length of the r -> u stage, samples: covers the closed loop's impulse response (the
#: target loop settles in a few of its periods; a mismatched loop rings longer)
FIR_TAPS = 120
#: largest relative standard error of the frequency, damping and gain, and standard error of
#: the delay in samples, for an estimate to count as informative
INFORMATIVE_FREQ_REL_STD = 0.015
INFORMATIVE_DELAY_STD_SAMPLES = 0.2
INFORMATIVE_ZETA_REL_STD = 0.3
INFORMATIVE_GAIN_REL_STD = 0.1
#: hysteresis: a new design is installed only when two estimates in a row move the plant, each
#: by more than this many standard errors AND by more than these floors (the estimates of a
#: real, slightly nonlinear plant scatter with the excitation more than their standard errors
#: say; a change inside the floors costs the certified design little: the damping, the least
#: reliable figure of a plant with friction, moves the design's index least)
HYSTERESIS_SIGMAS = 4.0
HYSTERESIS_FREQ_REL = 0.025
HYSTERESIS_DELAY_SAMPLES = 0.3
HYSTERESIS_ZETA_REL = 0.5
HYSTERESIS_GAIN_REL = 0.08
#: the certificate's band, Hz: the model error is bounded from the estimate's uncertainty up to
#: the top; beyond it the plant is taken as no better known than at that edge (at least 100 %)
CERTIFY_BAND_HZ = (0.5, 80.0)


# ---------------------------------------------------------------------------------------------
# excitation
# ---------------------------------------------------------------------------------------------


def dither(rms_nm: float, dt_s: float, period_samples: int = 1024, band_hz: tuple[float, float] = (2.0, 80.0)):
    """One period of the dither: a multisine of every DFT line of the period in ``band_hz``
    with Schroeder phases (low crest factor, about 1.7), scaled to ``rms_nm`` (Nm RMS). Added
    to the setpoint periodically (sample k takes ``d[k % period]``); zero mean."""
    rms_nm = _validate.non_negative("rms_nm", rms_nm)
    n = int(period_samples)
    if n < 16:
        raise InputError(f"period_samples must be >= 16, got {period_samples!r}")
    df = 1.0 / (n * dt_s)
    k = np.arange(max(1, math.ceil(band_hz[0] / df)), math.floor(band_hz[1] / df) + 1)
    if k.size == 0:
        raise InputError(f"band_hz {band_hz} holds no DFT line of a {n}-sample period at dt={dt_s!r} s")
    phase = -np.pi * k * (k - 1) / k.size  # Schroeder
    t = np.arange(n)
    x = np.cos(2 * np.pi * np.outer(t, k) / n + phase).sum(axis=1)
    return rms_nm * x / np.sqrt(np.mean(x * x))


# ---------------------------------------------------------------------------------------------
# estimation
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Estimate:
    """A closed-loop estimate of the plant (2), sampled convention (the delay is the one from
    the recorded command to the recorded measurement: what the predictor needs).

    ``informative`` is False when the data do not determine the plant (too little excitation,
    or standard errors beyond :data:`INFORMATIVE_FREQ_REL_STD` and
    :data:`INFORMATIVE_DELAY_STD_SAMPLES`); ``reason`` then says why, in one sentence.
    """

    freq_hz: float
    zeta: float
    delay_s: float
    gain: float
    freq_hz_std: float
    zeta_std: float
    delay_s_std: float
    gain_std: float
    residual_rms_nm: float
    n_samples: int
    dt_s: float
    informative: bool = True
    reason: str = ""

    @property
    def plant(self) -> PlantModel:
        return PlantModel(self.freq_hz, self.zeta, self.delay_s, self.gain)

    def as_dict(self) -> dict:
        return {
            "freq_hz": self.freq_hz,
            "freq_hz_std": self.freq_hz_std,
            "zeta": self.zeta,
            "zeta_std": self.zeta_std,
            "delay_ms_sampled": self.delay_s * 1e3,
            "delay_ms_sampled_std": self.delay_s_std * 1e3,
            "gain": self.gain,
            "gain_std": self.gain_std,
            "residual_rms_nm": self.residual_rms_nm,
            "n_samples": self.n_samples,
            "informative": self.informative,
            "reason": self.reason,
        }


def _fir_fit(r: np.ndarray, u: np.ndarray, taps: int) -> np.ndarray:
    """FIR h (``taps`` taps) and offset c of u[k] = sum_j h_j r[k - j] + c by least squares
    (normal equations, Cholesky), over k >= taps - 1."""
    from numpy.lib.stride_tricks import sliding_window_view
    from scipy.linalg import cho_factor, cho_solve

    reg = sliding_window_view(r, taps)[:, ::-1]  # row k: r[k + taps - 1 - j], j = 0..taps-1
    a = np.empty((reg.shape[0], taps + 1))
    a[:, :taps] = reg
    a[:, taps] = 1.0
    ata = a.T @ a
    ata[np.diag_indices_from(ata)] *= 1.0 + 1e-9  # keeps an exactly periodic r solvable
    return cho_solve(cho_factor(ata), a.T @ u[taps - 1 :])


def _fir_apply(coef: np.ndarray, r: np.ndarray) -> np.ndarray:
    from scipy.signal import lfilter

    taps = coef.size - 1
    return lfilter(coef[:taps], [1.0], r)[taps - 1 :] + coef[taps]


def _instrumented_input(r: np.ndarray, u: np.ndarray, taps: int) -> np.ndarray:
    """u_r = G_ru r over k >= taps - 1, the FIR fitted on the window itself (its estimation
    error leaves a bias of the order taps / samples; see the module docstring)."""
    return _fir_apply(_fir_fit(r, u, taps), r)


def _unit_response(freq_hz: float, zeta: float, delay_s: float, dt_s: float, x: np.ndarray):
    """(response of the unit-gain sampled plant to x from rest, its two free responses)."""
    from scipy.signal import lfilter

    dp = DiscretePlant.from_plant(PlantModel(freq_hz, zeta, delay_s), dt_s)
    a1, a2, m0, m1, m2, _, _ = dp._coefficients
    d = dp.delay_samples
    den = [1.0, a1, a2]
    b = np.zeros(d + 4)
    b[d + 1 : d + 4] = (m0, m1, m2)
    y = lfilter(b, den, x)
    imp = np.zeros(x.size)
    imp[0] = 1.0
    h1 = lfilter([1.0], den, imp)
    h2 = np.concatenate([[0.0], h1[:-1]])
    return y, h1, h2


class _Projected:
    """The output-error residual with the gain, initial conditions and offset projected out."""

    def __init__(self, x: np.ndarray, y: np.ndarray, dt_s: float, skip: int) -> None:
        self.x, self.y, self.dt, self.skip = x, y, dt_s, skip

    def basis(self, th) -> np.ndarray:
        yx, h1, h2 = _unit_response(th[0], th[1], th[2], self.dt, self.x)
        b = np.column_stack([yx, h1, h2, np.ones(yx.size)])
        return b[self.skip :]

    def solve(self, th) -> tuple[np.ndarray, np.ndarray]:
        b = self.basis(th)
        yy = self.y[self.skip :]
        # 4 x 4 normal equations (the columns are scaled alike: responses to the same input)
        gram = b.T @ b
        gram[np.diag_indices_from(gram)] *= 1.0 + 1e-12
        coef = np.linalg.solve(gram, b.T @ yy)
        return coef, yy - b @ coef

    def residual(self, th) -> np.ndarray:
        return self.solve(th)[1]


def _inflation(e: np.ndarray, max_lag: int = 20) -> float:
    """Variance inflation of a mean-like estimate for correlated residuals, 1 + 2 sum rho(l)
    (l <= max_lag, triangular taper), at least 1."""
    e = e - e.mean()
    v = float(e @ e)
    if not v > 0:
        return 1.0
    s = 0.0
    for lag in range(1, min(max_lag, e.size - 1) + 1):
        s += (1.0 - lag / (max_lag + 1)) * float(e[:-lag] @ e[lag:]) / v
    return max(1.0, 1.0 + 2.0 * s)


def estimate_closed_loop(
    r,
    u,
    y,
    dt_s: float,
    start: PlantModel,
    *,
    fir_taps: int = FIR_TAPS,
    instrument: bool = True,
    max_delay_s: float = 0.05,
) -> Estimate:
    """Estimate the plant (2) from a window of a running loop (module docstring).

    Parameters
    ----------
    r, u, y : array_like
        Per sample: the setpoint the controller was given (with the dither), the command it
        sent and the measured torque, Nm; one window, equal lengths (>= 4 fir_taps).
    dt_s : float
        Sample period, s.
    start : PlantModel
        Where the search starts (e.g. the installed model); the search looks at frequencies
        within -30/+30 % and delays within -3/+4 samples of it before polishing.
    fir_taps : int
        Length of the r -> u FIR of stage 1, samples.
    instrument : bool
        True (default): the two-stage estimate through r. False: the naive output-error fit
        from u itself (biased in closed loop; for comparison only).
    max_delay_s : float
        Upper bound of the delay, s.
    """
    from scipy.optimize import least_squares

    dt_s = _validate.positive("dt_s", dt_s)
    r, u, y = (np.ascontiguousarray(v, dtype=float) for v in (r, u, y))
    if not (r.shape == u.shape == y.shape and r.ndim == 1):
        raise InputError(f"r, u and y must be 1-D of one length, got {r.shape}, {u.shape}, {y.shape}")
    n = r.size
    if n < 4 * fir_taps:
        raise InputError(f"a window needs at least {4 * fir_taps} samples ({4 * fir_taps * dt_s:g} s), got {n}")
    if not (np.all(np.isfinite(r)) and np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
        raise InputError("r, u and y must be finite")

    def refuse(reason: str) -> Estimate:
        nan = math.nan
        return Estimate(
            start.freq_hz, start.zeta, start.delay_s, start.gain, nan, nan, nan, nan, nan, n, dt_s, False, reason
        )

    r_ac = r - r.mean()
    if not float(np.sqrt(np.mean(r_ac * r_ac))) > 1e-6:
        return refuse("the setpoint is constant over the window (no excitation); add a dither")
    if instrument:
        x = _instrumented_input(r, u, fir_taps)
        yy = y[fir_taps - 1 :]
    else:
        x, yy = u, y
    d0 = start.delay_s / dt_s
    skip = int(min(max_delay_s / dt_s, d0 + 8)) + 4
    pr = _Projected(x, yy, dt_s, skip)

    # coarse search: the delay on a one-sample grid at the start frequency, then the frequency
    # on a 10 % grid at that delay (the cost is smooth in both once near; the polish does the rest)
    def cost(th) -> float:
        return float(np.sum(pr.residual(th) ** 2))

    def clip_delay(v: float) -> float:
        return min(max_delay_s, max(0.0, v))

    th = (start.freq_hz, start.zeta, start.delay_s)
    best = (cost(th), th)
    for dd in (-3, -2, -1, 1, 2, 3, 4):
        th = (start.freq_hz, start.zeta, clip_delay((d0 + dd) * dt_s))
        best = min(best, (cost(th), th))
    for fr in (0.7, 0.8, 0.9, 1.1, 1.2, 1.3):
        th = (start.freq_hz * fr, start.zeta, best[1][2])
        best = min(best, (cost(th), th))
    nyq = 0.5 / dt_s
    lo = np.array([0.3 * start.freq_hz, 1e-3, 0.0])
    hi = np.array([min(3.0 * start.freq_hz, 0.45 * nyq), 2.0, max_delay_s])
    th0 = np.clip(np.array(best[1], dtype=float), lo + 1e-9, hi - 1e-9)
    sol = least_squares(
        pr.residual, th0, bounds=(lo, hi), x_scale=np.array([1.0, 0.01, dt_s]), method="trf", max_nfev=40
    )
    th = sol.x
    coef, e = pr.solve(th)
    gain = float(coef[0])
    # covariance of (f, zeta, tau, gain, ic1, ic2, offset): full Jacobian at the optimum
    steps = np.array([1e-4 * th[0], 1e-4 * max(th[1], 1e-2), 1e-3 * dt_s])
    b = pr.basis(th)
    jac = np.empty((e.size, 7))
    for j in range(3):
        tp = th.copy()
        tp[j] += steps[j]
        tm = th.copy()
        tm[j] = max(tm[j] - steps[j], 0.0)
        jac[:, j] = coef[0] * (pr.basis(tp)[:, 0] - pr.basis(tm)[:, 0]) / (tp[j] - tm[j])
    jac[:, 3:] = b
    dof = max(1, e.size - 7)
    var = float(e @ e) / dof * _inflation(e)
    try:
        cov = var * np.linalg.inv(jac.T @ jac)
        sd = np.sqrt(np.maximum(np.diag(cov)[:4], 0.0))
    except np.linalg.LinAlgError:
        sd = np.full(4, math.nan)
    est = Estimate(
        float(th[0]),
        float(th[1]),
        float(th[2]),
        abs(gain),
        float(sd[0]),
        float(sd[1]),
        float(sd[2]),
        float(sd[3]),
        float(np.sqrt(np.mean(e * e))),
        n,
        dt_s,
    )
    why = []
    if not gain > 0:
        why.append("the fitted gain is not positive")
    if not est.freq_hz_std <= INFORMATIVE_FREQ_REL_STD * est.freq_hz:
        why.append(
            f"the frequency's standard error is {100 * est.freq_hz_std / est.freq_hz:.2g} % "
            f"(> {100 * INFORMATIVE_FREQ_REL_STD:g} %)"
        )
    if not est.delay_s_std <= INFORMATIVE_DELAY_STD_SAMPLES * dt_s:
        why.append(
            f"the delay's standard error is {est.delay_s_std / dt_s:.2g} samples (> {INFORMATIVE_DELAY_STD_SAMPLES:g})"
        )
    if not est.zeta_std <= INFORMATIVE_ZETA_REL_STD * est.zeta:
        why.append(
            f"the damping's standard error is {100 * est.zeta_std / est.zeta:.2g} % (> {100 * INFORMATIVE_ZETA_REL_STD:g} %)"
        )
    if not est.gain_std <= INFORMATIVE_GAIN_REL_STD * est.gain:
        why.append(
            f"the gain's standard error is {100 * est.gain_std / est.gain:.2g} % (> {100 * INFORMATIVE_GAIN_REL_STD:g} %)"
        )
    if np.any(np.isclose(th, lo, rtol=0, atol=1e-12)) or np.any(np.isclose(th, hi, rtol=0, atol=1e-12)):
        why.append("the fit ended on a bound of its search")
    if why:
        return replace(est, informative=False, reason="not enough excitation: " + "; ".join(why))
    return est


# ---------------------------------------------------------------------------------------------
# installing coefficients while running
# ---------------------------------------------------------------------------------------------


def _generated_set_coefficients():
    """The Python of :data:`rdht.control.equations.SET_COEFFICIENTS`, generated by the same
    back end as the kernel's procedures (plain Python: it runs once per update, not per sample)."""
    from rdht.control import _kernel_generated as gen

    return gen.set_coefficients


_SET_COEFFICIENTS = _generated_set_coefficients()


def set_coefficients(s: np.ndarray, coefficients: dict) -> int:
    """Install ``coefficients`` (every parameter by name) into the kernel array ``s`` between
    two samples, bumplessly (module docstring). Returns 0, or 1 when refused (nothing changed):
    another delay line length ``nb``, a delay ``d`` that does not fit it, a coefficient that is
    not finite."""
    args = [int(coefficients[n]) if eq.FIELDS[n].type == "int" else float(coefficients[n]) for n in eq.PARAMS]
    return int(_SET_COEFFICIENTS(s, *args))


def delay_line_for(max_delay_s: float, dt_s: float) -> int:
    """Delay line length nb that holds any predictor delay up to ``max_delay_s`` (s)."""
    d = math.floor(_validate.non_negative("max_delay_s", max_delay_s) / dt_s + 1e-12)
    if d > eq.MAX_DELAY_SAMPLES:
        raise InputError(f"max_delay_s={max_delay_s!r} s is beyond the delay line's {eq.MAX_DELAY_SAMPLES} samples")
    return d + 2


class AdaptiveController:
    """A :class:`~rdht.control.controller.TorqueController` whose design can change while it
    runs: the same compiled kernel on an array whose delay line holds ``max_delay_s``, so that
    any design with a delay up to it installs with :func:`set_coefficients`.

    Parameters
    ----------
    controller : TorqueController
        The certified design to start from (structure "smith", designed from a target).
    max_delay_s : float
        Longest predictor delay a later design may have, s (the delay line's memory).
    """

    def __init__(self, controller, max_delay_s: float) -> None:
        from rdht.control.controller import TorqueController

        if not isinstance(controller, TorqueController):
            raise TypeError(f"controller must be a TorqueController, got {type(controller).__name__}")
        missing = []
        if controller.model is None or not controller.smith:
            missing.append("a plant model for the predictor")
        if controller.target is None:
            missing.append("the design target (target_freq_hz, target_zeta)")
        if missing:
            raise InputError("adaptation needs " + " and ".join(missing) + " in the controller")
        if controller.structure != "smith":
            raise InputError(
                f"adaptation installs designs of the 'smith' structure only, got {controller.structure!r} "
                "(its F(z) states would not carry over bumplessly)"
            )
        self._base = controller
        self._config = controller.config
        self._target = controller.target
        self.dt = controller.dt
        self.torque_limit = controller.torque_limit
        self.nb = max(delay_line_for(max_delay_s, self.dt), int(controller.coefficients["nb"]))
        coeffs = dict(controller.coefficients, nb=self.nb)
        s = np.zeros(kernel.RING + self.nb)
        for name in eq.PARAMS:
            s[eq.INDEX[name]] = coeffs[name]
        kernel.reset(s, compiled=False)
        kernel.warm(s)
        self._s = s
        ks = kernel.step
        self.step = lambda setpoint, measurement: ks(s, setpoint, measurement)

    def step(self, setpoint: float, measurement: float) -> float:  # pragma: no cover - per instance
        """One sample (the compiled kernel on this controller's array)."""
        return self.step(setpoint, measurement)

    @property
    def state(self) -> np.ndarray:
        return self._s

    @property
    def config(self):
        return self._config

    @property
    def model(self) -> PlantModel:
        return self._config.model

    @property
    def target(self) -> tuple[float, float]:
        return self._target

    @property
    def coefficients(self) -> dict:
        return kernel.read_params(self._s)

    @property
    def fault(self) -> int:
        return int(self._s[kernel.S_FAULT])

    @property
    def last_output(self) -> float:
        return float(self._s[kernel.S_U])

    def reset(self) -> None:
        kernel.reset(self._s)

    def prime(self, command: float) -> None:
        kernel.prime(self._s, float(command))

    def design_coefficients(self, model: PlantModel, target_freq_hz: float) -> tuple[dict, object]:
        """The coefficients of the design (same target damping, same limits) on ``model`` at
        ``target_freq_hz``, with this controller's delay line length."""
        from rdht.control.controller import _tune, check_sampling, check_target

        check_sampling(self.dt, model.delay_s)
        if model.delay_s / self.dt + 2 > self.nb:
            raise InputError(
                f"a predictor delay of {model.delay_s * 1e3:.3g} ms does not fit the delay line of "
                f"{self.nb} samples (max_delay_s)"
            )
        f, z = check_target(model, target_freq_hz, self._target[1], self.dt)
        pid = _tune(model, f, z, self.dt)
        cfg = self._config.replace(pid=pid, model=model)
        return dict(cfg.coefficients(), nb=self.nb), cfg

    def install(self, model: PlantModel, target_freq_hz: float) -> None:
        """Design on ``model`` at ``target_freq_hz`` and install it now, bumplessly."""
        coeffs, cfg = self.design_coefficients(model, target_freq_hz)
        if set_coefficients(self._s, coeffs) != 0:  # validated above: a refusal is a bug
            raise RuntimeError("set_coefficients refused a validated design")
        self._config = cfg
        self._target = (float(target_freq_hz), self._target[1])


# ---------------------------------------------------------------------------------------------
# certified updates
# ---------------------------------------------------------------------------------------------


def estimate_error(est: Estimate, model: PlantModel, dt_s: float, sigmas: float = 2.0, band_hz=CERTIFY_BAND_HZ):
    """Multiplicative error of ``model`` against every plant within ``sigmas`` standard errors
    of ``est``, as a :class:`rdht.control.robust.ModelError` on ``band_hz``:

        bound(w) = |P_est / M - 1| + sigmas sum_i std_i |dP/dtheta_i| / |M|

    over theta = (freq, zeta, delay, gain), in the sampled convention (both sampled exactly at
    ``dt_s``). The sum is the first-order worst case over the box of +/- sigmas std_i."""
    from rdht.control.robust import ModelError

    f = np.linspace(band_hz[0], band_hz[1], 160)
    m = model.discretize(dt_s).frequency_response(f)

    def resp(fr, ze, de, ga):
        return PlantModel(fr, ze, max(de, 0.0), ga).discretize(dt_s).frequency_response(f)

    th = np.array([est.freq_hz, est.zeta, est.delay_s, est.gain])
    sd = np.array([est.freq_hz_std, est.zeta_std, est.delay_s_std, est.gain_std])
    if not np.all(np.isfinite(sd)):
        raise InputError("the estimate has no standard errors (not informative)")
    p = resp(*th)
    spread = np.zeros(f.size)
    for j in range(4):
        h = max(1e-6 * abs(th[j]), 1e-9)
        tp, tm = th.copy(), th.copy()
        tp[j] += h
        tm[j] = max(tm[j] - h, 0.0) if j == 2 else tm[j] - h
        spread += sigmas * sd[j] * np.abs((resp(*tp) - resp(*tm)) / (tp[j] - tm[j]))
    dm = p / m - 1.0
    bound = np.abs(dm) + spread / np.abs(m)
    return ModelError(
        freq_hz=f, error=dm, rel_std=np.zeros(f.size), bound=bound, sigmas=float(sigmas), delay_error_s=0.0
    )


@dataclass(frozen=True)
class Decision:
    """What the supervisor did with one estimate.

    ``action``: "keep" (nothing to do), "update" (a new design at the target installed),
    "fallback" (the installed design was no longer certified: the fastest certified lower
    target installed), "rejected" (the plant moved but no design at the target is certified on
    the estimate), "starved" (not enough excitation: the certified design is kept)."""

    action: str
    model: PlantModel
    target_freq_hz: float
    index: float
    reason: str


@dataclass
class Supervisor:
    """Certified, hysteretic design updates from closed-loop estimates (module docstring).

    Parameters
    ----------
    model : PlantModel
        The installed design's model.
    target_freq_hz, target_zeta : float
        The design target; updates keep it, fallbacks lower the frequency only.
    dt_s : float
    safety : float
        A design is certified when its robust index is <= 1 / safety.
    sigmas : float
        Width of the estimate's uncertainty box, in standard errors.
    min_target_hz : float
        Lowest target a fallback searches.
    max_delay_s : float
        Longest delay a design may have (the delay line); an estimate beyond it cannot be
        designed for and the fallback keeps the installed model.
    """

    model: PlantModel
    target_freq_hz: float
    target_zeta: float
    dt_s: float
    safety: float = 1.2
    sigmas: float = 2.0
    min_target_hz: float = 5.0
    max_delay_s: float = math.inf
    installed_target_hz: float = field(default=math.nan)
    updates: int = 0
    rejected: int = 0
    fallbacks: int = 0
    starved: int = 0

    def __post_init__(self) -> None:
        if math.isnan(self.installed_target_hz):
            self.installed_target_hz = float(self.target_freq_hz)
        self._previous: Estimate | None = None

    def _index(self, est: Estimate, model: PlantModel, wt: float) -> float:
        from rdht.control import robust

        if not robust._feasible(model, wt, self.target_zeta, self.dt_s):
            return math.inf
        err = estimate_error(est, model, self.dt_s, self.sigmas)
        return robust.robust_index(err, model, wt, self.target_zeta, self.dt_s).index

    def _moved(self, est: Estimate) -> bool:
        """``est`` and the estimate before it (informative) both moved from the installed model."""
        prev, self._previous = self._previous, est
        return prev is not None and self._moved_one(est) and self._moved_one(prev)

    def _moved_one(self, est: Estimate) -> bool:
        m, k, dt = self.model, HYSTERESIS_SIGMAS, self.dt_s
        return (
            abs(est.freq_hz - m.freq_hz) > max(k * est.freq_hz_std, HYSTERESIS_FREQ_REL * m.freq_hz)
            or abs(est.delay_s - m.delay_s) > max(k * est.delay_s_std, HYSTERESIS_DELAY_SAMPLES * dt)
            or abs(est.zeta - m.zeta) > max(k * est.zeta_std, HYSTERESIS_ZETA_REL * m.zeta)
            or abs(est.gain - m.gain) > max(k * est.gain_std, HYSTERESIS_GAIN_REL * m.gain)
        )

    def _fastest_certified(self, est: Estimate, model: PlantModel, upto_hz: float) -> float:
        from rdht.control import robust

        err = estimate_error(est, model, self.dt_s, self.sigmas)
        lo = min(self.min_target_hz, upto_hz * 0.99)
        mt = robust.max_target(err, model, self.target_zeta, self.dt_s, safety=self.safety, search_hz=(lo, upto_hz))
        return mt.max_target_freq_hz

    def decide(self, est: Estimate) -> Decision:
        """The action for ``est``; the supervisor's installed design and counters follow it."""
        cur = (self.model, self.installed_target_hz)
        if not est.informative:
            self._previous = None
            self.starved += 1
            return Decision("starved", *cur, math.nan, est.reason or "not enough excitation")
        new = PlantModel(est.freq_hz, est.zeta, min(est.delay_s, self.max_delay_s), est.gain)
        idx_installed = self._index(est, self.model, self.installed_target_hz)
        if not idx_installed * self.safety <= 1.0:
            idx_new = self._index(est, new, self.target_freq_hz) if est.delay_s <= self.max_delay_s else math.inf
            if idx_new * self.safety <= 1.0:
                self._install(new, self.target_freq_hz)
                self.updates += 1
                return Decision(
                    "update",
                    new,
                    self.target_freq_hz,
                    idx_new,
                    f"the installed design is no longer certified (index {idx_installed:.3g}); "
                    "the design at the target is",
                )
            model = new if est.delay_s <= self.max_delay_s else self.model
            wt = self._fastest_certified(est, model, min(self.target_freq_hz, self.installed_target_hz))
            why = f"the installed design is no longer certified (index {idx_installed:.3g})"
            if not math.isfinite(wt):
                wt = self.min_target_hz
                why += f"; no target is certified, falling back to the lowest, {wt:g} Hz"
            else:
                why += f"; fastest certified target {wt:.2f} Hz"
            self._install(model, wt)
            self.fallbacks += 1
            return Decision("fallback", model, wt, self._index(est, model, wt), why)
        moved = self._moved(est)
        if moved and est.delay_s > self.max_delay_s:
            self.rejected += 1
            return Decision(
                "rejected",
                *cur,
                idx_installed,
                f"the estimated delay {est.delay_s * 1e3:.3g} ms does not fit the delay line "
                f"({self.max_delay_s * 1e3:.3g} ms); the installed design is still certified",
            )
        if moved or self.installed_target_hz < self.target_freq_hz:
            idx_new = self._index(est, new, self.target_freq_hz)
            if idx_new * self.safety <= 1.0:
                self._install(new, self.target_freq_hz)
                self.updates += 1
                return Decision(
                    "update", new, self.target_freq_hz, idx_new, "the plant moved; the new design is certified"
                )
            if self.installed_target_hz < self.target_freq_hz:
                wt = self._fastest_certified(est, new, self.target_freq_hz)
                if math.isfinite(wt) and wt > self.installed_target_hz + 0.5:
                    self._install(new, wt)
                    self.updates += 1
                    return Decision("update", new, wt, self._index(est, new, wt), "a faster target is certified again")
                return Decision("keep", *cur, idx_installed, "no faster target is certified yet")
            self.rejected += 1
            return Decision(
                "rejected",
                *cur,
                idx_installed,
                f"the plant moved but the design at the target is not certified on it (index {idx_new:.3g})",
            )
        return Decision("keep", *cur, idx_installed, "no significant change")

    def _install(self, model: PlantModel, wt: float) -> None:
        self._previous = None
        self.model = model
        self.installed_target_hz = float(wt)


# ---------------------------------------------------------------------------------------------
# the adaptation loop: record, estimate on a sliding window, decide, install
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class AdaptSettings:
    """Settings of an adaptation.

    Parameters
    ----------
    window_s : float
        Length of the estimation window, s (>= 4 FIR lengths).
    hop_s : float
        Time between two estimates, s.
    dither_nm : float
        RMS of the dither added to the setpoint, Nm (0: none; see :func:`dither`).
    max_extra_delay_s : float
        How much longer than the starting design's the predictor delay may become, s.
    safety, sigmas : float
        Of the certificate (see :class:`Supervisor`).
    """

    window_s: float = 2.0
    hop_s: float = 0.5
    dither_nm: float = 0.0
    max_extra_delay_s: float = 0.02
    safety: float = 1.2
    sigmas: float = 2.0

    def __post_init__(self) -> None:
        _validate.positive("window_s", self.window_s)
        _validate.positive("hop_s", self.hop_s)
        _validate.non_negative("dither_nm", self.dither_nm)
        _validate.non_negative("max_extra_delay_s", self.max_extra_delay_s)
        _validate.positive("sigmas", self.sigmas)
        if not self.safety >= 1.0:
            raise InputError(f"safety must be >= 1, got {self.safety!r}")
        if self.window_s > 60.0:
            raise InputError(f"window_s must be <= 60 s, got {self.window_s!r}")


#: columns of an adaptation log (``<log>.adapt.csv``): one row per estimate
LOG_COLUMNS = (
    "t_s",
    "freq_hz",
    "freq_hz_std",
    "zeta",
    "zeta_std",
    "delay_ms_sampled",
    "delay_ms_sampled_std",
    "gain",
    "gain_std",
    "informative",
    "action",
    "design_freq_hz",
    "design_zeta",
    "design_delay_ms_sampled",
    "design_gain",
    "design_target_freq_hz",
    "index",
    "reason",
)


class Adaptation:
    """Estimation and certified updates beside a running :class:`AdaptiveController`: what
    runs outside the 1 ms path. :meth:`update` takes the last window of (r, u, y), estimates,
    decides and returns the coefficients to install (None when nothing changes); the caller
    installs them between two samples (:func:`set_coefficients`)."""

    def __init__(self, controller: AdaptiveController, settings: AdaptSettings | None = None) -> None:
        self.settings = settings or AdaptSettings()
        self.controller = controller
        s = self.settings
        self.window = round(s.window_s / controller.dt)
        if self.window < 4 * FIR_TAPS:
            raise InputError(
                f"window_s must be at least {4 * FIR_TAPS * controller.dt:g} s (4 FIR lengths), got {s.window_s!r}"
            )
        self.hop = max(1, round(s.hop_s / controller.dt))
        self.max_delay_s = (controller.nb - 2) * controller.dt
        self.supervisor = Supervisor(
            controller.model,
            *controller.target,
            controller.dt,
            safety=s.safety,
            sigmas=s.sigmas,
            max_delay_s=self.max_delay_s,
        )
        self.rows: list[dict] = []
        self.cpu_s = 0.0  # CPU time spent in update (this thread), s
        self.last: Estimate | None = None
        self.last_decision: Decision | None = None

    def update(self, t_s: float, r, u, y) -> dict | None:
        """One estimate on the window (r, u, y) ending at ``t_s``; the coefficients of a new
        design to install, or None."""
        import time

        t_cpu = time.thread_time()
        sup = self.supervisor
        with _blas_single_threaded():
            est = estimate_closed_loop(r, u, y, self.controller.dt, sup.model, max_delay_s=self.max_delay_s)
            before = (sup.model, sup.installed_target_hz)
            dec = sup.decide(est)
        self.last, self.last_decision = est, dec
        coeffs = None
        if (dec.model, dec.target_freq_hz) != before:
            coeffs, _ = self.controller.design_coefficients(dec.model, dec.target_freq_hz)
        self.cpu_s += time.thread_time() - t_cpu
        m = dec.model
        self.rows.append(
            {
                "t_s": t_s,
                "freq_hz": est.freq_hz,
                "freq_hz_std": est.freq_hz_std,
                "zeta": est.zeta,
                "zeta_std": est.zeta_std,
                "delay_ms_sampled": est.delay_s * 1e3,
                "delay_ms_sampled_std": est.delay_s_std * 1e3,
                "gain": est.gain,
                "gain_std": est.gain_std,
                "informative": int(est.informative),
                "action": dec.action,
                "design_freq_hz": m.freq_hz,
                "design_zeta": m.zeta,
                "design_delay_ms_sampled": m.delay_s * 1e3,
                "design_gain": m.gain,
                "design_target_freq_hz": dec.target_freq_hz,
                "index": dec.index,
                "reason": dec.reason,
            }
        )
        return coeffs

    def install(self, coeffs: dict) -> None:
        """Install what :meth:`update` returned (between two samples, same thread as step)."""
        if set_coefficients(self.controller.state, coeffs) != 0:
            raise RuntimeError("set_coefficients refused a validated design")
        sup = self.supervisor
        self.controller._config = self.controller._config.replace(model=sup.model)
        self.controller._target = (sup.installed_target_hz, self.controller._target[1])

    def summary(self, delay_includes_link: bool) -> dict:
        """The ``"adaptation"`` section of stats.json."""
        sup, est = self.supervisor, self.last
        final = None
        if est is not None:
            final = {
                "freq_hz": _num(est.freq_hz),
                "freq_hz_std": _num(est.freq_hz_std),
                "zeta": _num(est.zeta),
                "zeta_std": _num(est.zeta_std),
                "delay_ms_sampled": _num(est.delay_s * 1e3),
                "delay_ms_sampled_std": _num(est.delay_s_std * 1e3),
                "gain": _num(est.gain),
                "gain_std": _num(est.gain_std),
                "informative": est.informative,
                "delay_includes_link": bool(delay_includes_link),
            }
        return {
            "updates": sup.updates,
            "rejected": sup.rejected,
            "fallbacks": sup.fallbacks,
            "starved": sup.starved,
            "estimates": len(self.rows),
            "window_s": self.settings.window_s,
            "hop_s": self.settings.hop_s,
            "dither_nm": self.settings.dither_nm,
            "cpu_s": self.cpu_s,
            "final_design": {
                "freq_hz": sup.model.freq_hz,
                "zeta": sup.model.zeta,
                "delay_ms_sampled": sup.model.delay_s * 1e3,
                "gain": sup.model.gain,
                "target_freq_hz": sup.installed_target_hz,
            },
            "final_estimate": final,
            "status": (self.last.reason if (self.last is not None and not self.last.informative) else "ok"),
        }


def _num(x: float):
    return float(x) if math.isfinite(x) else None


def _blas_single_threaded():
    """One BLAS thread for the block (threadpoolctl, when installed): the estimate's BLAS calls
    are small, and more threads would compete with the 1 ms loop for the cores."""
    import contextlib

    global _THREADPOOLS
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:
        return contextlib.nullcontext()
    if _THREADPOOLS is None:  # inspecting the loaded libraries costs milliseconds: once
        _THREADPOOLS = ThreadpoolController()
    return _THREADPOOLS.limit(limits=1, user_api="blas")


_THREADPOOLS = None
