"""The sampled loop of one controller as polynomials in q = 1/z: the predictor model's, the
PID's and F's polynomials, the loop's characteristic polynomial against any true plant, its
poles and transfer functions, and the one stability test of the loop.

Every analysis of the loop (stability, poles, margins, robustness, the structures' designs)
goes through :class:`LoopPolynomials`, so the loop is written down once.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import polynomial as P

from rdht._memo import Memo
from rdht.control.filters import (
    Biquad,
    ErrorFilter,
    filter_den_q,
    filter_num_q,
    filter_sections_q,
    filter_transfer,
    horner,
)
from rdht.control.tuning import DiscretePid
from rdht.model.plant import DiscretePlant, PlantModel

# ---------------------------------------------------------------------------------------------
# polynomials of the sampled loop in q = 1/z (ascending powers)
# ---------------------------------------------------------------------------------------------


def model_polynomials(dp: DiscretePlant | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, N0, Nd) in ascending powers of q of the ZOH model: M0 = N0 / A, Md = Nd / A (the 2x2
    algebra written out, no LAPACK). ``None``, a controller without predictor (its kernel runs a
    zero model, y0 = yd = 0), gives A = 1, N0 = Nd = 0."""
    if dp is None:
        return np.array([1.0]), np.array([0.0]), np.array([0.0])
    (b1, b2), den = dp._tf(dp.gamma)
    (m0, m1), _ = dp._tf(dp.gamma_b)
    (m1a, m2), _ = dp._tf(dp.gamma_a)
    n0 = np.array([0.0, b1, b2])
    nd = np.concatenate([np.zeros(dp.delay_samples + 1), [m0, m1 + m1a, m2]])
    return den, n0, nd


def pid_polynomials(pid: DiscretePid) -> tuple[np.ndarray, np.ndarray]:
    """(Cn, Cd) in ascending powers of q (both are degree 2 in z)."""
    num, den = pid.tf()
    return np.asarray(num, float), np.asarray(den, float)


def _target_q(pid: DiscretePid, dp: DiscretePlant, polys=None):
    """(K, char) with C M0 = K N0 / char0 and T0 = K N0 / char, char = char0 + K N0: the pole
    cancellation of the design done on polynomials so T0 and Q have no 0/0 at the plant poles
    (``polys``: the model's :func:`model_polynomials` when already formed)."""
    a, n0, _ = model_polynomials(dp) if polys is None else polys
    cn, cd = pid_polynomials(pid)
    k = cn[0] / a[0]
    if not _allclose(cn, k * a, 1e-9, 1e-12 * max(1.0, abs(k))):
        raise ValueError(
            "the PID's numerator does not cancel the model's poles: the filtered "
            "Smith predictor is designed for controllers from tune_discrete"
        )
    return k, P.polyadd(cd, k * n0)


def q_transfer(pid: DiscretePid, dp: DiscretePlant, z) -> np.ndarray:
    """Q(z) = T0 Md / M0 = K Nd / (char0 + K N0), exact at the cancelled plant poles."""
    polys = model_polynomials(dp)
    k, char = _target_q(pid, dp, polys)
    nd = polys[2]
    q = 1.0 / np.asarray(z, dtype=complex)
    return k * horner(q, nd) / horner(q, char)


# ---------------------------------------------------------------------------------------------
# the loop against a true plant (any rational sampled plant Np / Dp in q)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LoopPolynomials:
    """The sampled loop of one controller, in ascending powers of q = 1/z: PID C = Cn / Cd,
    predictor model M0 = N0 / A, Md = Nd / A (A = 1, N0 = Nd = 0 without predictor), model-error
    filter F = Fn / Fd. The one place the loop's polynomials are formed, for any true plant
    P = Np / Dp (:mod:`rdht.control.analysis` and this module both use it)::

        char = Fd Dp Cd A + Cn [Fn A Np - (Fn Nd - Fd N0) Dp]        (1 + C M0 + C F (P - Md))
             = base + gain Np,   base = Fd Dp Cd A - Cn (Fn Nd - Fd N0) Dp,   gain = Cn Fn A

    With F = 1 these are, operation for operation, the paper's loop Cd A Dp + Cn (Np A -
    (Nd - N0) Dp) (multiplying by the identity's [1, 0, 0] is exact), and without predictor
    Cd Dp + Cn Np.
    """

    cn: np.ndarray
    cd: np.ndarray
    a: np.ndarray
    n0: np.ndarray
    nd: np.ndarray
    fn: np.ndarray
    fd: np.ndarray
    #: F's sections as (numerator, denominator) in ascending q (empty: F = Fn / Fd as one)
    f_sections: tuple = ()

    def _cross(self, dp_q) -> np.ndarray:
        """(Fn Nd - Fd N0) Dp: the predictor's correction, as it multiplies the true denominator."""
        return P.polymul(P.polysub(P.polymul(self.fn, self.nd), P.polymul(self.fd, self.n0)), dp_q)

    def _direct(self, dp_q) -> np.ndarray:
        """Fd Dp Cd A."""
        return P.polymul(P.polymul(P.polymul(self.cd, self.a), self.fd), dp_q)

    def characteristic(self, np_q, dp_q) -> np.ndarray:
        """Characteristic polynomial with true plant Np / Dp (trailing zeros trimmed)."""
        inner = P.polysub(P.polymul(self.fn, P.polymul(np_q, self.a)), self._cross(dp_q))
        return np.trim_zeros(P.polyadd(self._direct(dp_q), P.polymul(self.cn, inner)), "b")

    def split(self, dp_q) -> tuple[np.ndarray, np.ndarray]:
        """(base, gain) with char = base + gain Np for true plants of denominator ``dp_q``
        (a delay scan: only Np changes with the true delay)."""
        base = P.polysub(self._direct(dp_q), P.polymul(self.cn, self._cross(dp_q)))
        return base, P.polymul(self.cn, P.polymul(self.fn, self.a))

    def cancelling_gain(self) -> float | None:
        """K with Cn = K A (the PID's zeros are the model's poles, as every design of
        :func:`rdht.control.tuning.tune_discrete` makes them), None otherwise (gains set by
        hand, or no predictor)."""
        if self.a.size < 2 or not np.any(self.n0):
            return None
        k = self.cn[0] / self.a[0]
        if self.cn.size != self.a.size or not _allclose(self.cn, k * self.a, 1e-9, 1e-12 * max(1.0, abs(k))):
            return None
        return float(k)

    def factors(self, np_q, dp_q) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
        """(known, rest): the characteristic polynomial as prod(known) x rest, the factors it has
        by construction taken out exactly instead of left to rounding.

        With Cn = K A (:meth:`cancelling_gain`) and Tc = Cd + K N0 (the sampled target's
        characteristic polynomial, roots e^{s_t dt})::

            char = A [Fd Dp Tc + K Fn (A Np - Nd Dp)]
                 = A A [Fd Tc + K Fn (Np - Nd)]      when Dp = A (only the delay is wrong)
                 = A A Fd Tc                         when Np / Dp is the model itself

        Formed as products these factors are double roots and near-cancellations (the plant's
        lightly damped pair twice, and with the model's delay the top coefficients of char are
        differences of equal products, ~1e-18 instead of 0): their rounding moves roots by
        ~sqrt(eps) or, through a long delay, by eps^(1/d), enough to put a stable loop's
        root outside the unit circle. Without a cancelling PID: ((), char)."""
        np_q = np.asarray(np_q, float)
        dp_q = np.asarray(dp_q, float)
        k = self.cancelling_gain()
        if k is None:
            return (), self.characteristic(np_q, dp_q)
        tc = P.polyadd(self.cd, k * self.n0)
        if _same(dp_q, self.a):
            if _same(np_q, self.nd):
                return (self.a, self.a, self.fd, tc), np.ones(1)
            rest = P.polyadd(P.polymul(self.fd, tc), k * P.polymul(self.fn, P.polysub(np_q, self.nd)))
            return (self.a, self.a), np.trim_zeros(rest, "b")
        inner = P.polysub(P.polymul(self.a, np_q), P.polymul(self.nd, dp_q))
        rest = P.polyadd(P.polymul(P.polymul(self.fd, dp_q), tc), k * P.polymul(self.fn, inner))
        return (self.a,), np.trim_zeros(rest, "b")

    def split_same_poles(self) -> tuple[tuple[np.ndarray, ...], np.ndarray, np.ndarray]:
        """(known, base, gain) for true plants Np / A with the model's poles (a delay scan):
        char = prod(known) (base + gain Np), exactly as :meth:`factors` reduces it; without a
        cancelling PID, known = () and (base, gain) = :meth:`split`."""
        k = self.cancelling_gain()
        if k is None:
            return ((), *self.split(self.a))
        tc = P.polyadd(self.cd, k * self.n0)
        base = P.polysub(P.polymul(self.fd, tc), k * P.polymul(self.fn, self.nd))
        return (self.a, self.a), base, k * self.fn

    def is_stable(self, np_q, dp_q) -> bool:
        """Whether the loop with true plant Np / Dp (ascending q) is stable.

        With a cancelling PID (:meth:`cancelling_gain`) the characteristic polynomial is
        A Fd Dp Tc (1 + L), L = K F (A / Tc) (P - Md) (:meth:`factors`): the low-degree
        factors A, Tc and F's sections are tested one by one (:func:`stable_q`), and the
        number of roots of the rest is the winding number of 1 + L on the unit circle
        (:func:`_winding_roots`), L evaluated point by point from those factors. Never the
        roots or coefficients of their product: its roots cluster near z = 1 at a short
        sample period (every pole is e^{s dt}) and a long delay adds d roots near z = 0,
        and the coefficients of such a product carry far too little precision to place them.
        Without a cancelling PID: :func:`stable_q` of the characteristic polynomial."""
        np_q = _trim(np.asarray(np_q, float))
        shift = int(np.argmax(np_q != 0.0)) if np.any(np_q) else 0
        return bool(self.stable_rows([shift], [np_q[shift:]], dp_q)[0])

    def stable_rows(self, shifts, cores, dp_q, first_unstable: bool = False) -> np.ndarray:
        """:meth:`is_stable` for true plants q^shift core(q) / Dp(q), one per row;
        ``first_unstable``: stop at the first unstable row (the later ones are left False)."""
        dp_q = _trim(np.asarray(dp_q, float))
        own = self._own_factors
        if own is None:
            out = []
            for sh, core in zip(shifts, cores, strict=True):
                num = np.concatenate([np.zeros(int(sh)), np.asarray(core, float)])
                out.append(bool(stable_q(self.characteristic(num, dp_q))[0]))
            return np.asarray(out, dtype=bool)
        if not own.stable:
            return np.zeros(len(shifts), dtype=bool)
        ctx = self._against(dp_q)
        cores = [np.asarray(core, float) for core in cores]
        # |L| <= |K F / Tc| (|A / Dp| |core| + |Nd|) whatever the delay's phase: where every row's
        # bound is below 1/2 the grid need not follow the delay's turns
        width = max(c.size for c in cores)
        stacked = np.zeros((width, len(cores)))
        for j, core in enumerate(cores):
            stacked[: core.size, j] = core
        core_abs = np.abs(P.polyval(ctx.q0, stacked))  # (rows, grid): each row's Horner, as one
        env = np.abs(ctx.w0) * (core_abs * (1.0 if ctx.r0 is None else np.abs(ctx.r0)) + np.abs(ctx.nd0))
        active = np.any(np.maximum(env[:, :-1], env[:, 1:]) >= 0.5, axis=0)
        degree = max(max(int(sh) for sh in shifts), own.d_shift) + width + 8
        t = _dense_grid(ctx.base, active, degree)
        w_t, r_t, nd_t = ctx.parts_on(t)
        q_t = ctx.q0 if t is ctx.base else np.exp(-1j * t)
        out = np.zeros(len(shifts), dtype=bool)
        for i, (sh, core) in enumerate(zip(shifts, cores, strict=True)):
            sh = int(sh)

            def fun(theta, sh=sh, core=core):
                return _one_plus_l(theta, *ctx.parts(theta), sh, core)

            v = _one_plus_l(t, w_t, r_t, nd_t, sh, core, q_t)
            turns, touches = _winding_count(fun, t, v)
            out[i] = (not touches) and ctx.dp_inside + turns == 0
            if first_unstable and not out[i]:
                break
        return out

    @functools.cached_property
    def _own_factors(self) -> _OwnFactors | None:
        """What :meth:`stable_rows` needs of the loop alone, whatever the true plant (None
        without a cancelling PID): formed once per loop, as a delay or frequency scan tests
        the same loop against hundreds of true plants."""
        k = self.cancelling_gain()
        if k is None:
            return None
        tc = P.polyadd(self.cd, k * self.n0)
        sections = self.f_sections or ((self.fn, self.fd),)
        known = [self.a, tc] + [den for _, den in sections]
        stable = bool(np.all(_stable_each(known)))
        nd = _trim(np.asarray(self.nd, float))
        d_shift = int(np.argmax(nd != 0.0))
        seeds = np.concatenate(roots_each([c for c in known if np.size(c) > 1])) if stable else None
        grid = None if seeds is None else _grid_around(seeds)
        return _OwnFactors(
            k=k,
            tc=tc,
            sections=sections,
            stable=stable,
            d_shift=d_shift,
            nd_core=nd[d_shift:],
            seeds=seeds,
            seed_grid=None if grid is None else (_kept_copy(grid[0]), grid[1]),  # shared by every _Against
        )

    def _against(self, dp_q: np.ndarray) -> _Against:
        """The true-denominator part of :meth:`stable_rows` (its roots, the base grid and the
        factors on it), kept for the last few denominators of this loop: a delay scan tests
        one denominator (the model's) against every delay."""
        key = dp_q.tobytes()  # float64, 1-D, trailing zeros trimmed: the bytes are the polynomial
        return self._against_memo.get(key, lambda: _Against.of(self, self._own_factors, _kept_copy(dp_q)))

    @functools.cached_property
    def _against_memo(self) -> Memo:
        """:meth:`_against`'s results by true denominator, the last few of this loop."""
        return Memo(_AGAINST_MEMO_SIZE)

    def transfer(self, np_q, dp_q) -> LoopTransfer:
        """The loop's transfer functions with true plant Np / Dp, over :meth:`characteristic`
        (common factor Dp cancelled): y/r = Np Cn A Fd, y/d = Np (Cd A Fd + Cn N0 Fd - Cn Fn Nd),
        u/r = Cn A Fd Dp, u/d = -Cn Fn Np A."""
        cn, cd, a, n0, nd, fn, fdn = self.cn, self.cd, self.a, self.n0, self.nd, self.fn, self.fd
        char = self.characteristic(np_q, dp_q)
        ys = P.polymul(P.polymul(P.polymul(np_q, cn), a), fdn)
        inner = P.polysub(
            P.polyadd(P.polymul(P.polymul(cd, a), fdn), P.polymul(P.polymul(cn, n0), fdn)),
            P.polymul(P.polymul(cn, fn), nd),
        )
        yd = P.polymul(np_q, inner)
        us = P.polymul(P.polymul(P.polymul(cn, a), fdn), dp_q)
        ud = -P.polymul(P.polymul(P.polymul(cn, fn), np_q), a)
        return LoopTransfer(
            setpoint=(ys, char), disturbance=(yd, char), setpoint_command=(us, char), disturbance_command=(ud, char)
        )


def _trim(x: np.ndarray) -> np.ndarray:
    """``np.trim_zeros(x, "b")`` of a 1-D array (the same slice), without its generic overhead:
    the stability test trims its true plant's polynomials on every call."""
    nz = np.flatnonzero(x)
    return x[: nz[-1] + 1] if nz.size else x[:0]


def _kept_copy(x: np.ndarray) -> np.ndarray:
    """A read-only copy of ``x``, for a memo that keeps it (the caller's array may change)."""
    out = x.copy()
    out.setflags(write=False)
    return out


def _same(x: np.ndarray, y: np.ndarray) -> bool:
    """The same polynomial (trailing zeros aside), bit for bit: the model passed as the true plant."""
    x, y = _trim(x), _trim(y)
    return x.shape == y.shape and bool(np.array_equal(x, y))


def _allclose(x: np.ndarray, y: np.ndarray, rtol: float, atol: float) -> bool:
    """``np.allclose(x, y, rtol, atol)`` (|x - y| <= atol + rtol |y| everywhere), without its
    generic overhead for the finite arrays of a design; numpy's own test otherwise."""
    with np.errstate(invalid="ignore", over="ignore"):
        diff = np.abs(x - y)
    if not (np.all(np.isfinite(diff)) and np.all(np.isfinite(y))):
        return bool(np.allclose(x, y, rtol=rtol, atol=atol))
    return bool(np.all(diff <= atol + rtol * np.abs(y)))


def roots_each(polys) -> list[np.ndarray]:
    """``[np.roots(p) for p in polys]`` (real coefficients, highest power first), the same
    numbers: the companion matrices of one size go to one stacked eigenvalue call (each is
    still solved alone by LAPACK), as a stability test finds the roots of its factors, a few
    quadratics, on every call."""
    out: list = [None] * len(polys)
    by_size: dict = {}
    for i, p in enumerate(polys):
        p = np.asarray(p, dtype=float)
        nz = np.flatnonzero(p)
        if nz.size == 0:
            out[i] = np.array([])
            continue
        trailing = p.size - int(nz[-1]) - 1  # roots at 0, as np.roots appends them
        p = p[int(nz[0]) : int(nz[-1]) + 1]
        if p.size < 2:
            out[i] = np.zeros(trailing)
            continue
        companion = np.diag(np.ones(p.size - 2), -1)
        companion[0, :] = -p[1:] / p[0]
        by_size.setdefault(p.size, []).append((i, companion, trailing))
    for items in by_size.values():
        w = np.linalg.eigvals(np.stack([m for _, m, _ in items]))
        for (i, _, trailing), wi in zip(items, w, strict=True):
            if np.iscomplexobj(wi) and np.all(wi.imag == 0):  # real when its own roots are (np.roots)
                wi = wi.real
            out[i] = np.concatenate([wi, np.zeros(trailing, wi.dtype)])
    return out


def _stable_each(polys) -> np.ndarray:
    """``stable_q`` of each polynomial (ascending q) in one pass: rows padded with trailing zeros,
    which leave the Schur-Cohn recursion's verdict of a row unchanged (its steps at a zero
    coefficient subtract exact zeros), as long as every row is within its degree."""
    rows = [np.asarray(c, dtype=float) for c in polys]
    width = max(c.size for c in rows)
    if width - 1 > _SCHUR_MAX_DEGREE:
        return np.array([bool(stable_q(c)[0]) for c in rows])
    padded = np.zeros((len(rows), width))
    for j, c in enumerate(rows):
        padded[j, : c.size] = c
    return stable_q(padded)


#: true denominators whose :class:`_Against` one loop keeps (:meth:`LoopPolynomials._against`)
_AGAINST_MEMO_SIZE = 4


def _true_roots(dp_q: np.ndarray) -> tuple[np.ndarray, tuple[np.ndarray, float] | None]:
    """(roots, grid) of a true plant's denominator Dp (ascending q, float64, trailing zeros
    trimmed): its roots in q as ``roots_each`` gives them (empty for a constant) and
    :func:`_grid_around` their z-plane roots 1 / q (None without any), read-only. Kept for the
    last few denominators by their bytes: a frequency scan tests the same few true plants
    against every design of the scan."""
    dp_q = np.asarray(dp_q, dtype=float)
    if dp_q.ndim != 1:  # the bytes are the polynomial only for a 1-D array
        raise ValueError(f"a true plant's denominator must be 1-D, got shape {dp_q.shape}")
    return _TRUE_ROOTS.get(dp_q.tobytes(), lambda: _true_roots_computed(dp_q))


def _true_roots_computed(dp_q: np.ndarray) -> tuple[np.ndarray, tuple[np.ndarray, float] | None]:
    """:func:`_true_roots` computed."""
    roots = _kept_copy(roots_each([dp_q[::-1]])[0] if dp_q.size > 1 else np.zeros(0))
    if not roots.size:
        return roots, None
    points, lo = _grid_around(1.0 / roots[np.abs(roots) > 0])
    return roots, (_kept_copy(points), lo)


#: :func:`_true_roots`' results by the denominator's bytes (float64, 1-D: the bytes are the polynomial)
_TRUE_ROOTS = Memo(64)


@dataclass(frozen=True)
class _OwnFactors:
    """The loop's own factors for :meth:`LoopPolynomials.stable_rows`: K with Cn = K A, the
    target's Tc, F's sections, whether all of A, Tc and F's denominators are stable, the shift
    and core of Nd, the roots of those factors (None when one is unstable) and their points of
    the base grid (:func:`_grid_around`)."""

    k: float
    tc: np.ndarray
    sections: tuple
    stable: bool
    d_shift: int
    nd_core: np.ndarray
    seeds: np.ndarray | None
    seed_grid: tuple[np.ndarray, float] | None


@dataclass(frozen=True)
class _Against:
    """The loop against one true denominator Dp: its unstable roots counted, the base grid of
    :func:`_base_grid` and the plant-independent factors (:meth:`parts`) on it."""

    own: _OwnFactors
    a: np.ndarray
    dp_q: np.ndarray
    same_den: bool
    dp_inside: int
    base: np.ndarray
    q0: np.ndarray
    w0: np.ndarray
    r0: np.ndarray | None
    nd0: np.ndarray

    @classmethod
    def of(cls, loop: LoopPolynomials, own: _OwnFactors, dp_q: np.ndarray) -> _Against:
        """Everything of ``loop`` against ``dp_q`` that does not depend on the true numerator."""
        # roots of Dp inside the unit q disk: unstable true-plant poles (none for a real plant)
        dp_roots, dp_grid = _true_roots(dp_q)
        base = _grid_of(own.seed_grid, *(() if dp_grid is None else (dp_grid,)))
        q0 = np.exp(-1j * base)
        same_den = _same(dp_q, loop.a)
        w0, r0, nd0 = _parts(own, loop.a, dp_q, same_den, base, q0)
        return cls(own, loop.a, dp_q, same_den, int(np.sum(np.abs(dp_roots) < 1.0)), base, q0, w0, r0, nd0)

    def parts_on(self, t: np.ndarray):
        """:meth:`parts` on a grid ``t`` that holds :attr:`base` (:func:`_dense_grid`): the
        values at the base points taken from those kept, the others evaluated (elementwise
        arithmetic: the same numbers as :meth:`parts` of all of ``t``)."""
        if t is self.base:
            return self.w0, self.r0, self.nd0
        at = np.minimum(np.searchsorted(self.base, t), self.base.size - 1)
        kept = self.base[at] == t
        new = ~kept
        fresh = self.parts(t[new])
        out = []
        for old, val in zip((self.w0, self.r0, self.nd0), fresh, strict=True):
            if val is None:
                out.append(None)
                continue
            merged = np.empty(t.shape, dtype=val.dtype)
            merged[kept] = old[at[kept]]
            merged[new] = val
            out.append(merged)
        return tuple(out)

    def parts(self, theta):
        """(K F / Tc, A / Dp or None, Nd) at q = e^{-j theta}: what does not depend on the
        true plant's numerator (q^n as exp(-j n theta): one exp, not n products)."""
        return _parts(self.own, self.a, self.dp_q, self.same_den, theta, np.exp(-1j * theta))


def _parts(own: _OwnFactors, a: np.ndarray, dp_q: np.ndarray, same_den: bool, theta, q):
    """:meth:`_Against.parts` at ``theta``, with q = e^{-j theta} given."""
    f = _sections_on(own.sections, q)
    ratio = None if same_den else horner(q, a) / horner(q, dp_q)
    nd_q = np.exp(-1j * own.d_shift * theta) * horner(q, own.nd_core)
    return own.k * f / horner(q, own.tc), ratio, nd_q


def _is_identity(section) -> bool:
    """Whether a section (numerator, denominator in ascending q) is F's identity, 1 / 1."""
    num, den = section
    return num.size == 1 and den.size == 1 and num[0] == 1.0 and den[0] == 1.0


def _sections_on(sections, q: np.ndarray) -> np.ndarray:
    """F at the points ``q``: the product of the sections' num / den, starting from ones. The
    leading identity sections (smith's F) are skipped: each would multiply and divide the
    exact ones by 1 + 0j, which leaves them bit for bit as they are."""
    f = np.ones_like(q)
    start = 0
    while start < len(sections) and _is_identity(sections[start]):
        start += 1
    for num, den in sections[start:]:
        f = f * horner(q, num) / horner(q, den)
    return f


def _one_plus_l(theta, w, ratio, nd_q, sh: int, core: np.ndarray, q=None):
    """1 + L at q = e^{-j theta} for the true numerator q^sh core(q), from :meth:`_Against.parts`
    (``q``: e^{-j theta} when already formed)."""
    np_q_ = np.exp(-1j * sh * theta) * horner(np.exp(-1j * theta) if q is None else q, core)
    return 1.0 + w * (np_q_ - nd_q if ratio is None else ratio * np_q_ - nd_q)


#: degree up to which :func:`stable_q` uses the Schur-Cohn recursion (above: the winding number)
_SCHUR_MAX_DEGREE = 48


def schur_cohn(c: np.ndarray) -> np.ndarray:
    """Schur-Cohn-Jury recursion on rows of descending-z (= ascending-q) coefficients: with
    r = c_k / c_0 a row is Schur stable iff |r| < 1 and (c_i - r c_(k-i)), i < k, is."""
    ok = np.ones(c.shape[0], dtype=bool)
    with np.errstate(all="ignore"):  # once a row fails, its later values do not matter
        for k in range(c.shape[1] - 1, 0, -1):
            r = c[:, k] / c[:, 0]
            ok &= np.abs(r) < 1.0
            c = c[:, :k] - r[:, None] * c[:, k:0:-1]
    return ok


def _winding_free(c: np.ndarray) -> np.ndarray:
    """Rows of ascending-q coefficients with no root in |q| <= 1, by the argument principle: the
    number of roots inside the unit circle is the winding number of c(e^{j theta}) about 0,
    evaluated by one FFT on N >= 16 (degree + 1) points (a power of two: the delay's q^d then
    turns by at most pi / 8 per point), doubled while a step of the argument exceeds pi / 2,
    at most twice. A single root at distance r from the circle turns the argument by less than
    pi over any arc shorter than half the circle, so only a cluster of roots nearer the circle
    than the spacing can hide a turn: a root that near (a loop at its edge, found by a
    bisection) is counted at the finest spacing, or seen as a zero on the circle (not stable)."""
    out = np.zeros(c.shape[0], dtype=bool)
    n = c.shape[1]
    first = 1 << max(int(16 * n).bit_length(), 6)
    rows = np.arange(c.shape[0])
    size = first
    while rows.size:
        chunk = max(1, (1 << 21) // size)  # bound the work array (rows x size complex values)
        pending = []
        for start in range(0, rows.size, chunk):
            idx = rows[start : start + chunk]
            v = np.fft.rfft(c[idx], size, axis=1)  # c(e^{-j theta}), theta in [0, pi]
            scale = np.sum(np.abs(c[idx]), axis=1)
            with np.errstate(all="ignore"):
                step = np.angle(v[:, 1:] * np.conj(v[:, :-1]))
            on_circle = np.min(np.abs(v), axis=1) <= 1e-13 * scale
            fine = np.max(np.abs(step), axis=1) <= math.pi / 2
            # clockwise over the half circle: -pi per root inside (conjugate symmetry)
            inside = np.rint(-np.sum(step, axis=1) / math.pi)
            decided = fine | on_circle | (size >= 4 * first)
            out[idx[decided]] = ~on_circle[decided] & (inside[decided] == 0)
            pending.append(idx[~decided])
        rows = np.concatenate(pending)
        size *= 2
    return out


def _base_grid(seed_roots) -> np.ndarray:
    """theta in [0, pi] for :func:`_winding_roots`: 257 uniform points, 200 log-spaced towards
    theta = 0, and points around the angle of every known root ``seed_roots`` (z-plane poles
    and zeros of the loop's factors) at offsets of 1/8 to 1024 times its distance to the circle,
    where a lightly damped factor turns the argument by up to pi over that distance."""
    return _grid_of(_grid_around(seed_roots))


def _grid_around(seed_roots) -> tuple[np.ndarray, float]:
    """(points, lo) of :func:`_base_grid` for the roots ``seed_roots``: the points around each
    non-zero root's angle (not yet clipped), and the smallest |log r| of them (at least 1e-12;
    inf without any), where the grid's log-spaced points start. Each root's points are its own
    elementwise numbers, so the grids of two sets of roots can be formed apart and merged."""
    r = np.asarray(seed_roots, complex)
    r = r[np.abs(r) > 0]
    if not r.size:
        return np.zeros(0), math.inf
    ang = np.abs(np.angle(r))
    scale = np.maximum(np.abs(np.log(np.abs(r))), 1e-12)
    points = np.ravel(ang[:, None] + scale[:, None] * _OFFSETS[None, :])
    return points, float(np.min(np.maximum(np.abs(np.log(r)), 1e-12)))


def _grid_of(*parts: tuple[np.ndarray, float]) -> np.ndarray:
    """:func:`_base_grid` of the union of the roots whose :func:`_grid_around` are ``parts``:
    the uniform points, every part's points, and the log-spaced ones from the smallest lo, in
    [0, pi], sorted and unique (the same array, whatever the roots' split into parts)."""
    theta = [_UNIFORM, *(points for points, _ in parts)]
    lo = min((lo for _, lo in parts), default=math.inf)
    if math.isfinite(lo):
        theta.append(np.logspace(math.log10(lo) - 3, math.log10(math.pi), 200))
    return np.unique(np.clip(np.concatenate(theta), 0.0, math.pi))


#: :func:`_base_grid`'s uniform points and its offsets around a root (in its distances to the circle)
_UNIFORM = np.linspace(0.0, math.pi, 257)
_UNIFORM.setflags(write=False)
_OFFSETS = np.concatenate([[0.0], np.ravel(np.outer([1, -1], 2.0 ** np.arange(-3, 11)))])
_OFFSETS.setflags(write=False)


def _dense_grid(base: np.ndarray, active: np.ndarray, degree: int) -> np.ndarray:
    """``base`` (:func:`_base_grid`) with >= 16 points per turn of q^degree inside every interval
    ``active[i]`` = [base[i], base[i + 1]] (where |L| may reach 1/2: :func:`_winding_count`)."""
    idx = np.nonzero(active)[0]
    if not idx.size:  # no interval where |L| may reach 1/2: the base grid itself
        return base
    lo, width = base[idx], base[idx + 1] - base[idx]
    parts = np.ceil(width * (16.0 * max(int(degree), 1) / math.pi)).astype(np.int64)
    inner = np.maximum(parts - 1, 0)  # points strictly inside each active interval
    if not inner.sum():
        return base
    owner = np.repeat(np.arange(idx.size), inner)
    rank = np.arange(owner.size) - np.repeat(np.cumsum(inner) - inner, inner) + 1
    return np.unique(np.concatenate([base, lo[owner] + width[owner] * rank / parts[owner]]))


def _winding_count(fun, t: np.ndarray, v: np.ndarray) -> tuple[int, bool]:
    """(roots inside, touches) of 1 + L: the number of zeros minus poles inside the unit q disk
    of the real rational function with values ``v`` = ``fun(t)`` at q = e^{-j t}, from its
    argument over t in [0, pi] (conjugate symmetry gives the other half), and whether it
    (nearly) vanishes on the circle.

    The grid ``t`` is :func:`_dense_grid`: where the bound on |L| stays below 1/2, 1 + L stays
    in the disc |x - 1| < 1/2, whose points differ in argument by less than pi / 3, so the
    argument's change there is the difference of its end values however fast the delay turns
    L; elsewhere it has >= 16 points per turn of the delay (at most pi / 8 per step). Every
    step of the argument above pi / 4 is then halved, up to 40 times: a curve followed that
    finely is not aliased."""
    step = np.angle(v[1:] * np.conj(v[:-1]))
    for _ in range(40):
        big = np.nonzero(np.abs(step) > math.pi / 4)[0]
        big = big[t[big + 1] - t[big] > 1e-15]
        if big.size == 0:
            break
        mid = 0.5 * (t[big] + t[big + 1])
        t = np.insert(t, big + 1, mid)
        v = np.insert(v, big + 1, fun(mid))
        step = np.angle(v[1:] * np.conj(v[:-1]))
    touches = bool(np.min(np.abs(v)) <= 1e-12)
    return int(np.rint(-np.sum(step) / math.pi)), touches


def stable_q(chars) -> np.ndarray:
    """True per row where the polynomial (ascending powers of q = 1/z; row-wise, padded with
    trailing zeros) has no root in |q| <= 1, i.e. every root in z lies strictly inside the unit
    circle. Leading coefficient (q^0) non-zero. Up to degree 48 the Schur-Cohn recursion
    (exact to rounding, no roots computed); above it, where the recursion's O(n^2) cost and
    its rounding grow with the degree (a long delay), the winding number of one FFT."""
    c = np.array(chars, dtype=float, ndmin=2)
    last = np.nonzero(np.any(c != 0.0, axis=0))[0]
    c = c[:, : (int(last[-1]) + 1 if last.size else 1)]
    if c.shape[1] - 1 <= _SCHUR_MAX_DEGREE:
        return schur_cohn(c)
    return _winding_free(c)


def loop_polynomials(pid: DiscretePid, filt: Biquad | ErrorFilter, dp_model: DiscretePlant | None) -> LoopPolynomials:
    """:class:`LoopPolynomials` of the controller (``pid``, F = ``filt``, predictor model
    ``dp_model``; ``None`` without predictor)."""
    a, n0, nd = model_polynomials(dp_model)
    cn, cd = pid_polynomials(pid)
    return LoopPolynomials(
        cn=cn,
        cd=cd,
        a=a,
        n0=n0,
        nd=nd,
        fn=filter_num_q(filt),
        fd=filter_den_q(filt),
        f_sections=filter_sections_q(filt),
    )


def characteristic(
    pid: DiscretePid, filt: Biquad | ErrorFilter, dp_model: DiscretePlant | None, np_q, dp_q
) -> np.ndarray:
    """Characteristic polynomial (ascending q) of the loop with true plant Np/Dp
    (:meth:`LoopPolynomials.characteristic`). With Fn = Fd = 1 it is the paper's loop."""
    return loop_polynomials(pid, filt, dp_model).characteristic(np_q, dp_q)


def poles_z(char_q: np.ndarray) -> np.ndarray:
    """Closed-loop poles in z from a characteristic polynomial in q (trailing zeros trimmed).

    The roots of z^n char(1/z), whose descending coefficients are the ascending ``char_q``,
    and whose leading one is char(0) = 1 (Cd A Fd Dp at q = 0): a monic companion matrix.
    Not 1 / roots in q: the top q coefficients are differences of nearly equal products when
    the true plant is (nearly) the model, rounding residues instead of 0, and their huge q
    roots corrupt the others in one eigenvalue problem (a double pole of the plant split far
    wider than rounding explains).
    """
    return np.roots(np.asarray(char_q, float))


def loop_responses(pid: DiscretePid, filt: Biquad | ErrorFilter, dp_model: DiscretePlant | None, plant_z, z):
    """(setpoint -> y, input disturbance -> y) at ``z`` with the true plant value ``plant_z``:
    P C / (1 + C (F P + M0 - F Md)) and P (1 + C (M0 - F Md)) / (same); ``dp_model`` None: no
    predictor (M0 = Md = 0, the kernel's zero model, so e = r - F y)."""
    z = np.asarray(z, dtype=complex)
    c = pid.transfer(z)
    f = filter_transfer(filt, z)
    extra = 0.0 if dp_model is None else dp_model.transfer(z, delayed=False) - f * dp_model.transfer(z, delayed=True)
    den = 1.0 + c * (f * plant_z + extra)
    return plant_z * c / den, plant_z * (1.0 + c * extra) / den


@dataclass(frozen=True)
class LoopTransfer:
    """Transfer functions of the sampled loop, (num, den) in ascending powers of q = 1/z:
    setpoint -> y, input disturbance -> y, setpoint -> u, input disturbance -> u."""

    setpoint: tuple[np.ndarray, np.ndarray]
    disturbance: tuple[np.ndarray, np.ndarray]
    setpoint_command: tuple[np.ndarray, np.ndarray]
    disturbance_command: tuple[np.ndarray, np.ndarray]

    def simulate(self, which: str, x) -> np.ndarray:
        """Response from rest of the named path to the sample sequence ``x``."""
        from scipy.signal import lfilter

        num, den = getattr(self, which)
        return lfilter(num, den, np.asarray(x, float))

    def step_response(self, which: str, n: int) -> np.ndarray:
        """Response from rest of the named path to a unit step, ``n`` samples: what
        ``simulate(which, np.ones(n))`` computes, without importing scipy (``rdht tune``
        imports neither scipy nor numba). The two agree to the precision the loop's
        polynomials carry, and each is that close to the exact response of the same float
        coefficients: the polynomials carry the design's near pole-zero cancellations next to
        poles near the unit circle (double pairs with F = N / D^2), so their evaluation order
        shows at that level (tests/cli/test_tune_import_cost.py states the tolerances).

        H = num / den on N points of the unit circle (the FFT of the q polynomials,
        H_k = fft(num)_k / fft(den)_k), inverse FFT: the impulse response h aliased with period
        N, h[k] + sum_{m >= 1} h[k + mN]. A pole of modulus rho and multiplicity <= 3 (the
        plant's and the target's poles appear up to twice in these loops) contributes terms
        ~ k^2 rho^k, so the alias on the first N samples is within N^2 rho^N of the response's
        scale: N is the smallest power of two >= 2 n with N^2 rho_max^N <= 1e-12. The step
        response is the running sum of h. An unstable loop (rho_max >= 1), or one whose slowest
        pole needs N > 2^22 (rho_max within ~1e-5 of 1), is filtered by :meth:`simulate`.
        """
        n = int(n)
        num, den = (np.asarray(c, float) for c in getattr(self, which))
        rho = float(np.max(np.abs(poles_z(den)), initial=0.0))
        size = 1 << max(int(2 * n - 1).bit_length(), max(num.size, den.size).bit_length(), 4)
        log_rho = math.log(rho) if 0.0 < rho < 1.0 else (-math.inf if rho == 0.0 else 0.0)
        while log_rho < 0.0 and size <= 1 << 22 and 2.0 * math.log(size) + size * log_rho > math.log(1e-12):
            size *= 2
        if log_rho >= 0.0 or size > 1 << 22:
            return self.simulate(which, np.ones(n))
        h = np.fft.irfft(np.fft.rfft(num, size) / np.fft.rfft(den, size), size)
        return np.cumsum(h[:n])


def loop_transfer(
    pid: DiscretePid, filt: Biquad | ErrorFilter, dp_model: DiscretePlant | None, np_q, dp_q
) -> LoopTransfer:
    """The loop's transfer functions with true plant Np/Dp (polynomials in q;
    :meth:`LoopPolynomials.transfer`)."""
    return loop_polynomials(pid, filt, dp_model).transfer(np_q, dp_q)


def plant_q(plant: PlantModel, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(Np, Dp) in ascending q of a second-order-plus-delay plant, exactly ZOH-sampled."""
    a, _, nd = model_polynomials(plant.discretize(dt_s))
    return nd, a


def delay_core(dp: DiscretePlant) -> tuple[float, float, float]:
    """The sampled plant's numerator after its q^(d+1): (m0, m1 + m1a, m2), the 2x2 algebra of
    :func:`model_polynomials` without its padding (what a delay scan varies)."""
    (b1, b2), _ = dp._tf(dp.gamma_b)
    (a1, a2), _ = dp._tf(dp.gamma_a)
    return (b1, b2 + a1, a2)


def is_stable_with(pid: DiscretePid, filt: Biquad | ErrorFilter, model: PlantModel, np_q, dp_q) -> bool:
    """Is the loop designed on ``model`` stable with the true plant Np/Dp?
    (:meth:`LoopPolynomials.is_stable`)"""
    return loop_polynomials(pid, filt, model.discretize(pid.dt_s)).is_stable(np_q, dp_q)


def disturbance_damping(pid: DiscretePid, filt: Biquad | ErrorFilter, model: PlantModel) -> float:
    """Least damping ratio of the modes of the input-disturbance response y/d on the exact
    ``model``: the poles of y/d after dividing its numerator and denominator by the plant's
    denominator squared where both are divisible by it (the plant poles cancelled, as F(p) Q(p)
    = 1 makes them; divisibility to 1e-9 of the coefficients, far above rounding), the poles
    of the whole denominator otherwise (F = 1: the plant's own pair is left)."""
    dt = pid.dt_s
    dm = model.discretize(dt)
    num, den = loop_transfer(pid, filt, dm, *plant_q(model, dt)).disturbance
    a, _, _ = model_polynomials(dm)
    a2 = P.polymul(a, a)

    def divides(x):
        _, rem = P.polydiv(x, a2)
        return np.max(np.abs(rem)) < 1e-9 * np.max(np.abs(x))

    if divides(num) and divides(den):
        den = P.polydiv(den, a2)[0]
    z = poles_z(den)
    s = np.log(z[np.abs(z) > 1e-12].astype(complex)) / dt
    osc = s[np.abs(s.imag) > 1e-6 * np.abs(s)]
    return float(np.min(-osc.real / np.abs(osc))) if osc.size else 1.0


def disturbance_step(
    pid: DiscretePid, filt: Biquad | ErrorFilter, dp: DiscretePlant, n: int
) -> tuple[np.ndarray, bool]:
    """(y, exact): the first ``n`` samples of the output's response to a unit input-disturbance
    step on the exact model ``dp``, y/d = Md (1 - F Q), Q = K Nd / Tc, and whether they are
    exact to rounding.

    H = y/d is evaluated point by point on N points of the unit circle from its low-degree
    factors (Md's, F's sections, Tc: no product polynomial, whose coefficients lose the
    precision of poles clustered near z = 1 at short sample periods) and inverted by one
    FFT: the impulse response aliased with period N. With rho the largest pole radius among
    those factors (multiplicity <= 2), the alias on the first n samples is within N^2 rho^N:
    N is the smallest power of two >= 2 n making that <= 1e-12, at most 2^22; beyond it (a
    plant damped so little that its mode lasts for millions of samples) the response is that
    of N = 2^22 and ``exact`` is False."""
    lp = loop_polynomials(pid, filt, dp)
    k = lp.cancelling_gain()
    if k is None:
        raise ValueError("disturbance_step needs a PID from tune_discrete (its zeros cancel the model's poles)")
    tc = P.polyadd(lp.cd, k * lp.n0)
    dens = [lp.a, tc] + [den for _, den in lp.f_sections]
    rho = max(float(np.max(np.abs(np.roots(np.asarray(c, float)))) if np.size(c) > 1 else 0.0) for c in dens)
    size = 1 << max(int(2 * n - 1).bit_length(), 4)
    log_rho = math.log(rho) if 0.0 < rho < 1.0 else (-math.inf if rho == 0.0 else 0.0)
    while log_rho < 0.0 and size < 1 << 22 and 2.0 * math.log(size) + size * log_rho > math.log(1e-12):
        size *= 2
    exact = log_rho < 0.0 and 2.0 * math.log(size) + size * log_rho <= math.log(1e-12)
    # the same operations in the same order as q = exp(-2j pi m / N) and
    # h = Nd / A * (1 - F k Nd / Tc), done in place: N reaches 2^22 points
    q = -2j * math.pi * np.arange(size // 2 + 1)
    q /= size
    np.exp(q, out=q)
    nd = np.trim_zeros(lp.nd, "b")
    shift = int(np.argmax(nd != 0.0))
    nd_q = q**shift
    nd_q *= horner(q, nd[shift:])
    f = _sections_on(lp.f_sections, q)  # a fresh array
    h = np.divide(nd_q, horner(q, lp.a))
    np.multiply(f, k, out=f)
    np.multiply(f, nd_q, out=f)
    np.divide(f, horner(q, tc), out=f)
    np.subtract(1.0, f, out=f)
    h *= f
    y = np.cumsum(np.fft.irfft(h, size)[: int(n)])
    return y, bool(exact)
