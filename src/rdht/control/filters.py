"""The model-error filter F(z) = F1(z) F2(z) of the predictor: its two biquad sections and its
polynomials in q = 1/z.

F is the only coefficient choice that distinguishes the controller structures (the paper's
Smith predictor is F = 1); the kernel runs the two sections in series on the model error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.polynomial import polynomial as P

from rdht._validate import InputError


@dataclass(frozen=True)
class Biquad:
    """F(z) = (b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2) on the model-error path.

    Every coefficient is a finite real; the denominator's roots lie strictly inside the unit
    circle (a filter inside the loop must be stable on its own). The default is the identity.
    """

    b0: float = 1.0
    b1: float = 0.0
    b2: float = 0.0
    a1: float = 0.0
    a2: float = 0.0

    def __post_init__(self) -> None:
        for name in ("b0", "b1", "b2", "a1", "a2"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(f"filter coefficient {name} must be a finite number, got {v!r}")
            object.__setattr__(self, name, float(v))
        # poles of z^2 + a1 z + a2 strictly inside the unit circle (Jury, second order)
        if not (abs(self.a2) < 1.0 and abs(self.a1) < 1.0 + self.a2):
            raise InputError(
                f"filter denominator 1 + {self.a1!r} z^-1 + {self.a2!r} z^-2 has poles on "
                "or outside the unit circle; F(z) must be stable"
            )

    @property
    def is_identity(self) -> bool:
        """True for F = 1 exactly (the section passes its input through unchanged)."""
        return (self.b0, self.b1, self.b2, self.a1, self.a2) == (1.0, 0.0, 0.0, 0.0, 0.0)

    def to_dict(self) -> dict:
        """The five coefficients by name (the "filter" objects of ctl.json)."""
        return {"b0": self.b0, "b1": self.b1, "b2": self.b2, "a1": self.a1, "a2": self.a2}


@dataclass(frozen=True)
class ErrorFilter:
    """F(z) = F1(z) F2(z) on the model-error path: two :class:`Biquad` sections in series
    (the kernel's fb*/fa* and f2b*/f2a* parameters). The default is F = 1 (the paper's
    Smith predictor); a single Biquad is the cascade with an identity second section."""

    first: Biquad = field(default_factory=Biquad)
    second: Biquad = field(default_factory=Biquad)

    def __post_init__(self) -> None:
        for name in ("first", "second"):
            if not isinstance(getattr(self, name), Biquad):
                raise InputError(f"ErrorFilter.{name} must be a Biquad, got {getattr(self, name)!r}")

    @classmethod
    def of(cls, filt) -> ErrorFilter:
        """``filt`` as a cascade: an ErrorFilter as it is, a Biquad as (filt, identity), None as F = 1."""
        if filt is None:
            return cls()
        if isinstance(filt, cls):
            return filt
        if isinstance(filt, Biquad):
            return cls(first=filt)
        raise InputError(f"a model-error filter must be a Biquad or an ErrorFilter, got {filt!r}")

    @property
    def sections(self) -> tuple[Biquad, Biquad]:
        """(F1, F2), in the order the kernel runs them."""
        return (self.first, self.second)

    @property
    def is_identity(self) -> bool:
        """True when both sections are the identity (F = 1)."""
        return self.first.is_identity and self.second.is_identity


def filter_num_q(filt: Biquad | ErrorFilter) -> np.ndarray:
    """F's numerator in ascending powers of q = 1/z (the product of the sections')."""
    f1, f2 = ErrorFilter.of(filt).sections
    num = np.trim_zeros(P.polymul([f1.b0, f1.b1, f1.b2], [f2.b0, f2.b1, f2.b2]), "b")
    return num if num.size else np.zeros(1)  # F = 0 is a filter too (e = r - y0)


def filter_den_q(filt: Biquad | ErrorFilter) -> np.ndarray:
    """F's denominator in ascending powers of q = 1/z (the product of the sections', leading 1)."""
    f1, f2 = ErrorFilter.of(filt).sections
    return np.trim_zeros(P.polymul([1.0, f1.a1, f1.a2], [1.0, f2.a1, f2.a2]), "b")


def filter_sections_q(filt: Biquad | ErrorFilter) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """Each section of F as (numerator, denominator) in ascending q, trailing zeros trimmed (a
    zero numerator kept as [0]): the low-degree factors the loop's stability test evaluates
    one by one instead of their product."""
    return tuple(
        (
            np.trim_zeros(np.array([f.b0, f.b1, f.b2]), "b") if (f.b0, f.b1, f.b2) != (0, 0, 0) else np.zeros(1),
            np.trim_zeros(np.array([1.0, f.a1, f.a2]), "b"),
        )
        for f in ErrorFilter.of(filt).sections
    )


def filter_transfer(filt: Biquad | ErrorFilter, z) -> np.ndarray:
    """F(z) at complex ``z``."""
    q = 1.0 / np.asarray(z, dtype=complex)
    return horner(q, filter_num_q(filt)) / horner(q, filter_den_q(filt))


def horner(q: np.ndarray, c) -> np.ndarray:
    """c(q) = c0 + c1 q + ... at the complex points ``q`` for real coefficients ``c`` in
    ascending powers: the Horner steps of ``numpy.polynomial.polynomial.polyval`` (the same
    numbers), done in place on one array, which on the loop's grids of thousands to millions
    of points is several times faster than its temporaries."""
    c = np.asarray(c, dtype=float)
    if c.size == 1 and isinstance(q, np.ndarray) and q.ndim:  # a constant: polyval's c0 + x * 0
        return c[0] + q * 0
    if np.ndim(q) == 0 or c.size == 1:  # one point (numpy's scalar arithmetic): polyval itself
        return P.polyval(q, c)
    q = np.asarray(q, dtype=complex)
    out = q * c[-1]
    for ci in c[-2:0:-1]:
        out += ci
        out *= q
    out += c[0]
    return out
