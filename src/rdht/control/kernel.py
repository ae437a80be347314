"""The controller's compiled difference equations, generated from :mod:`rdht.control.equations`.

Everything the controller needs per sample lives in one float64 array (the named fields of
:data:`rdht.control.equations.LAYOUT`, then the input delay line) so that the same function
serves the runtime object (:class:`rdht.control.controller.TorqueController`) and every
compiled simulation loop. ``step`` is pure float arithmetic: no allocation, no clock, no
branch on configuration (``smith=False`` is a zero predictor model, not an ``if``). The
equations themselves, and what ``c0``, ``r_i``, ``r_f``, ``a`` are, are documented in
:mod:`rdht.control.equations`; this module only packs arrays and reads them back by name.

The compiled functions (``step`` and the compiled reset / prime) are built on first use, when
the attribute is first read (``kernel.step``, also from inside a numba loop being compiled):
a design-only controller (``rdht tune``'s) never imports numba. They are numba-compiled with
``cache=True``.
"""

from __future__ import annotations

import numpy as np

from rdht.control import _kernel_generated as _gen
from rdht.control import equations as eq
from rdht.control._kernel_generated import *  # noqa: F403  (P_* / S_* index constants)
from rdht.control._kernel_generated import RING, S_FAULT

__all__ = [
    "FAULT_MEASUREMENT",
    "FAULT_SETPOINT",
    "FAULT_STATE",
    "STATE_SLICE",
    "antiwindup_gains",
    "layout_size",
    "pack_coefficients",
    "prime",
    "read_params",
    "read_state",
    "reset",
    "step",  # noqa: F405  (compiled on first use: module __getattr__)
    "warm",
    "write_gains",
]

FAULT_SETPOINT = eq.FAULT_SETPOINT
FAULT_MEASUREMENT = eq.FAULT_MEASUREMENT
FAULT_STATE = eq.FAULT_STATE

_FIRST_STATE = min(eq.INDEX[n] for n in eq.STATES)
#: every state and the delay line (what ``reset`` clears)
STATE_SLICE = slice(_FIRST_STATE, None)
S_BUF = RING


def layout_size(delay_samples: int) -> int:
    """Length of the flat array of a controller whose delay line holds ``delay_samples`` + 2 commands."""
    return RING + int(delay_samples) + 2


def antiwindup_gains(c0: float, r_i: float, r_f: float, a: float) -> tuple[float, float]:
    """(k_i, k_f) of the anti-windup: Hanus conditioning (r_i, r_f) / c0 when it is stable,
    plain back-calculation (1, 0) otherwise.

    In saturation the conditioned states move with the zeros of C(z) as poles, so Hanus
    conditioning is stable only when those zeros lie inside the unit circle (the designed
    controllers: their zeros cancel the sampled plant poles). Back-calculation leaves the
    poles 0 and a, stable for any gains.
    """
    if abs(c0) > 1e-12:
        # numerator of C(z) = c0 + r_i/(z - 1) + r_f/(z - a), over (z - 1)(z - a)
        num = np.array([c0, -c0 * (1.0 + a) + r_i + r_f, c0 * a - r_i * a - r_f])
        zeros = np.roots(num)
        if np.all(np.isfinite(zeros)) and np.max(np.abs(zeros), initial=0.0) < 1.0 - 1e-9:
            return r_i / c0, r_f / c0
    return 1.0, 0.0


def write_gains(s: np.ndarray, c0, r_i, r_f, a) -> None:
    """Write the PID coefficients and their anti-windup gains (:func:`antiwindup_gains`) into ``s``."""
    s[P_C0], s[P_R_I], s[P_R_F], s[P_A] = c0, r_i, r_f, a  # noqa: F405
    s[P_K_I], s[P_K_F] = antiwindup_gains(c0, r_i, r_f, a)  # noqa: F405


#: the functions compiled on first use, by the name they are read as: their plain Python
_PLAIN = {"step": _gen.step, "_reset": _gen.reset, "_prime": _gen.prime}


def _jit(name: str):
    """The numba-compiled ``name`` (one of ``step``, ``_reset``, ``_prime``),
    built (and bound as the module attribute) on first use; what ``kernel.<name>`` returns.
    Under NUMBA_DISABLE_JIT=1 it is the plain function itself."""
    fn = globals().get(name)
    if fn is None:
        from numba import njit

        fn = njit(cache=True, nogil=True)(_PLAIN[name])
        globals()[name] = fn  # later reads of kernel.<name> do not come back here
    return fn


def __getattr__(name: str):
    if name in _PLAIN:
        return _jit(name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def pack_coefficients(coeffs: dict) -> np.ndarray:
    """A fresh array from every parameter by name (:func:`rdht.control.equations.coefficients`),
    state at rest."""
    missing = set(eq.PARAMS) - set(coeffs)
    if missing:
        raise ValueError(f"coefficients are missing {sorted(missing)}")
    s = np.zeros(layout_size(coeffs["d"]))
    for name in eq.PARAMS:
        s[eq.INDEX[name]] = coeffs[name]
    # the pure-Python reset (same arithmetic, no compiled code loaded): packing is design work;
    # a controller that will run loads its compiled functions with :func:`warm`
    _gen.reset(s)
    return s


def warm(s: np.ndarray) -> None:
    """Load the compiled ``step`` and ``reset`` now (from numba's cache, or compile them), on
    a scratch copy of ``s``: what a controller that will run does before its first sample, so
    that nothing is compiled or loaded inside the loop."""
    scratch = s.copy()
    _jit("step")(scratch, 0.0, 0.0)
    _jit("_reset")(scratch)


def reset(s: np.ndarray, compiled: bool = True) -> None:
    """All state at rest (zero), delay line cleared; ``compiled=False``: the same function run
    as plain Python (for a controller whose compiled kernel is not loaded)."""
    (_jit("_reset") if compiled else _gen.reset)(s)


def prime(s: np.ndarray, command: float, compiled: bool = True) -> None:
    """Clear the state and put the controller in the steady state of a constant ``command``
    (plant settled at that torque): the integral holds it, the predictor models sit at their
    equilibrium, the delay line is full of it. For starting on a pre-loaded bench. A command
    beyond the limit is saturated; a non-finite one primes at the safe output and raises
    fault bit 4. ``compiled=False``: the same function run as plain Python."""
    (_jit("_prime") if compiled else _gen.prime)(s, float(command))


def read_params(s: np.ndarray) -> dict:
    """Every parameter by name (ints for the delay sizes)."""
    return {n: (int(s[eq.INDEX[n]]) if eq.FIELDS[n].type == "int" else float(s[eq.INDEX[n]])) for n in eq.PARAMS}


def read_state(s: np.ndarray) -> dict:
    """Every state by name, and the delay line as ``"ring"`` (oldest position first)."""
    out = {n: (int(s[eq.INDEX[n]]) if eq.FIELDS[n].type == "int" else float(s[eq.INDEX[n]])) for n in eq.STATES}
    out["ring"] = s[RING:].copy()
    return out


def fault(s: np.ndarray) -> int:
    """Fault bits of the last sample."""
    return int(s[S_FAULT])
