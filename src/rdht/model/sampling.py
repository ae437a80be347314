"""Closed-form zero-order-hold sampling of the second-order plant (2), no matrix exponential.

For A = [[0, 1], [-w^2, -2 zeta w]], B = [0, g w^2] the eigenvalues of A t are x1, x2 (real,
or a complex pair) and everything the sampled plant needs follows from two divided
differences of exp: D1 = exp[x1, x2] and D2 = exp[0, x1, x2] (Sylvester/Newton form)::

    exp(A t)                 = [[1 - y, t D1], [-w^2 t D1, 1 - y - 2 zeta w t D1]]
    int_0^t exp(A s) ds B    = g [y, w^2 t D1],           y = (w t)^2 D2 = 1 - exp(A t)[0, 0]

``y`` is the unit-step response at t. Each quantity is evaluated in a form without
cancellation for its regime: a power series when |x1|, |x2| <= 1 (any damping, so the
near-critical case is a smooth limit, not a division by a small difference), sums of
non-negative terms for under- and critical damping, and for over-damping the better
conditioned of a mode form and a cosh form (chosen by its own cancellation estimate).
Pure ``math`` on floats: no BLAS, no allocation but the returned arrays (benchmarks/bench_sampling.py
times it). Beside it, the general-purpose references it is checked against (Van Loan's matrix
exponential for any A, B: :func:`van_loan_zoh`, :func:`van_loan_delayed`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

_SERIES_RADIUS = 1.0  # |x1|, |x2| <= 1: the series converges to 1e-17 in <= 22 terms


class ZohSample(NamedTuple):
    """exp(A t) (row major) and int_0^t exp(A s) ds B for the plant (2) without delay."""

    phi00: float
    phi01: float
    phi10: float
    phi11: float
    g0: float
    g1: float


def _series_d2(p: float, m: float, r: float) -> float:
    """exp[0, x1, x2] = sum_n h_n(x1, x2) / (n + 2)! with p = x1 + x2, m = x1 x2 (real even
    for a complex pair), r = max |x_i| <= 1; h_n = p h_{n-1} - m h_{n-2} are the complete
    symmetric sums, |h_n| <= (n + 1) r^n. A single h_n may vanish (complex pair), so the
    exit tests that bound on the whole tail, never one term."""
    h_prev, h = 0.0, 1.0
    fact = 2.0
    total = 0.5
    rn = 1.0
    for n in range(1, 25):
        h_prev, h = h, p * h - m * h_prev
        fact *= n + 2
        total += h / fact
        rn *= r
        # tail after n: sum_{k>n} (k + 1) r^k / (k + 2)! < 2 (n + 2) r^(n+1) / (n + 3)!
        if 2.0 * (n + 2) * rn * r / (fact * (n + 3)) < 1e-17 * total:
            break
    return total


def _r_of(a: float) -> float:
    """R(a) = 1 - e^a (1 - a) for a <= 0 (the critically damped step response at a = -w t)."""
    if a > -0.5:
        # sum_{n>=2} (n - 1) a^n / n!, alternating and fast for |a| < 0.5
        term = 1.0
        total = 0.0
        for n in range(1, 30):
            term *= a / n
            if n >= 2:
                contrib = (n - 1) * term
                total += contrib
                if abs(contrib) < 1e-18 * abs(total):
                    break
        return total
    return 1.0 - math.exp(a) * (1.0 - a)


def _sinc(b: float) -> float:
    return math.sin(b) / b if b != 0.0 else 1.0


def _one_minus_sinc_over_b2(b: float) -> float:
    """(1 - sin(b)/b) / b^2, b >= 0."""
    if b < 2.0:
        # sum_k (-1)^k b^(2k) / (2k + 3)!
        b2 = b * b
        term = 1.0 / 6.0
        total = term
        for k in range(1, 30):
            term *= -b2 / ((2 * k + 2) * (2 * k + 3))
            total += term
            if abs(term) < 1e-18 * abs(total):
                break
        return total
    return (1.0 - math.sin(b) / b) / (b * b)


def _sinhc_minus_one_over_x2(x: float) -> float:
    """(sinh(x)/x - 1) / x^2 for 0 <= x < 2 (series of positive terms)."""
    x2 = x * x
    term = 1.0 / 6.0
    total = term
    for k in range(1, 30):
        term *= x2 / ((2 * k + 2) * (2 * k + 3))
        total += term
        if term < 1e-18 * total:
            break
    return total


def _core(w: float, zeta: float, t: float) -> tuple[float, float, float, float]:
    """(y, D1, phi00, phi11) at time t: step response y, D1 = exp[x1, x2] and the diagonal of
    exp(A t); with a = -zeta w t and q = (zeta^2 - 1) (w t)^2, phi00 = E_C - a D1 and
    phi11 = E_C + a D1 where E_C = e^a cosh(sqrt q) (cos for a complex pair)."""
    wt = w * t
    a = -zeta * wt
    zm1 = (zeta - 1.0) * (zeta + 1.0)  # zeta^2 - 1 without cancellation near 1
    q = zm1 * wt * wt
    m = wt * wt  # x1 x2
    if zm1 <= 0.0:  # under- or critically damped: x = a +/- i b
        b = math.sqrt(-q)
        ea = math.exp(a)
        d1 = ea * _sinc(b)
        ec = ea * math.cos(b)
        phi00, phi11 = ec - a * d1, ec + a * d1
        if wt <= _SERIES_RADIUS:
            y = m * _series_d2(2.0 * a, m, wt)
        else:
            # y = R(a) + b^2 e^a (C2 + |a| S3), every term >= 0
            half = 0.5 * b
            c2 = 0.5 * _sinc(half) ** 2  # (1 - cos b) / b^2
            s3 = _one_minus_sinc_over_b2(b)  # (1 - sin b / b) / b^2
            y = _r_of(a) + b * b * ea * (c2 - a * s3)
        return y, d1, phi00, phi11
    # over-damped: real x1 > x2, both < 0, computed without cancellation
    s = math.sqrt(zm1)
    x1 = -wt / (zeta + s)  # slow mode, = -w t (zeta - s)
    x2 = -wt * (zeta + s)
    d = x1 - x2  # = 2 sqrt(q) > 0
    e1 = math.exp(x1)
    e2 = math.exp(x2)
    d1 = e1 * (-math.expm1(-d)) / d
    ec = 0.5 * (e1 + e2)
    phi00 = ec - a * d1  # both terms > 0
    # phi11 = E_C + a D1 cancels once the fast mode has died out; the mode form
    # (x1 e^x1 - x2 e^x2) / (x1 - x2) cancels near critical damping: take the better one
    h1, h2 = x1 * e1, x2 * e2
    k_mode = (abs(h1) + abs(h2)) / max(abs(h1 - h2), 1e-300)
    k_cosh = (ec + abs(a * d1)) / max(abs(ec + a * d1), 1e-300)
    phi11 = (h1 - h2) / d if k_mode < k_cosh else ec + a * d1
    if -x2 <= _SERIES_RADIUS:
        return m * _series_d2(x1 + x2, m, -x2), d1, phi00, phi11
    # mode form: y = (x2 expm1(x1) - x1 expm1(x2)) / (x1 - x2)
    p1 = x2 * math.expm1(x1)
    p2 = x1 * math.expm1(x2)
    y_mode = (p1 - p2) / d
    kappa_mode = (abs(p1) + abs(p2)) / max(abs(p1 - p2), 1e-300)
    # cosh form: y = R(a) - q e^a (C2 + |a| S3), with e^a C2 = 0.5 (e^(x1/2) (1 - e^-x) / x)^2
    x = 0.5 * d
    if x < 2.0:
        s3 = math.exp(a) * _sinhc_minus_one_over_x2(x)
    else:
        s3 = (d1 - math.exp(a)) / q
    c2 = 0.5 * (math.exp(0.5 * x1) * (-math.expm1(-x)) / x) ** 2 if x > 0.0 else 0.5 * math.exp(a)
    r = _r_of(a)
    sub = q * (c2 - a * s3)
    y_cosh = r - sub
    kappa_cosh = (abs(r) + abs(sub)) / max(abs(y_cosh), 1e-300)
    return (y_mode if kappa_mode <= kappa_cosh else y_cosh), d1, phi00, phi11


def sample(omega_rad_s: float, zeta: float, gain: float, t_s: float) -> ZohSample:
    """exp(A t) and int_0^t exp(A s) ds B of the delay-free plant (2), in closed form.

    Parameters
    ----------
    omega_rad_s : float
        Natural frequency w, rad/s, > 0.
    zeta : float
        Damping ratio, > 0 (any: under-, critically or over-damped).
    gain : float
        Static gain g.
    t_s : float
        Time, s, >= 0.

    Examples
    --------
    >>> s = sample(2 * math.pi * 32.02, 0.0831, 1.0, 1e-3)
    >>> round(s.g0, 12)  # the unit-step response of (2) after 1 ms
    0.019947257826
    """
    if t_s == 0.0:
        return ZohSample(1.0, 0.0, 0.0, 1.0, 0.0, 0.0)
    w = omega_rad_s
    y, d1, phi00, phi11 = _core(w, zeta, t_s)
    u = t_s * d1
    return ZohSample(phi00=phi00, phi01=u, phi10=-w * w * u, phi11=phi11, g0=gain * y, g1=gain * w * w * u)


def sample_delayed(omega_rad_s: float, zeta: float, gain: float, dt_s: float, eps_s: float):
    """Exact ZOH sampling at period ``dt_s`` with a fractional input delay ``eps_s`` in
    [0, dt_s) (the modified z-transform split).

    Returns (phi, gamma, gamma_a, gamma_b) as arrays: x[k+1] = phi x[k] + gamma_a u[k-1]
    + gamma_b u[k] for an input delayed by eps_s; ``gamma`` is the undelayed input vector.
    gamma_b integrates over the last dt - eps of the sample, gamma_a over the first eps,
    propagated to the end of the sample: gamma_a = exp(A (dt - eps)) Gamma(eps).
    """
    out = np.array(sample_delayed_floats(omega_rad_s, zeta, gain, dt_s, eps_s))
    # one allocation; the four results are views of it
    return out[:4].reshape(2, 2), out[4:6], out[6:8], out[8:10]


def sample_delayed_floats(omega_rad_s: float, zeta: float, gain: float, dt_s: float, eps_s: float) -> tuple:
    """:func:`sample_delayed` as ten floats, no array: phi (row major), gamma, gamma_a, gamma_b.

    The same arithmetic, for a caller that samples a new plant at every evaluation (a fit's
    residual) and reads the numbers, not the matrices."""
    full = sample(omega_rad_s, zeta, gain, dt_s)
    if eps_s == 0.0:
        return (*full, 0.0, 0.0, full.g0, full.g1)
    rest = sample(omega_rad_s, zeta, gain, dt_s - eps_s)
    head = sample(omega_rad_s, zeta, gain, eps_s)
    return (
        *full,
        rest.phi00 * head.g0 + rest.phi01 * head.g1,
        rest.phi10 * head.g0 + rest.phi11 * head.g1,
        rest.g0,
        rest.g1,
    )


def van_loan_zoh(a: np.ndarray, b: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """(exp(A t), int_0^t exp(A s) ds B) from one matrix exponential (Van Loan): the ZOH
    sampling of x' = A x + B u over ``t`` for any A, B, the general-purpose reference that the
    closed form of this module is checked and timed against (scipy is imported here only)."""
    from scipy.linalg import expm

    n = a.shape[0]
    m = np.zeros((n + 1, n + 1))
    m[:n, :n] = a
    m[:n, n] = b
    e = expm(m * t)
    return e[:n, :n], e[:n, n]


def van_loan_delayed(a: np.ndarray, b: np.ndarray, dt_s: float, eps_s: float) -> tuple:
    """(Phi, Gamma, Gamma_a, Gamma_b) of x' = A x + B u(t - eps_s) sampled at ``dt_s`` with the
    fractional delay ``eps_s`` in [0, dt_s], from three :func:`van_loan_zoh` exponentials: the
    modified z-transform split of :func:`sample_delayed` for any A, B (Gamma_a = exp(A (dt -
    eps)) Gamma(eps), Gamma_b = Gamma(dt - eps))."""
    phi, gamma = van_loan_zoh(a, b, dt_s)
    phi_rest, gamma_b = van_loan_zoh(a, b, dt_s - eps_s)
    _, g_eps = van_loan_zoh(a, b, eps_s)
    return phi, gamma, phi_rest @ g_eps, gamma_b
