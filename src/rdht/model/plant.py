"""The second-order-plus-delay plant of equation (2): exact responses and exact sampling.

P_p(s) = gain * w^2 / (s^2 + 2 zeta w s + w^2) * exp(-tau s). Frequency responses use the
exact delay exp(-j w tau) (never Pade); discretization is the exact zero-order-hold sampling,
with the delay split into whole samples and a fractional remainder handled by the modified
z-transform, so that a 3.75 ms delay at 1 kHz is exactly 3.75 samples.

Delay convention (one story for the API, the files and the command line): a model's
``delay_s`` is always the plant's own pure delay, the "sampled" convention that the exact
sampling and the Smith predictor use. The paper's Table I prints the "continuous" convention,
the delay of a continuous model fitted to a sampled FRF, which includes the zero-order hold's
half sample: sampled = continuous - dt / 2. A delay in that convention enters through
:meth:`PlantModel.from_continuous` (as ``rdht tune --delay-ms`` takes it, by default) or
:meth:`PlantModel.from_table1`, so ``TorqueController.design(PlantModel.from_table1(150), ...)``
and ``rdht tune --delay-ms 3.75`` build the same predictor (3.25 ms at 1 kHz).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from rdht import _validate
from rdht._memo import cached_call
from rdht._validate import InputError
from rdht.model import sampling
from rdht.model.constants import SAMPLE_PERIOD_S, TABLE_I

#: distinct (class, plant, period, delay handling) samplings kept by :func:`_sampled` (a fit's
#: grid search samples a few hundred plants once each; designs reuse a few)
_SAMPLED_CACHE_SIZE = 4096


@dataclass(frozen=True)
class PlantModel:
    """Second-order-plus-delay model, equation (2) of the paper.

    Parameters
    ----------
    freq_hz : float
        Undamped natural frequency w / (2 pi), Hz, > 0.
    zeta : float
        Damping ratio, > 0 (lightly damped plants have 0.05-0.2).
    delay_s : float
        Pure delay tau, s, >= 0: the sampled convention (module docstring; a delay in Table I's
        continuous convention goes through :meth:`from_continuous`).
    gain : float
        Static gain, default 1 (the paper's unit-gain assumption), > 0.

    Examples
    --------
    >>> p = PlantModel(freq_hz=32.02, zeta=0.0831, delay_s=3.75e-3)
    >>> round(float(abs(p.frequency_response([0.0])[0])), 12)
    1.0
    """

    freq_hz: float
    zeta: float
    delay_s: float
    gain: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "freq_hz", _validate.positive("freq_hz", self.freq_hz))
        object.__setattr__(self, "zeta", _validate.positive("zeta", self.zeta))
        object.__setattr__(self, "delay_s", _validate.non_negative("delay_s", self.delay_s))
        object.__setattr__(self, "gain", _validate.positive("gain", self.gain))

    # -- presets ---------------------------------------------------------------------------
    @classmethod
    def from_continuous(cls, freq_hz: float, zeta: float, delay_s: float, dt_s: float, gain: float = 1.0) -> PlantModel:
        """The plant from a delay in the continuous convention (Table I's, which includes the
        zero-order hold's half sample), sampled at ``dt_s``: its pure delay is
        ``delay_s - dt_s / 2``.

        Parameters
        ----------
        freq_hz, zeta, gain : float
            As the class.
        delay_s : float
            Continuous-convention delay, s, >= dt_s / 2.
        dt_s : float
            Sample period the model is used at, s, > 0.

        Examples
        --------
        >>> PlantModel.from_continuous(32.02, 0.0831, 3.75e-3, 1e-3).delay_s
        0.00325
        """
        dt_s = _validate.positive("dt_s", dt_s)
        delay_s = _validate.non_negative("delay_s", delay_s)
        d = delay_s - 0.5 * dt_s
        if d < -1e-15:
            raise InputError(
                f"a continuous-convention delay of {delay_s:g} s is shorter than half the sample period "
                f"dt={dt_s:g} s, so the sampled-convention delay would be negative"
            )
        # rounded to 1e-15 s, far below any delay known: 3.75 ms - 0.5 ms is 3.25 ms, not 3.2500000000000003
        return cls(freq_hz=freq_hz, zeta=zeta, delay_s=round(max(d, 0.0), 15), gain=gain)

    @classmethod
    def from_table1(cls, hose_cm: int, dt_s: float = SAMPLE_PERIOD_S) -> PlantModel:
        """The plant identified in the paper's Table I for a hose of 100, 150 or 200 cm, for a
        loop sampled at ``dt_s`` (default 1 ms, the paper's).

        Table I prints its delays in the continuous convention; the model's ``delay_s`` is the
        sampled one, Table I's minus ``dt_s / 2`` (:meth:`from_continuous`): 3.25 ms for the
        150 cm hose at 1 kHz, the predictor ``rdht tune --delay-ms 3.75`` builds. Table I's own
        numbers are :data:`rdht.model.constants.TABLE_I`.
        """
        if hose_cm not in TABLE_I:
            raise InputError(f"hose_cm must be one of {sorted(TABLE_I)} (Table I), got {hose_cm!r}")
        f, z, d_ms = TABLE_I[hose_cm]
        return cls.from_continuous(f, z, d_ms * 1e-3, dt_s)

    # -- derived -----------------------------------------------------------------------------
    @property
    def omega_rad_s(self) -> float:
        """Natural frequency in rad/s (``2 pi freq_hz``)."""
        return 2.0 * np.pi * self.freq_hz

    def delay_free(self) -> PlantModel:
        """P_p0 of (2): the same plant without its delay."""
        return PlantModel(freq_hz=self.freq_hz, zeta=self.zeta, delay_s=0.0, gain=self.gain)

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Delay-free (A, B, C) with states (y, dy/dt), so that y = C x exactly."""
        w, z = self.omega_rad_s, self.zeta
        a = np.array([[0.0, 1.0], [-w * w, -2.0 * z * w]])
        b = np.array([0.0, self.gain * w * w])
        c = np.array([1.0, 0.0])
        return a, b, c

    # -- responses ---------------------------------------------------------------------------
    def frequency_response(self, freq_hz) -> np.ndarray:
        """Complex response at ``freq_hz`` (Hz), exact delay exp(-j w tau)."""
        f = np.asarray(freq_hz, dtype=float)
        s = 2j * np.pi * f
        w, z = self.omega_rad_s, self.zeta
        return self.gain * w * w / (s * s + 2.0 * z * w * s + w * w) * np.exp(-s * self.delay_s)

    def step_response(self, t_s) -> np.ndarray:
        """Exact continuous unit-step response at times ``t_s`` (s), zero before the delay."""
        t = np.asarray(t_s, dtype=float) - self.delay_s
        w, z = self.omega_rad_s, self.zeta
        y = np.zeros_like(t)
        m = t > 0
        tt = t[m]
        if z < 1.0:
            wd = w * np.sqrt(1.0 - z * z)
            y[m] = 1.0 - np.exp(-z * w * tt) * (np.cos(wd * tt) + z * w / wd * np.sin(wd * tt))
        elif z == 1.0:
            y[m] = 1.0 - np.exp(-w * tt) * (1.0 + w * tt)
        else:
            r = np.sqrt(z * z - 1.0)
            p1, p2 = -w * (z - r), -w * (z + r)
            y[m] = 1.0 + (p2 * np.exp(p1 * tt) - p1 * np.exp(p2 * tt)) / (p1 - p2)
        return self.gain * y

    def poles(self) -> np.ndarray:
        """Continuous poles, rad/s."""
        return np.roots([1.0, 2.0 * self.zeta * self.omega_rad_s, self.omega_rad_s**2])

    # -- interop (python-control is optional: pip install rdht[control]) ---------------------
    def transfer_coefficients(self) -> tuple[np.ndarray, np.ndarray]:
        """(num, den) of the delay-free part in descending powers of s:
        gain w^2 / (s^2 + 2 zeta w s + w^2)."""
        w = self.omega_rad_s
        return np.array([self.gain * w * w]), np.array([1.0, 2.0 * self.zeta * w, w * w])

    def to_scipy(self, pade_order: int | None = None) -> LtiWithDelay:
        """The plant as a ``scipy.signal.lti`` transfer function and its delay.

        Parameters
        ----------
        pade_order : int, optional
            None (default): ``system`` is the delay-free part and ``delay_s`` the exact
            delay tau, to be applied as exp(-j w tau) (lti has no delay). An integer n >= 1:
            ``system`` includes the (n, n) Pade approximant of exp(-tau s) and ``delay_s`` is 0.

        Examples
        --------
        >>> sys, delay_s = PlantModel(freq_hz=32.02, zeta=0.0831, delay_s=3.75e-3).to_scipy()
        >>> round(float(abs(sys.freqresp([1e-3])[1][0])), 9), delay_s
        (1.0, 0.00375)
        """
        from scipy.signal import lti

        num, den = self._with_pade(pade_order)
        return LtiWithDelay(lti(num, den), 0.0 if pade_order is not None else self.delay_s)

    def to_control(self, pade_order: int | None = None) -> LtiWithDelay:
        """The plant as a ``control.TransferFunction`` and its delay (see :meth:`to_scipy`
        for ``pade_order``; the Pade approximant is the one ``control.pade`` gives)."""
        control = _import_control("to_control")
        num, den = self.transfer_coefficients()
        system = control.tf(num, den)
        if pade_order is None:
            return LtiWithDelay(system, self.delay_s)
        _check_pade_order(pade_order)
        if self.delay_s == 0.0:
            return LtiWithDelay(system, 0.0)
        return LtiWithDelay(system * control.tf(*control.pade(self.delay_s, pade_order)), 0.0)

    @classmethod
    def from_control(cls, system, delay_s: float = 0.0) -> PlantModel:
        """The plant (2) from a continuous SISO ``control`` system (TransferFunction or
        StateSpace) of the form g w^2 / (s^2 + 2 zeta w s + w^2), plus the delay ``delay_s``
        (s) that python-control keeps outside the system; or the :class:`LtiWithDelay` that
        :meth:`to_control` returns (its delay then comes with it).

        Raises ValueError when the system is discrete-time, not SISO, not exactly second
        order without zeros, or has a non-positive w, zeta or gain.
        """
        control = _import_control("from_control")
        if isinstance(system, LtiWithDelay):  # what to_control() returns: the round trip
            if delay_s != 0.0:
                raise InputError(
                    f"from_control got an LtiWithDelay (delay {system.delay_s!r} s) and delay_s="
                    f"{delay_s!r}; give the delay once"
                )
            system, delay_s = system.system, system.delay_s
        if not isinstance(system, control.LTI):
            raise TypeError(
                f"from_control needs a control.TransferFunction or StateSpace (or what to_control "
                f"returns), got {type(system).__name__}"
            )
        if not control.isctime(system, strict=True):
            raise InputError(f"from_control needs a continuous-time system, got dt={system.dt!r}")
        if system.ninputs != 1 or system.noutputs != 1:
            raise InputError(
                f"from_control needs a SISO system, got {system.noutputs} outputs x {system.ninputs} inputs"
            )
        tf = control.tf(system)
        num = np.trim_zeros(np.atleast_1d(np.asarray(tf.num[0][0], float)), "f")
        den = np.trim_zeros(np.atleast_1d(np.asarray(tf.den[0][0], float)), "f")
        if den.size == 3 and den[2] / den[0] > 0:
            # a realization round trip (tf -> ss -> tf) leaves rounding-size leading numerator
            # terms: drop those below 1e-9 of the constant term at the natural frequency
            w_n = math.sqrt(den[2] / den[0])
            while num.size > 1 and abs(num[0]) * w_n ** (num.size - 1) <= 1e-9 * abs(num[-1]):
                num = num[1:]
        if den.size != 3 or num.size != 1:
            raise InputError(
                f"from_control needs g w^2 / (s^2 + 2 zeta w s + w^2) (numerator of degree 0, "
                f"denominator of degree 2), got degrees {num.size - 1} and {den.size - 1}"
            )
        a1, a0 = den[1] / den[0], den[2] / den[0]
        if not (a0 > 0 and a1 > 0):
            raise InputError(
                f"from_control needs a stable second-order denominator (both coefficients > 0 "
                f"after normalization), got s^2 + {a1:g} s + {a0:g}"
            )
        w = float(np.sqrt(a0))
        return cls(freq_hz=w / (2.0 * np.pi), zeta=a1 / (2.0 * w), delay_s=delay_s, gain=float(num[0] / den[0] / a0))

    def _with_pade(self, pade_order: int | None) -> tuple[np.ndarray, np.ndarray]:
        num, den = self.transfer_coefficients()
        if pade_order is None:
            return num, den
        pn, pd = pade(self.delay_s, pade_order)
        return np.polymul(num, pn), np.polymul(den, pd)

    def discretize(self, dt_s: float, delay: str = "exact") -> DiscretePlant:
        """Exact zero-order-hold sampling at period ``dt_s`` (s).

        Parameters
        ----------
        dt_s : float
            Sample period, s, > 0.
        delay : {"exact", "round"}
            "exact" keeps the fractional part of tau / dt (modified z-transform);
            "round" rounds tau to whole samples, the common shortcut this package avoids.
        """
        return DiscretePlant.from_plant(self, dt_s, delay=delay)


class LtiWithDelay(NamedTuple):
    """A delay-free LTI system (scipy.signal.lti or control.TransferFunction) and the pure
    delay (s) that goes with it (0 when a Pade approximant is already inside ``system``)."""

    system: object
    delay_s: float


def _import_control(what: str):
    try:
        import control
    except ImportError as exc:  # pragma: no cover - exercised only without the extra
        raise ImportError(
            f"{what} needs python-control: pip install control (or the 'control' extra: pip install '.[control]')"
        ) from exc
    return control


def _check_pade_order(n) -> int:
    if not (isinstance(n, (int, np.integer)) and not isinstance(n, bool) and 1 <= n <= 20):
        raise InputError(f"pade_order must be an integer from 1 to 20 (or None for the exact delay), got {n!r}")
    return int(n)


def pade(delay_s: float, order: int) -> tuple[np.ndarray, np.ndarray]:
    """(num, den) of the (n, n) Pade approximant of exp(-delay_s s), descending powers of s,
    den monic: coefficients c_k = (2n - k)! n! / ((2n)! k! (n - k)!) of (-/+ tau s)^k."""
    n = _check_pade_order(order)
    tau = _validate.non_negative("delay_s", delay_s)
    if tau == 0.0:
        return np.array([1.0]), np.array([1.0])
    from math import factorial

    c = np.array(
        [
            factorial(2 * n - k) * factorial(n) / (factorial(2 * n) * factorial(k) * factorial(n - k))
            for k in range(n + 1)
        ]
    )
    powers = tau ** np.arange(n + 1)
    num = (c * powers * (-1.0) ** np.arange(n + 1))[::-1]
    den = (c * powers)[::-1]
    return num / den[0], den / den[0]


@dataclass(frozen=True)
class DiscretePlant:
    """Exact ZOH sampling of (2): x[k+1] = Phi x[k] + Gamma_a u[k-d-1] + Gamma_b u[k-d],
    y[k] = C x[k]; ``gamma`` is the delay-free input vector (d = 0, no fraction).

    With tau = d dt + eps (0 <= eps < dt) the held input switches from u[k-d-1] to u[k-d]
    at eps into each sample: Gamma_b integrates over the last dt - eps, Gamma_a over the
    first eps, propagated to the end of the sample.
    """

    dt_s: float
    phi: np.ndarray
    gamma: np.ndarray
    gamma_a: np.ndarray
    gamma_b: np.ndarray
    c: np.ndarray
    delay_samples: int
    delay_fraction: float  # eps / dt in [0, 1)

    @classmethod
    def from_plant(cls, plant: PlantModel, dt_s: float, delay: str = "exact") -> DiscretePlant:
        """Zero-order-hold sampling of ``plant`` at ``dt_s``.

        ``delay="exact"`` keeps the fractional part of the delay (modified z-transform);
        ``"round"`` rounds the delay to whole samples first, as a design on a coarser model would.
        """
        dt_s = _validate.positive("dt_s", dt_s)
        if delay not in ("exact", "round"):
            raise InputError(f"delay must be 'exact' or 'round', got {delay!r}")
        return cached_call(_sampled, cls, plant, dt_s, delay)

    @classmethod
    def _zoh_matrices(cls, plant: PlantModel, dt_s: float, eps_s: float) -> tuple:
        """``(Phi, Gamma, Gamma_a, Gamma_b)`` of ``plant`` sampled at ``dt_s`` with the delay's
        fractional part ``eps_s``, in closed form (:mod:`rdht.model.sampling`: no matrix
        exponential, no BLAS); the one step a subclass may compute another way."""
        return sampling.sample_delayed(plant.omega_rad_s, plant.zeta, plant.gain, dt_s, eps_s)

    @property
    def delay_s(self) -> float:
        """The sampled delay in seconds: whole samples plus the fractional part."""
        return (self.delay_samples + self.delay_fraction) * self.dt_s

    @functools.cached_property
    def _coefficients(self) -> tuple[float, float, float, float, float, float, float]:
        """(a1, a2, m0, m1, m2, b1, b2): den z^2 + a1 z + a2; delayed numerator
        (m0 z^2 + m1 z + m2) z^-(d+1); delay-free numerator b1 z + b2 (all floats)."""
        return _transfer_coefficients(
            *self.phi.ravel().tolist(),
            self.gamma.tolist(),
            self.gamma_a.tolist(),
            self.gamma_b.tolist(),
            self.c.tolist(),
        )

    @functools.cached_property
    def poles(self) -> np.ndarray:
        """The sampled plant's poles, the eigenvalues of Phi (z-plane; read-only, computed once
        per sampling: a filter design asks for them per candidate)."""
        out = np.linalg.eigvals(self.phi)
        out.setflags(write=False)
        return out

    def transfer(self, z, delayed: bool = True) -> np.ndarray:
        """Transfer function value at complex ``z``; ``delayed=False`` gives the delay-free part."""
        z = np.asarray(z, dtype=complex)
        return self._at(1.0 / z, None if delayed else False, z)

    def _at(self, zi, zi_d1, z=None) -> np.ndarray:
        """H at q = zi = 1/z, written in powers of q (Horner); ``zi_d1`` = q^(d+1) when known,
        False for the delay-free part."""
        if zi_d1 is False:
            a1, a2, _, _, _, b1, b2 = self._coefficients
            return zi * (b1 + zi * b2) / (1.0 + zi * (a1 + zi * a2))
        if zi_d1 is None:
            zi_d1 = zi ** (self.delay_samples + 1)
        return response_at(self._coefficients, zi, zi_d1)

    def frequency_response(self, freq_hz, delayed: bool = True) -> np.ndarray:
        """H(e^{j 2 pi f dt}) at the frequencies ``freq_hz``; ``delayed=False`` gives the delay-free part."""
        f = np.asarray(freq_hz, dtype=float)
        theta = (2.0 * np.pi * self.dt_s) * f
        zi = np.exp(-1j * theta)
        if not delayed:
            return self._at(zi, False)
        return self._at(zi, None)  # q^(d+1) by integer power: half the cost of a second exp

    def to_control(self, delayed: bool = True):
        """The sampled plant as a discrete-time ``control.TransferFunction`` (dt = dt_s),
        exactly: the whole-sample delay as z^-(d+1) in the denominator, the fraction in the
        numerator (modified z-transform). ``delayed=False``: the delay-free part."""
        control = _import_control("to_control")
        a1, a2, m0, m1, m2, b1, b2 = self._coefficients
        if not delayed:
            return control.tf([b1, b2], [1.0, a1, a2], self.dt_s)
        den = np.concatenate([[1.0, a1, a2], np.zeros(self.delay_samples + 1)])
        return control.tf([m0, m1, m2], den, self.dt_s)

    def tf_delay_free(self) -> tuple[np.ndarray, np.ndarray]:
        """(num, den) in descending powers of z of the delay-free sampled plant:
        (b1 z + b2) / (z^2 + a1 z + a2)."""
        return self._tf(self.gamma)

    def _tf(self, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """C adj(zI - Phi) g / det(zI - Phi) with the 2x2 adjugate written out (no LAPACK)."""
        p, c = self.phi, self.c
        den = np.array([1.0, -(p[0, 0] + p[1, 1]), p[0, 0] * p[1, 1] - p[0, 1] * p[1, 0]])
        # adj(zI - Phi) = [[z - p11, p01], [p10, z - p00]]
        b1 = c[0] * g[0] + c[1] * g[1]
        b2 = c[0] * (-p[1, 1] * g[0] + p[0, 1] * g[1]) + c[1] * (p[1, 0] * g[0] - p[0, 0] * g[1])
        return np.array([b1, b2]), den

    def simulate(self, u: np.ndarray) -> np.ndarray:
        """Open-loop response to the sample sequence ``u`` (held), from rest.

        y[k] = C x[k] is the transfer function z^-d (Gamma_b-part + z^-1 Gamma_a-part) / det
        of the state equation, run as one IIR filter (scipy.signal.lfilter, compiled C).
        """
        from scipy.signal import (
            lfilter,  # scipy.signal costs ~0.3 s to import: only when used
        )

        u = np.asarray(u, dtype=float)
        (nb1, nb2), den = self._tf(self.gamma_b)
        (na1, na2), _ = self._tf(self.gamma_a)
        # y = [z^-1 (nb1 + nb2 z^-1) + z^-2 (na1 + na2 z^-1)] z^-d u / (1 + a1 z^-1 + a2 z^-2)
        num = np.concatenate([np.zeros(self.delay_samples + 1), [nb1, nb2 + na1, na2]])
        return lfilter(num, den, u)


@functools.lru_cache(maxsize=_SAMPLED_CACHE_SIZE)
def _sampled(cls: type, plant: PlantModel, dt_s: float, delay: str) -> DiscretePlant:
    """:meth:`DiscretePlant.from_plant` after its validation, memoized on its whole input: the
    class (a subclass may sample another way), the frozen plant (hashed by value), the period
    and the delay handling. The same few plants are sampled again and again (every tuning,
    every stability test and delay scan of a design), and the result is immutable: a frozen
    dataclass whose arrays are read-only."""
    d, frac = _delay_split(plant.delay_s / dt_s, delay)
    phi, gamma, gamma_a, gamma_b = cls._zoh_matrices(plant, dt_s, frac * dt_s)
    out = cls(
        dt_s=dt_s,
        phi=np.array(phi, dtype=float),
        gamma=np.array(gamma, dtype=float),
        gamma_a=np.array(gamma_a, dtype=float),
        gamma_b=np.array(gamma_b, dtype=float),
        c=np.array([1.0, 0.0]),
        delay_samples=d,
        delay_fraction=frac,
    )
    for a in (out.phi, out.gamma, out.gamma_a, out.gamma_b, out.c):
        a.setflags(write=False)
    return out


def _delay_split(ratio: float, delay: str = "exact") -> tuple[int, float]:
    """(whole samples d, fraction in [0, 1)) of a delay of ``ratio`` sample periods; "round"
    rounds it to whole samples first."""
    if delay == "round":
        ratio = float(round(ratio))
    d = math.floor(ratio + 1e-12)
    frac = max(0.0, ratio - d)
    if frac < 1e-12:
        frac = 0.0
    return d, frac


def _transfer_coefficients(p00, p01, p10, p11, gamma, gamma_a, gamma_b, c) -> tuple:
    """(a1, a2, m0, m1, m2, b1, b2) of :attr:`DiscretePlant._coefficients` from Phi's entries
    and the input and output vectors (pairs of floats), with the 2x2 adjugate written out."""
    c0, c1 = c

    def num(g):  # C adj(zI - Phi) g = b1 z + b2, adj(zI - Phi) = [[z - p11, p01], [p10, z - p00]]
        g0, g1 = g
        return c0 * g0 + c1 * g1, c0 * (p01 * g1 - p11 * g0) + c1 * (p10 * g0 - p00 * g1)

    nb1, nb2 = num(gamma_b)
    na1, na2 = num(gamma_a)
    b1, b2 = num(gamma)
    return -(p00 + p11), p00 * p11 - p01 * p10, nb1, nb2 + na1, na2, b1, b2


class SampledCoefficients(NamedTuple):
    """The exactly sampled plant's transfer function as numbers (:func:`sampled_coefficients`):
    H(q) = (m0 + m1 q + m2 q^2) q^(delay_samples + 1) / (1 + a1 q + a2 q^2), q = z^-1; the
    delay-free part is q (b1 + b2 q) / (1 + a1 q + a2 q^2)."""

    a1: float
    a2: float
    m0: float
    m1: float
    m2: float
    b1: float
    b2: float
    delay_samples: int


def sampled_coefficients(freq_hz: float, zeta: float, delay_s: float, gain: float, dt_s: float) -> SampledCoefficients:
    """The coefficients of ``PlantModel(freq_hz, zeta, delay_s, gain).discretize(dt_s)``, the
    same floats, without building the plant, its matrices or a memo entry.

    For a caller that samples a new plant at every evaluation (a fit's residual and its grid
    of starts): the same closed form (:func:`rdht.model.sampling.sample_delayed_floats`) and
    the same arithmetic as :class:`DiscretePlant`, so the response is the same to the last bit.

    Parameters
    ----------
    freq_hz, zeta, gain : float
        As :class:`PlantModel`, each finite and > 0.
    delay_s : float
        Pure delay, s, finite and >= 0 (sampled convention).
    dt_s : float
        Sample period, s, finite and > 0.
    """
    if not (0.0 < freq_hz < math.inf and 0.0 < zeta < math.inf and 0.0 < gain < math.inf):
        raise InputError(f"freq_hz, zeta and gain must be finite and > 0, got {freq_hz!r}, {zeta!r}, {gain!r}")
    if not (0.0 <= delay_s < math.inf and 0.0 < dt_s < math.inf):
        raise InputError(f"delay_s must be finite and >= 0 and dt_s finite and > 0, got {delay_s!r}, {dt_s!r}")
    d, frac = _delay_split(delay_s / dt_s)
    f = sampling.sample_delayed_floats(2.0 * np.pi * freq_hz, zeta, gain, dt_s, frac * dt_s)
    return SampledCoefficients(*_transfer_coefficients(*f[:4], f[4:6], f[6:8], f[8:10], (1.0, 0.0)), d)


def response_at(coefficients, zi, zi_d1) -> np.ndarray:
    """H(q) of the coefficients (a1, a2, m0, m1, m2, ...) at q = ``zi`` (Horner in powers of q),
    given ``zi_d1`` = q^(d+1): the one evaluation of :meth:`DiscretePlant.frequency_response`
    and of the fit's model."""
    a1, a2, m0, m1, m2 = coefficients[:5]
    den = 1.0 + zi * (a1 + zi * a2)
    return (m0 + zi * (m1 + zi * m2)) * zi_d1 / den


def sampled_responses_over_delays(plant: PlantModel, dt_s: float, freq_hz, delays_s) -> np.ndarray:
    """Frequency responses of the exactly ZOH-sampled plant for many delays at once.

    Row i is ``PlantModel(plant.freq_hz, plant.zeta, delays_s[i], plant.gain).discretize(dt_s)
    .frequency_response(freq_hz)``: the sampled poles do not depend on the delay, only the
    numerator (through the fractional part) and the whole-sample shift do, so a delay scan
    costs one small closed-form sampling per delay and one vectorized evaluation.

    Parameters
    ----------
    plant : PlantModel
        Natural frequency, damping and gain (its own delay is ignored).
    dt_s : float
        Sample period, s, > 0.
    freq_hz : array_like
        Frequencies, Hz (1-D).
    delays_s : array_like
        Delays, s, >= 0 (1-D).

    Returns
    -------
    ndarray, complex, shape (len(delays_s), len(freq_hz))
    """
    dt_s = _validate.positive("dt_s", dt_s)
    f = np.atleast_1d(np.asarray(freq_hz, dtype=float))
    taus = np.atleast_1d(np.asarray(delays_s, dtype=float))
    if taus.size and not (np.all(np.isfinite(taus)) and taus.min() >= 0.0):
        raise InputError(f"delays_s must be finite and >= 0, got min {float(taus.min())!r}")
    coef = np.empty((taus.size, 3))
    shift = np.empty(taus.size, dtype=int)
    den = None
    for i, tau in enumerate(taus):
        dp = DiscretePlant.from_plant(
            PlantModel(freq_hz=plant.freq_hz, zeta=plant.zeta, delay_s=float(tau), gain=plant.gain), dt_s
        )
        a1, a2, m0, m1, m2, _, _ = dp._coefficients
        den = (a1, a2)
        coef[i] = (m0, m1, m2)
        shift[i] = dp.delay_samples + 1
    if den is None:
        return np.empty((0, f.size), dtype=complex)
    theta = (2.0 * np.pi * dt_s) * f
    q = np.exp(-1j * theta)
    denominator = 1.0 + q * (den[0] + q * den[1])
    # q^(d+1) for the few distinct whole-sample shifts, by repeated multiplication
    powers = np.empty((int(shift.max()) + 1, f.size), dtype=complex)
    powers[0] = 1.0
    for k in range(1, powers.shape[0]):
        powers[k] = powers[k - 1] * q
    out = coef[:, :1] + q * (coef[:, 1:2] + q * coef[:, 2:3])
    out *= powers[shift]
    out /= denominator
    return out
