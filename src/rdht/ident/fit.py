"""Fit of the second-order-plus-delay model (2) to a measured frequency response.

The criterion is the paper's: minimise the standard deviation of the complex error between
measured and model response over a band (default 1-80 Hz). The start cannot be trapped: a
coarse grid over the whole search space (natural frequency from a quarter of the band's low
end to the Nyquist frequency, damping 0.004-8, every delay up to ``max_delay_s``) is
evaluated at once with matrix products, and the best distinct starts, with the classic
peak/phase-slope guess, are polished by bounded least squares on the exact model (closed-form
responses, no matrix exponential per residual). The result carries a verdict
(``fit_quality``) with its reasons. Standard errors come from the Jacobian with the residual variance, inflated by the
residuals' correlation across frequency (effective sample size), so they stay honest for
windowed or band-averaged FRFs. A fit is a pure function of the band's data and its options:
the last fits are kept by that content (:mod:`rdht._memo`), so asking again costs a digest.

Two model conventions:
- "continuous": the FRF is compared with P(j w) itself, as the paper did; a delay identified
  from sampled data then includes the zero-order hold's half sample.
- "sampled": the FRF is compared with the exact ZOH sampling of P at the data's sample
  period; the delay is the continuous plant's own, which is what the predictor needs
  (its discretization adds the hold again).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from scipy.optimize import least_squares

from rdht import _validate
from rdht._memo import Memo, content_key
from rdht._validate import InputError
from rdht.ident.frf import FrequencyResponse
from rdht.model.plant import DiscretePlant, PlantModel, response_at, sampled_coefficients

# bounds of the search (a fit that ends on one of them is reported as poor)
FREQ_HZ_MIN = 1e-3
ZETA_MIN, ZETA_MAX = 1e-4, 20.0
# a fit whose residual exceeds this fraction of the RMS response does not describe the data
RESIDUAL_MAX = 0.35
# a parameter whose standard error exceeds this fraction of its value is not determined
REL_STD_MAX = 0.5
# evaluations of one least-squares polish (a fit of model-like data converges in 5-40)
MAX_NFEV = 100
# too little coherent data: less than this fraction of the band with coherence >= 0.9
COHERENT_MIN = 0.5
# static gain check of a unit-gain fit: the low-frequency response ratio (data / model) must not
# be shown, at GAIN_SIGMAS standard errors, to lie more than GAIN_TOLERANCE from 1 (the twin's
# own unmodelled dynamics put it about 2 % off; a 10 % gain error moves the loop's crossover by
# about as much)
GAIN_TOLERANCE = 0.1
GAIN_SIGMAS = 3.0
#: the words that start the reason of a failed static gain check
STATIC_GAIN_REASON = "the static gain is not 1"


@dataclass(frozen=True)
class FitResult:
    """An identified plant with its uncertainty and a verdict.

    Attributes
    ----------
    plant : PlantModel
    freq_hz_std, zeta_std, delay_s_std, gain_std : float
        One-sigma standard errors (gain_std is 0 when the gain was fixed at 1); NaN when the
        data do not determine them.
    residual_std : float
        The criterion at the optimum: standard deviation of the complex error.
    band_hz : (float, float)
    model : {"continuous", "sampled"}
        The delay convention of ``plant`` (module docstring).
    covariance : ndarray
        Covariance of (freq_hz, zeta, delay_s[, gain]).
    correlation_inflation : float
        Variance inflation applied for residual correlation across frequency (>= 1).
    n_points : int
    sample_period_s : float or None
    fit_quality : {"good", "poor"}
        "poor" when the fit ended on a bound of the search, a standard error is not finite or
        exceeds half its value, the residual is too large for the model, or too little of the
        band has coherent data; ``reasons`` says which, one sentence each.
    reasons : tuple of str
    """

    plant: PlantModel
    freq_hz_std: float
    zeta_std: float
    delay_s_std: float
    gain_std: float
    residual_std: float
    band_hz: tuple[float, float]
    model: str
    covariance: np.ndarray
    correlation_inflation: float
    n_points: int
    sample_period_s: float | None = None
    extra: dict = field(default_factory=dict)
    fit_quality: str = "good"
    reasons: tuple = ()

    def model_response(self, freq_hz) -> np.ndarray:
        """The fitted model's frequency response at ``freq_hz`` (Hz), in the fit's convention."""
        p = self.plant
        return response(
            np.asarray(freq_hz, float), p.freq_hz, p.zeta, p.delay_s, p.gain, self.model, self.sample_period_s
        )

    def as_dict(self) -> dict:
        """Plain numbers (non-finite ones as None), delays in ms with their convention named."""
        p = self.plant
        d = {
            "freq_hz": p.freq_hz,
            "zeta": p.zeta,
            "delay_ms": p.delay_s * 1e3,  # alias of delay_ms_<model>, the one name: kept for one release
            "gain": p.gain,
            "freq_hz_std": self.freq_hz_std,
            "zeta_std": self.zeta_std,
            "delay_ms_std": self.delay_s_std * 1e3,
            "gain_std": self.gain_std,
            "residual_std": self.residual_std,
            "band_hz": list(self.band_hz),
            "model": self.model,
            "convention": self.model,
            f"delay_ms_{self.model}": p.delay_s * 1e3,
            "n_points": self.n_points,
            "correlation_inflation": self.correlation_inflation,
            "fit_quality": self.fit_quality,
            "reasons": list(self.reasons),
        }
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


# -- the model's frequency response, vectorized over parameters -----------------------------------


def _poles(w, zeta):
    """Poles of w^2 / (s^2 + 2 zeta w s + w^2), complex, broadcasting."""
    r = np.sqrt(np.asarray(zeta * zeta - 1.0, dtype=complex))
    return -w * (zeta - r), -w * (zeta + r)


def _continuous(s, freq_hz, zeta, delay_s, gain):
    """The continuous (2) at ``s`` = 2 pi j f (the one arithmetic of :func:`response` and
    :class:`_Response`)."""
    w = 2 * np.pi * np.asarray(freq_hz, dtype=float)
    return (
        np.asarray(gain, dtype=float)
        * w
        * w
        / (s * s + 2.0 * np.asarray(zeta, dtype=float) * w * s + w * w)
        * np.exp(-s * np.asarray(delay_s, dtype=float))
    )


def response(f, freq_hz, zeta, delay_s, gain, model, dt=None):
    """Response of (2) at ``f`` (Hz), continuous or exactly ZOH-sampled at ``dt``; every
    parameter may be an array (broadcast against ``f`` on the last axis).

    The sampled response is :class:`rdht.model.plant.DiscretePlant`'s, the one sampling of
    the package (closed form in :mod:`rdht.model.sampling`: no matrix exponential, no BLAS)."""
    f = np.asarray(f, dtype=float)
    if model == "continuous":
        return _continuous(2j * np.pi * f, freq_hz, zeta, delay_s, gain)
    params = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (freq_hz, zeta, delay_s, gain)))
    shape = np.broadcast_shapes(params[0].shape, f.shape)
    # one model per index of the leading axes (a parameter is constant along the last one)
    flat = [p.reshape(-1, p.shape[-1])[:, 0].tolist() if p.ndim else [float(p)] for p in params]
    if len(flat[0]) == 1:
        plant = DiscretePlant.from_plant(PlantModel(*(x[0] for x in flat)), dt)
        return np.broadcast_to(plant.frequency_response(f), shape).copy()
    # many models (the grid search): their coefficients, sampled one by one, and every
    # response at once, in DiscretePlant.frequency_response's own arithmetic (tests check it)
    dt = _validate.positive("dt_s", dt)
    out = np.empty(shape, dtype=complex)
    coef = np.array([sampled_coefficients(*x, dt) for x in zip(*flat, strict=True)])  # a1..b2, d
    shift = coef[:, 7].astype(int) + 1
    zi = np.exp(-1j * ((2.0 * np.pi * dt) * f))
    for k in np.unique(shift):  # q^(d+1) by integer power, per whole-sample delay
        rows = np.nonzero(shift == k)[0]
        c = [coef[rows, j].reshape((-1,) + (1,) * f.ndim) for j in range(5)]
        out.reshape((-1, *f.shape))[rows] = response_at(c, zi, zi ** int(k))
    return out


class _Response:
    """The model's response at the fixed frequencies of one fit, as a function of its
    parameters: what depends on the frequencies alone (s, or z^-1 and its integer powers) is
    computed once, the rest in :func:`response`'s own arithmetic, so the values are the same
    to the last bit (a test checks it)."""

    def __init__(self, f: np.ndarray, model: str, dt: float | None):
        self.f, self.model, self.dt = f, model, dt
        if model == "continuous":
            self._s = 2j * np.pi * f
        else:
            self._zi = np.exp(-1j * ((2.0 * np.pi * dt) * f))
            self._zi_powers = {}  # q^(d+1) per whole-sample shift: at most max_delay_s / dt + 1 of them

    def __call__(self, freq_hz: float, zeta: float, delay_s: float, gain: float) -> np.ndarray:
        """The response at the fit's frequencies of (2) with these parameters."""
        if self.model == "continuous":
            return _continuous(self._s, freq_hz, zeta, delay_s, gain)
        c = sampled_coefficients(float(freq_hz), float(zeta), float(delay_s), float(gain), self.dt)
        k = c.delay_samples + 1
        power = self._zi_powers.get(k)
        if power is None:
            power = self._zi_powers[k] = self._zi**k
        return response_at(c, self._zi, power)


class _GridTerms(NamedTuple):
    """The grid search's data-independent terms (read-only arrays): the (w, zeta) grid, the
    delays, their phasors, the delay-free responses G and the two products of G alone."""

    fn: np.ndarray  # (C,) natural frequencies, Hz
    zeta: np.ndarray  # (C,)
    taus: np.ndarray  # (T,) delays, s
    ph: np.ndarray  # (n, T) exp(-j 2 pi f tau)
    g: np.ndarray  # (C, n)
    msum: np.ndarray  # (C, T) sum over frequency of G times the phasor
    mm: np.ndarray  # (C, 1) sum over frequency of |G|^2 (|phasor| = 1)
    mm_centred: np.ndarray  # (C, T) mm - |msum|^2 / n: the "std" criterion's centred mm


@functools.lru_cache(maxsize=8)
def _grid_terms(f_bytes: bytes, model: str, dt: float | None, max_delay_s: float) -> _GridTerms:
    """:class:`_GridTerms` of the grid search at the frequencies ``f_bytes`` (float64 bytes):
    they depend on the frequencies, the convention, the sample period and the delay range
    alone, never on the measured response, so the fits of records of one length and band
    (repeats, seeds, both conventions) share them; each entry holds a few MB."""
    f = np.frombuffer(f_bytes, dtype=float)
    hi = float(f[-1])
    f_top = 0.45 / dt if dt else 20.0 * hi
    fn = np.geomspace(max(FREQ_HZ_MIN * 10, float(f[0]) / 4.0), max(f_top, 2 * hi), 44)
    zeta = np.geomspace(0.004, 8.0, 18)
    fg, zg = (a.ravel() for a in np.meshgrid(fn, zeta, indexing="ij"))
    g = response(f, fg[:, None], zg[:, None], 0.0, 1.0, model, dt)
    dtau = 0.1 / (2 * np.pi * hi)  # phase step of 0.1 rad at the top of the band
    taus = np.arange(0.0, max_delay_s + 0.5 * dtau, dtau)
    ph = np.exp(-2j * np.pi * f[:, None] * taus[None, :])  # (n, T)
    msum = g @ ph
    mm = np.sum(np.abs(g) ** 2, axis=1)[:, None]
    terms = _GridTerms(fg, zg, taus, ph, g, msum, mm, mm - np.abs(msum) ** 2 / f.size)
    for a in terms:
        a.setflags(write=False)
    return terms


# -- the fit ----------------------------------------------------------------------------------------

_THREADPOOLS = None


def _blas_single_threaded():
    """One BLAS thread for the block (threadpoolctl, when installed): the fit's BLAS calls are
    small, and extra threads on a busy machine only wait for each other. Never an
    environment variable: the user's other work keeps its threads."""
    global _THREADPOOLS
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:
        return contextlib.nullcontext()
    if _THREADPOOLS is None:
        _THREADPOOLS = ThreadpoolController()
    return _THREADPOOLS.limit(limits=1, user_api="blas")


def _residual(x, model_at, h, free_gain, criterion, leak=None, coef=None):
    """Stacked real and imaginary error of the model ``model_at`` (a :class:`_Response`);
    with ``leak`` the leakage term is fitted away (``coef`` None) or subtracted with the given
    coefficients."""
    e = h - model_at(x[0], x[1], x[2] * 1e-3, x[3] if free_gain else 1.0)
    if criterion == "std":
        e = e - e.mean()
    r = np.concatenate([e.real, e.imag])
    if leak is not None:
        terms = _leak_terms(x, leak, criterion)
        if coef is None:
            coef = _leak_coefficients(terms, r)
        r = r - np.einsum("ki,i->k", terms["basis"], coef)
    return r


class _Leak(NamedTuple):
    """What the leakage term needs of one record: z^-1 at its frequencies, the input's DFT,
    the numerator's degree and the powers z^-i, i = 0..degree, as columns (n, degree + 1);
    ``kept`` holds the last basis and its normal matrix (:func:`_leak_terms`)."""

    zi: np.ndarray
    u: np.ndarray
    degree: int
    dt: float
    powers: np.ndarray
    kept: dict

    @classmethod
    def of(cls, f, u, degree: int, dt: float) -> _Leak:
        """The leakage term of a record with input DFT ``u`` at ``f`` (Hz), sampled at ``dt``."""
        zi = np.exp(-2j * np.pi * f * dt)
        return cls(zi, u, degree, dt, zi[:, None] ** np.arange(degree + 1)[None, :], {})


def _leak_basis(x, leak, criterion):
    """The record's leakage term, as real basis columns (stacked real and imaginary parts).

    A record that starts at rest and ends in motion is not periodic, so its DFTs obey
    Y(k) = H(z_k) U(k) + I(z_k^-1) / A(z_k^-1), with A the sampled plant's denominator and I
    a real polynomial of degree ~ the delay in samples + 2 (Pintelon & Schoukens, System
    Identification, ch. 6): the FRF Y / U carries I / (A U). Its coefficients enter linearly
    and are solved for in closed form at every evaluation (variable projection)."""
    return _leak_terms(x, leak, criterion)["basis"]


def _leak_terms(x, leak, criterion) -> dict:
    """The basis of :func:`_leak_basis` at ``x``'s natural frequency and damping (the only
    parameters it depends on), kept for the last pair: a finite-difference Jacobian's delay
    and gain columns, and the covariance's, ask for the same one again. Read-only arrays; the
    normal matrix is added by :func:`_leak_coefficients` when first needed."""
    key = (float(x[0]), float(x[1]), criterion)
    if leak.kept.get("key") != key:
        zi, dt = leak.zi, leak.dt
        p1, p2 = _poles(2 * np.pi * x[0], x[1])
        a = (1 - np.exp(p1 * dt) * zi) * (1 - np.exp(p2 * dt) * zi)
        basis = leak.powers / (a * leak.u)[:, None]  # (n, m)
        if criterion == "std":
            basis = basis - basis.mean(axis=0)
        basis = np.concatenate([basis.real, basis.imag])  # (2n, m) real
        basis.setflags(write=False)
        leak.kept.clear()
        leak.kept.update(key=key, basis=basis)
    return leak.kept


def _leak_coefficients(terms: dict, r):
    """Least-squares coefficients of the kept basis (:func:`_leak_terms`) for ``r``, from a
    column-scaled Gram matrix summed without BLAS (einsum): no per-residual BLAS call, no
    thread oversubscription."""
    b = terms["basis"]
    if "normal" not in terms:
        g = np.einsum("ki,kj->ij", b, b)
        scale = np.sqrt(np.maximum(np.diag(g), 1e-300))
        terms["normal"] = (g / np.outer(scale, scale) + 1e-12 * np.eye(g.shape[0]), scale)
    normal, scale = terms["normal"]
    rhs = np.einsum("ki,k->i", b, r)
    try:
        return np.linalg.solve(normal, rhs / scale) / scale
    except np.linalg.LinAlgError:
        return np.zeros(b.shape[1])


def _covariance(x, args, leak, criterion, lower, upper, variance=None):
    """Covariance factor inv(J^T J) of the parameters at ``x`` from the Jacobian of the full
    problem (the nonlinear parameters by central differences and, with leakage, its linear
    coefficients), so the marginal covariance accounts for the nuisance terms; scaled columns."""
    coef = None
    if leak is not None:
        r0 = _residual(x, *args[:-1], None)
        coef = _leak_coefficients(_leak_terms(x, leak, criterion), r0)
    cols = []
    for i in range(x.size):
        step = 1e-6 * max(abs(x[i]), 1e-3)
        xp, xm = x.copy(), x.copy()
        xp[i] = min(x[i] + step, upper[i])
        xm[i] = max(x[i] - step, lower[i])
        cols.append((_residual(xp, *args[:-1], leak, coef) - _residual(xm, *args[:-1], leak, coef)) / (xp[i] - xm[i]))
    jac = np.column_stack(cols)
    if leak is not None:
        jac = np.hstack([jac, -_leak_basis(x, leak, criterion)])
    norm = np.sqrt(np.einsum("ki,ki->i", jac, jac))
    norm = np.where(norm > 0, norm, 1.0)
    js = jac / norm
    try:
        inv = np.linalg.inv(js.T @ js)
    except np.linalg.LinAlgError:
        return np.full((x.size, x.size), np.nan)
    if variance is not None:  # sandwich: (J'J)^-1 J' diag(v) J (J'J)^-1 for unequal noise
        meat = js.T @ (js * variance[:, None])
        inv = inv @ meat @ inv
    inv = inv / np.outer(norm, norm)
    return inv[: x.size, : x.size]


def _criterion(e_stacked: np.ndarray) -> float:
    n = e_stacked.size // 2
    e = e_stacked[:n] + 1j * e_stacked[n:]
    return float(np.sqrt(np.mean(np.abs(e) ** 2)))


def initial_guess(frf: FrequencyResponse, free_gain: bool = False) -> tuple[float, float, float, float]:
    """(freq_hz, zeta, delay_s, gain) from the peak, its height or width, and the phase slope."""
    f, h = frf.freq_hz, frf.response
    mag = np.abs(h)
    low = f <= max(f[0] * 1.5, f[0] + 0.1 * (f[-1] - f[0]))
    gain = float(np.median(mag[low])) if free_gain else 1.0
    ipk = int(np.argmax(mag))
    f_pk = float(f[ipk])
    peak = mag[ipk] / gain
    if peak > 1.05:
        # |H|max = 1 / (2 zeta sqrt(1 - zeta^2))  ->  zeta
        s = 1.0 / (2.0 * peak)
        zeta = math.sqrt(max(1e-8, 0.5 * (1.0 - math.sqrt(max(0.0, 1.0 - 4.0 * s * s)))))
        zeta = min(max(zeta, 1e-3), 0.7)
        fn = f_pk / math.sqrt(max(1e-6, 1.0 - 2.0 * zeta * zeta))
    else:
        # no resonance peak: -90 deg of the second-order part marks w; take zeta ~ 0.7
        zeta = 0.7
        fn = f_pk if ipk > 0 else float(np.sqrt(f[0] * f[-1]))
        half = np.nonzero(mag / gain < 1.0 / math.sqrt(2.0))[0]
        if half.size:
            fn = float(f[half[0]])
    # phase slope of what is left after removing the second-order part
    p0 = PlantModel(freq_hz=fn, zeta=zeta, delay_s=0.0, gain=gain)
    rest = np.unwrap(np.angle(h / p0.frequency_response(f)))
    w = 2 * np.pi * f
    tau = float(-np.sum(w * rest) / np.sum(w * w))
    return fn, zeta, max(tau, 0.0), gain


def _grid_starts(f, h, model, dt, free_gain, criterion, max_delay_s, n_best=3):
    """The best (freq_hz, zeta, delay_s, gain) of a coarse grid over the whole search space,
    evaluated at once: delay-free responses G for every (w, zeta), the delay as a matrix of
    phasors, and the criterion from two matrix products (the gain, when free, and the mean of
    the error, for the "std" criterion, are solved for in closed form)."""
    take = np.unique(np.linspace(0, f.size - 1, min(f.size, 160)).round().astype(int))
    fs_, hs = f[take], h[take]
    grid = _grid_terms(np.ascontiguousarray(fs_, dtype=float).tobytes(), model, dt, float(max_delay_s))
    n = hs.size
    cross_re = ((grid.g * np.conj(hs)[None, :]) @ grid.ph).real  # sum conj(h) m over frequency, (C, T)
    hh = float(np.sum(np.abs(hs) ** 2))
    hsum = complex(np.sum(hs))
    if criterion == "std":
        hh_c, mm_c = hh - abs(hsum) ** 2 / n, grid.mm_centred
        hm_c = cross_re - (np.conj(hsum) * grid.msum).real / n
    else:
        hh_c, mm_c, hm_c = hh, grid.mm + 0 * cross_re, cross_re
    if free_gain:
        k = np.clip(hm_c / np.maximum(mm_c, 1e-300), 1e-6, None)
        cost = hh_c + k * k * mm_c - 2 * k * hm_c
    else:  # the same cost with k = 1 (its products by 1 are exact)
        k = np.ones_like(hm_c)
        cost = hh_c + mm_c - 2 * hm_c
    taus = grid.taus
    # the best delay of every (w, zeta), then the best of those: distinct starts
    it = np.argmin(cost, axis=1)
    best = cost[np.arange(cost.shape[0]), it]
    order = np.argsort(best)
    starts = []
    for c in order:
        cand = (float(grid.fn[c]), float(grid.zeta[c]), float(taus[it[c]]), float(k[c, it[c]]))
        if all(abs(math.log(cand[0] / s[0])) > 0.05 or abs(math.log(cand[1] / s[1])) > 0.2 for s in starts):
            starts.append(cand)
        if len(starts) >= n_best:
            break
    return starts


def fit_sopdt(
    frf: FrequencyResponse,
    band_hz: tuple[float, float] = (1.0, 80.0),
    *,
    model: str | None = None,
    free_gain: bool = False,
    criterion: str = "std",
    max_delay_s: float = 0.05,
    leakage: bool | None = None,
    start: PlantModel | None = None,
) -> FitResult:
    """Identify (w, zeta, tau) of equation (2) from ``frf`` over ``band_hz``.

    Parameters
    ----------
    frf : FrequencyResponse
    band_hz : (float, float)
        Fit band, Hz (default 1-80 Hz, the paper's band of reliable sensing).
    model : {"continuous", "sampled"}, optional
        Model convention (module docstring); default "sampled" when the FRF knows its sample
        period, else "continuous".
    free_gain : bool
        Fit the static gain too (uncalibrated sensors); default: unit gain as in (2).
    criterion : {"std", "rms"}
        "std" (the paper's): standard deviation of the complex error; "rms": its RMS.
    max_delay_s : float
        Upper end of the delay search, s.
    leakage : bool, optional
        Model the leakage (transient) term of a non-periodic record (see
        :func:`_project_out_leakage`); default: when the FRF carries its input's DFT (one
        whole record). Without it, a chirp that ends in motion biases the fit near a sharp
        resonance and leaves a floor in the standard errors (7.6e-4 Hz for the 150 cm plant
        with no noise at all).
    start : PlantModel, optional
        Polish from this plant only, instead of the grid search (e.g. the other convention's
        fit of the same data).

    Returns
    -------
    FitResult
        With ``fit_quality`` "good" or "poor" and the reasons; a poor fit is returned, not
        raised, so the caller decides (``rdht identify`` refuses it unless asked to keep it).
    """
    lo, hi, model, dt = _checked_settings(frf, band_hz, model, criterion)
    b = frf.band(lo, hi)
    npts = b.freq_hz.size
    nparam = 4 if free_gain else 3
    if npts < 2 * nparam:
        raise InputError(
            f"only {npts} FRF points fall in the band {lo:g}-{hi:g} Hz; need at least "
            f"{2 * nparam} (longer record or wider band)"
        )
    max_delay_s = _validate.positive("max_delay_s", max_delay_s)
    if leakage is None:
        leakage = b.input_dft is not None and dt is not None
    if leakage and (b.input_dft is None or dt is None):
        raise InputError("leakage=True needs an FRF from one whole record (it carries the input's DFT)")
    if start is not None:
        start = tuple(float(v) for v in (start.freq_hz, start.zeta, start.delay_s, start.gain))
    # the fit reads the band's frequencies, response, coherence and input DFT, and these options
    settings = (lo, hi, model, dt, bool(free_gain), criterion, max_delay_s, bool(leakage), start)
    key = content_key(("fit_sopdt", *settings), b.freq_hz, b.response, b.coherence, b.input_dft)
    return _FITS.get(key, lambda: _fit_band(b, *settings))


def _fit_copy(stored: FitResult) -> FitResult:
    """A caller's own copy of a memoised fit: its own covariance array and ``extra`` dict."""
    return dataclasses.replace(stored, covariance=stored.covariance.copy(), extra=dict(stored.extra))


#: fits by content (the band's data and every option): a pipeline fits one record more than once
#: (identify, then tune from the same log; both conventions; a report and its figure)
_FITS = Memo(256, _fit_copy)


def clear_caches() -> None:
    """Forget every memoised fit and the grid search's kept responses: for a benchmark that
    times fits from scratch, or a test that swaps part of the implementation."""
    _FITS.clear()
    _grid_terms.cache_clear()


def _fit_band(b, lo, hi, model, dt, free_gain, criterion, max_delay_s, leakage, start) -> FitResult:
    """The fit of the band ``b`` of an FRF with checked settings (:func:`fit_sopdt`)."""
    with _blas_single_threaded():  # the few BLAS calls (grid products, SVDs) on 2 cores shared
        return _fit_checked(b, lo, hi, model, dt, free_gain, criterion, max_delay_s, leakage, start)


def _fit_checked(b, lo, hi, model, dt, free_gain, criterion, max_delay_s, leakage, start) -> FitResult:
    npts = b.freq_hz.size
    nparam = 4 if free_gain else 3
    f, h = b.freq_hz, b.response
    fn_max = (0.5 / dt) * 0.999 if model == "sampled" else max(100.0 * hi, 1e3)
    lower = [FREQ_HZ_MIN, ZETA_MIN, 0.0] + ([1e-6] if free_gain else [])
    upper = [fn_max, ZETA_MAX, max_delay_s * 1e3] + ([np.inf] if free_gain else [])
    if start is not None:
        # one polish from a given plant (e.g. the other convention's fit of the same data)
        starts = [(start[0], start[1], min(start[2], max_delay_s), start[3])]
    else:
        starts = _all_starts(b, model, dt, free_gain, criterion, max_delay_s, fn_max)
    data = (_Response(f, model, dt), h, free_gain, criterion)

    def solve(x0, leak=None):
        """One bounded least-squares polish from ``x0`` (clipped just inside the bounds)."""
        x0 = np.clip(x0, np.array(lower) * (1 + 1e-9) + 1e-12, np.array(upper) * (1 - 1e-9))
        return least_squares(
            _residual,
            x0,
            args=(*data, leak),
            bounds=(lower, upper),
            x_scale="jac",
            xtol=1e-12,
            ftol=1e-12,
            gtol=1e-12,
            max_nfev=MAX_NFEV,
        )

    best = None
    for fn_s, z_s, t_s, g_s in starts:
        sol = solve(np.array([fn_s, z_s, t_s * 1e3, g_s][:nparam]))
        if best is None or sol.cost < best.cost:
            best = sol
    leak = None
    n_leak = 0
    if leakage:
        # refine the best fit with the leakage term; numerator degree: delay in samples + 2 (+ margin)
        n_leak = int(math.floor(best.x[2] * 1e-3 / dt)) + 4
        leak = _Leak.of(f, b.input_dft, n_leak - 1, dt)
        best = solve(best.x, leak)
    x = best.x
    plant = PlantModel(freq_hz=x[0], zeta=x[1], delay_s=x[2] * 1e-3, gain=x[3] if free_gain else 1.0)
    r = best.fun
    dof = max(1, r.size - nparam - n_leak - (2 if criterion == "std" else 0))
    cov, sd, inflation = _parameter_covariance(x, r, (*data, leak), leak, b, criterion, lower, upper, dof)
    rel_res = _criterion(r) / float(np.sqrt(np.mean(np.abs(h) ** 2)))
    reasons = _verdict(x, sd, lower, upper, rel_res, b, free_gain, max_delay_s)
    gain_ratio = gain_ratio_std = math.nan
    if not free_gain:
        gain_ratio, gain_ratio_std = static_gain_ratio(f, h, data[0](x[0], x[1], x[2] * 1e-3, 1.0), x[0])
        reasons += _static_gain_reasons(gain_ratio, gain_ratio_std)
    if best.status == 0:
        reasons.append(f"the least-squares polish did not converge in {MAX_NFEV} evaluations")
    return FitResult(
        plant=plant,
        freq_hz_std=float(sd[0]),
        zeta_std=float(sd[1]),
        delay_s_std=float(sd[2] * 1e-3),
        gain_std=float(sd[3]) if free_gain else 0.0,
        residual_std=_criterion(r),
        band_hz=(lo, hi),
        model=model,
        covariance=cov,
        correlation_inflation=inflation,
        n_points=npts,
        sample_period_s=dt,
        extra={
            "relative_residual": rel_res,
            "starts": len(starts),
            "leakage_terms": n_leak,
            "static_gain_ratio": gain_ratio,
            "static_gain_ratio_std": gain_ratio_std,
        },
        fit_quality="poor" if reasons else "good",
        reasons=tuple(reasons),
    )


def _checked_settings(frf, band_hz, model, criterion):
    """(low, high, model, dt): the fit band, the delay convention (default: sampled for an FRF
    with a sample period) and the FRF's sample period, each checked."""
    lo, hi = (_validate.finite("band_hz", b) for b in band_hz)
    if not (0 <= lo < hi):
        raise InputError(f"band_hz must be (low, high) with 0 <= low < high, got {band_hz!r}")
    if criterion not in ("std", "rms"):
        raise InputError(f"criterion must be 'std' or 'rms', got {criterion!r}")
    if model is None:
        model = "sampled" if frf.sample_period_s is not None else "continuous"
    if model not in ("continuous", "sampled"):
        raise InputError(f"model must be 'continuous' or 'sampled', got {model!r}")
    dt = frf.sample_period_s
    if model == "sampled" and dt is None:
        raise InputError("model='sampled' needs an FRF with a sample period (estimated from records)")
    if dt is not None and hi >= 0.5 / dt:
        raise InputError(f"band_hz upper end {hi:g} Hz must be below the Nyquist frequency {0.5 / dt:g} Hz")
    return lo, hi, model, dt


def _all_starts(b, model, dt, free_gain, criterion, max_delay_s, fn_max) -> list:
    """The polish's starting points: the grid's (:func:`_grid_starts`) and the closed-form
    initial guess (:func:`initial_guess`) moved inside the bounds."""
    starts = _grid_starts(b.freq_hz, b.response, model, dt, free_gain, criterion, max_delay_s)
    fn0, z0, tau0, g0 = initial_guess(b, free_gain)
    starts.append(
        (
            min(max(fn0, 2 * FREQ_HZ_MIN), 0.9 * fn_max),
            min(max(z0, 2 * ZETA_MIN), 0.5 * ZETA_MAX),
            min(tau0, max_delay_s),
            max(g0, 1e-5),
        )
    )
    return starts


def _parameter_covariance(x, r, args, leak, b, criterion, lower, upper, dof):
    """(covariance in SI units, standard errors in the solver's units, correlation inflation)
    of the fitted parameters from the residual ``r`` with ``dof`` degrees of freedom."""
    nparam = len(x)
    s2 = float(r @ r) / dof
    inflation = _correlation_inflation(r)
    with np.errstate(all="ignore"):
        if leak is not None:
            # H1 = Y / U carries output noise N / U: its variance goes as 1 / |U|^2 (a chirp's
            # spectrum ripples near its ends), so the covariance is the sandwich form with
            # v_k = sigma_N^2 / |U_k|^2, sigma_N^2 from the residual weighted by |U_k|^2
            u2 = np.abs(b.input_dft) ** 2
            u2 = np.concatenate([u2, u2]) / np.mean(u2)
            variance = float(np.sum(r * r * u2)) / dof / u2
            cov = _covariance(x, args, leak, criterion, lower, upper, variance) * inflation
        else:
            cov = _covariance(x, args, leak, criterion, lower, upper) * s2 * inflation
        diag = np.diag(cov)
        sd = np.where(diag >= 0, np.sqrt(np.abs(diag)), np.nan)
    scale = np.array([1.0, 1.0, 1e-3, 1.0][:nparam])
    return cov * np.outer(scale, scale), sd, inflation


def _static_gain_reasons(gain_ratio: float, gain_ratio_std: float) -> list[str]:
    """The verdict on the static gain the model fixes at 1: one sentence when the data's low
    end is off by more than GAIN_TOLERANCE by GAIN_SIGMAS standard errors, else none."""
    excess = abs(gain_ratio - 1.0) - GAIN_TOLERANCE
    if excess > GAIN_SIGMAS * gain_ratio_std:  # NaN (too few low-frequency points): no verdict
        return [
            f"{STATIC_GAIN_REASON}: below half the fitted natural frequency the data are "
            f"{gain_ratio:.3g} times the model ({_share(abs(gain_ratio - 1.0))} off, more than "
            f"{GAIN_TOLERANCE:.0%} by {excess / gain_ratio_std:.0f} standard errors)"
        ]
    return []


def _verdict(x, sd, lower, upper, rel_res, b, free_gain, max_delay_s) -> list[str]:
    """Why a fit cannot be trusted, one sentence per cause (empty: a good fit)."""
    names = ["freq_hz", "zeta", "delay", "gain"]
    units = [" Hz", "", " ms", ""]
    out = []
    for i, name in enumerate(names[: len(x)]):
        sides = (("lower", lower[i]), ("upper", upper[i]))
        if name == "delay":
            sides = sides[1:]  # no delay is a plant, not a failure
        for side, bound in sides:
            if math.isfinite(bound) and abs(x[i] - bound) <= 1e-6 * max(abs(bound), 1e-3):
                out.append(f"{name} ended at the {side} bound {bound:g}{units[i]} of the search")
    if not np.all(np.isfinite(sd)):
        out.append("a standard error is not finite: the data do not determine every parameter")
    else:
        for i, name in enumerate(["freq_hz", "zeta"] + (["", "gain"] if free_gain else [])):
            if name and sd[i] > REL_STD_MAX * abs(x[i]):
                out.append(
                    f"the standard error of {name} ({sd[i]:.3g}) exceeds {REL_STD_MAX:.0%} of its value ({x[i]:.3g})"
                )
    if rel_res > RESIDUAL_MAX:
        out.append(
            f"the residual is {_share(rel_res)} of the response, too large for model (2) (at most {RESIDUAL_MAX:.0%})"
        )
    coh = b.coherence[np.isfinite(b.coherence)]
    if coh.size >= max(8, b.freq_hz.size // 2):
        frac = float(np.mean(coh >= 0.9))
        if frac < COHERENT_MIN:
            out.append(
                f"only {frac:.0%} of the band has coherence >= 0.9 (too little coherent data; at least "
                f"{COHERENT_MIN:.0%} needed)"
            )
    return out


def static_gain_ratio(f, h, model_response, freq_hz: float, min_points: int = 8) -> tuple[float, float]:
    """(ratio, standard error) of the measured to the modelled response at low frequency.

    Over the points below half the natural frequency ``freq_hz`` (where model (2) is close to
    its static gain and least sensitive to w and zeta), the mean of Re(h / m) estimates the
    ratio of the true static gain to the model's; its standard error is the scatter's over
    sqrt(n), inflated for the residuals' correlation across frequency. (NaN, NaN) with fewer
    than ``min_points`` such points.
    """
    f = np.asarray(f, dtype=float)
    sel = f <= 0.5 * freq_hz
    if int(sel.sum()) < min_points:
        return math.nan, math.nan
    with np.errstate(all="ignore"):
        d = np.asarray(h)[sel] / np.asarray(model_response)[sel]
    if not np.all(np.isfinite(d)):
        return math.nan, math.nan
    x = d.real
    inflation = _correlation_inflation(np.concatenate([x, d.imag]))
    se = float(np.std(x, ddof=1)) / math.sqrt(x.size) * math.sqrt(inflation)
    return float(np.mean(x)), se


def _share(x: float) -> str:
    """A ratio for a sentence: a percentage, or "N times" when it is large."""
    return f"{x:.0%}" if x < 10 else f"{x:.3g} times"


def _correlation_inflation(r: np.ndarray, max_lag: int = 20) -> float:
    """Variance inflation 1 + 2 sum(rho_k) of the residual sequence (real and imaginary parts
    separately, averaged), summed until the autocorrelation first drops below zero."""
    n = r.size // 2
    total = []
    for part in (r[:n], r[n:]):
        x = part - part.mean()
        v = float(x @ x)
        if v <= 0 or n < 8:
            total.append(1.0)
            continue
        acc = 1.0
        for k in range(1, min(max_lag, n // 4) + 1):
            rho = float(x[:-k] @ x[k:]) / v
            if rho <= 0:
                break
            acc += 2.0 * rho
        total.append(acc)
    return float(max(1.0, np.mean(total)))


def fit_family(frfs: list[FrequencyResponse], band_hz=(1.0, 80.0), each: bool = True, **kwargs) -> dict:
    """Fit a family of records (e.g. bias x amplitude) jointly (one parameter set for all: the
    fit of the family's mean response) and, with ``each``, one by one. Returns
    ``{"joint": FitResult, "each": [FitResult, ...]}`` (``each`` empty when not asked for)."""
    if not frfs:
        raise InputError("frfs must hold at least one FrequencyResponse")
    if len({r.sample_period_s for r in frfs}) != 1:
        raise InputError("all FRFs of a family must share one sample period")
    f = frfs[0].freq_hz
    if not all(r.freq_hz.shape == f.shape and np.allclose(r.freq_hz, f) for r in frfs):
        raise InputError("a joint fit needs all FRFs on one frequency grid")
    coh = np.array([r.coherence for r in frfs])
    mean = FrequencyResponse(
        freq_hz=f,
        response=np.mean([r.response for r in frfs], axis=0),
        coherence=np.min(coh, axis=0),
        n_averages=np.sum([r.n_averages for r in frfs], axis=0),
        sample_period_s=frfs[0].sample_period_s,
    )
    joint = fit_sopdt(mean, band_hz, **kwargs)
    return {"joint": joint, "each": [fit_sopdt(r, band_hz, **kwargs) for r in frfs] if each else []}
