"""Entry checks shared by the parameter objects: one sentence naming parameter, value, rule.

Bad input from a user raises :class:`InputError` (a ``ValueError``), so the command line can
tell a user's mistake (one line, exit code 2) from a bug deep inside (a traceback).
"""

from __future__ import annotations

import math


class InputError(ValueError):
    """Bad input from a user (a parameter, a file): one sentence naming what, where and the rule."""


def _float(name: str, value) -> float:
    if isinstance(value, bool) or not hasattr(value, "__float__"):
        raise InputError(f"{name} must be a number, got {type(value).__name__} {value!r:.60}")
    try:
        return float(value)
    except OverflowError:  # an int beyond the float range
        digits = len(str(abs(int(value))))
        raise InputError(f"{name} must be a finite number, got an integer of {digits} digits") from None
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r:.60}") from None


def positive(name: str, value: float) -> float:
    """``value`` as a float if it is finite and > 0, else an :class:`InputError` naming ``name``."""
    value = _float(name, value)
    if not (value > 0.0 and math.isfinite(value)):
        raise InputError(f"{name} must be a finite number > 0, got {value!r}")
    return value


def non_negative(name: str, value: float) -> float:
    """``value`` as a float if it is finite and >= 0, else an :class:`InputError` naming ``name``."""
    value = _float(name, value)
    if not (value >= 0.0 and math.isfinite(value)):
        raise InputError(f"{name} must be a finite number >= 0, got {value!r}")
    return value


def finite(name: str, value: float) -> float:
    """``value`` as a float if it is finite, else an :class:`InputError` naming ``name``."""
    value = _float(name, value)
    if not math.isfinite(value):
        raise InputError(f"{name} must be a finite number, got {value!r}")
    return value
