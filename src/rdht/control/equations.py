"""The one description of the controller's per-sample difference equations.

Everything that runs the controller is generated from this module: the numba kernel
(:mod:`rdht.control._kernel_generated`, written by ``python -m rdht.codegen.python`` and
checked against this description by the tests), the C99 of ``rdht export --target c`` and
the IEC 61131-3 Structured Text of ``--target st``. The description is a small explicit IR:
named parameters and states (:data:`LAYOUT`), a fixed-size ring for the delay line, and
statements (assignments of +, -, * expressions, if/else, range checks that are NaN-safe).
There is no division and no function call in it, so every back end evaluates the same
IEEE 754 operations in the same order (the C and Python results agree bit for bit when the
C compiler does not contract a*b + c into a fused multiply-add).

Per sample k, measurement y and setpoint r (Nm), control law (3) of the paper::

    y0 = C x0,  yd = C xd                  delay-free and delayed predictor outputs
    m  = y - yd                            model error (plant minus delayed model)
    mf = F(z) m                            F = F1 F2, two biquads in series on the model error
                                           (F = 1: the Smith predictor)
    e  = clip(r - (y0 + mf), +/- e_max)    predictor error
    v  = c0 e + i + f,   u = sat(v, +/- u_max)
    i <- i + (r_i e + k_i (u - v))         integral state, Hanus-conditioned anti-windup
    f <- a f + r_f e + k_f (u - v)         filter state
    x0 <- Phi x0 + Gamma u                 models driven by the command actually sent
    xd <- Phi xd + Gamma_a u[k-d-1] + Gamma_b u[k-d]

so that without saturation C(z) = c0 + r_i / (z - 1) + r_f / (z - a): c0 is the direct
(proportional) gain, r_i the integrator's gain per sample (k_i dt), r_f and a the gain and
pole of the first-order filtered part. (k_i, k_f) = (r_i, r_f) / c0 move the states as if the
error were the one that gives exactly u (Hanus conditioning); they are used when the
controller's zeros lie inside the unit circle (then the conditioned states are stable);
otherwise plain back-calculation (k_i, k_f) = (1, 0). Each section of F(z) = F1(z) F2(z) is
(b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2) in transposed direct form II (parameters
fb*/fa* of F1, f2b*/f2a* of F2; an identity section passes its input through exactly).

Structures are coefficient choices of these equations, never an ``if``: ``smith=False`` is a
zero predictor model, the paper's "smith" structure is F = 1, and a structure registered in
:data:`STRUCTURES` supplies its own F.

Fault policy (bits of ``fault``): 1 setpoint, 2 measurement not finite or beyond +/- in_max
(a magnitude no torque sensor reports: it keeps every product far from overflow);
4 internal state not finite (the state is re-initialised to rest at the safe output).
On a fault the command is ``safe``; on the next good sample the PID restarts from the
command actually sent (bumpless). ``prime`` with a non-finite command primes at ``safe``
and raises bit 4.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# Biquad and ErrorFilter (F's sections, in the coefficients below) live in rdht.control.filters;
# the structure registry, which supplies F, in rdht.control.structures
from rdht.control.filters import Biquad, ErrorFilter

# ---------------------------------------------------------------------------------------------
# expressions
# ---------------------------------------------------------------------------------------------


class Expr:
    """An expression of the IR; Python's +, -, * and comparisons build the tree."""

    def __add__(self, o):
        return Bin("+", self, _e(o))

    def __radd__(self, o):
        return Bin("+", _e(o), self)

    def __sub__(self, o):
        return Bin("-", self, _e(o))

    def __rsub__(self, o):
        return Bin("-", _e(o), self)

    def __mul__(self, o):
        return Bin("*", self, _e(o))

    def __rmul__(self, o):
        return Bin("*", _e(o), self)

    def __neg__(self):
        return Neg(self)

    def __gt__(self, o):
        return Cmp(">", self, _e(o))

    def __lt__(self, o):
        return Cmp("<", self, _e(o))

    def __ge__(self, o):
        return Cmp(">=", self, _e(o))

    def __le__(self, o):
        return Cmp("<=", self, _e(o))

    __hash__ = object.__hash__


@dataclass(frozen=True, eq=False)
class Num(Expr):
    """A literal of the back end's real or int type."""

    value: float | int
    type: str  # "real" | "int"


@dataclass(frozen=True, eq=False)
class Ref(Expr):
    """A parameter, state, input or local, by name."""

    name: str


@dataclass(frozen=True, eq=False)
class RingRef(Expr):
    """The delay line's element at an int ``index`` in [0, nb)."""

    index: Expr  # an int expression in [0, nb)


@dataclass(frozen=True, eq=False)
class RealMax(Expr):
    """The largest finite number of the back end's real type."""


@dataclass(frozen=True, eq=False)
class Bin(Expr):
    """``a op b`` for op in +, -, * (evaluated in this order by every back end)."""

    op: str
    a: Expr
    b: Expr


@dataclass(frozen=True, eq=False)
class Neg(Expr):
    """``-a``."""

    a: Expr


@dataclass(frozen=True, eq=False)
class Cmp:
    """A comparison ``a op b`` (op in >, <, >=, <=, ==, !=): the condition of an :class:`If`."""

    op: str
    a: Expr
    b: Expr


def eq(a, b) -> Cmp:
    """``a == b`` (Python's == stays identity on IR nodes)."""
    return Cmp("==", _e(a), _e(b))


def ne(a, b) -> Cmp:
    """``a != b``."""
    return Cmp("!=", _e(a), _e(b))


@dataclass(frozen=True, eq=False)
class BoolRef:
    """A boolean local by name (set by :class:`CheckRange`)."""

    name: str


@dataclass(frozen=True, eq=False)
class NotB:
    """The negation of a boolean local."""

    a: BoolRef


def _e(x) -> Expr:
    if isinstance(x, Expr):
        return x
    if isinstance(x, bool):
        raise TypeError("no booleans in arithmetic")
    if isinstance(x, int):
        return Num(x, "int")
    if isinstance(x, float):
        return Num(x, "real")
    raise TypeError(f"not an expression: {x!r}")


def R(x: float) -> Num:
    """A real literal."""
    return Num(float(x), "real")


def I(x: int) -> Num:  # noqa: E743
    """An int literal."""
    return Num(int(x), "int")


# ---------------------------------------------------------------------------------------------
# statements
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Assign:
    """``target := value`` (a parameter, state or local)."""

    target: str
    value: Expr


@dataclass(frozen=True, eq=False)
class CheckRange:
    """``target := (x is not NaN) and -bound <= x <= bound``; the NaN test comes first and is
    an equality (quiet in IEEE 754), so no ordered comparison ever sees a NaN."""

    target: str
    x: str
    bound: Expr


@dataclass(frozen=True, eq=False)
class StoreRing:
    """The delay line's element at ``index`` := ``value``."""

    index: Expr
    value: Expr


@dataclass(frozen=True, eq=False)
class FillRing:
    """Every element of the delay line := ``value``."""

    value: Expr


@dataclass(frozen=True, eq=False)
class If:
    """``if cond: then else: orelse``."""

    cond: Cmp | BoolRef | NotB
    then: tuple
    orelse: tuple = ()


# ---------------------------------------------------------------------------------------------
# layout: parameters (coefficients, constant while running) and states
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Field:
    """One named field of the flat array: a parameter (constant while running) or a state."""

    name: str
    kind: str  # "param" | "state"
    type: str  # "real" | "int"
    doc: str


def _p(name, doc, type_="real"):
    return Field(name, "param", type_, doc)


def _s(name, doc, type_="real"):
    return Field(name, "state", type_, doc)


LAYOUT: tuple[Field, ...] = (
    _p("c0", "direct (proportional) gain of C(z), Nm/Nm"),
    _p("r_i", "integrator gain per sample (k_i dt), Nm/Nm"),
    _p("r_f", "gain of the filtered part, Nm/Nm"),
    _p("a", "pole of the filtered part, in [0, 1)"),
    _p("k_i", "anti-windup gain of the integral state"),
    _p("k_f", "anti-windup gain of the filter state"),
    _p("u_max", "torque limit, Nm"),
    _p("safe", "command on a fault, Nm"),
    _p("e_max", "error clip, Nm"),
    _p("in_max", "largest accepted |setpoint| and |measurement|, Nm"),
    _p("phi00", "Phi[0,0] of the sampled plant model"),
    _p("phi01", "Phi[0,1]"),
    _p("phi10", "Phi[1,0]"),
    _p("phi11", "Phi[1,1]"),
    _p("g0", "Gamma[0], delay-free input vector"),
    _p("g1", "Gamma[1]"),
    _p("ga0", "Gamma_a[0], input vector of u[k-d-1]"),
    _p("ga1", "Gamma_a[1]"),
    _p("gb0", "Gamma_b[0], input vector of u[k-d]"),
    _p("gb1", "Gamma_b[1]"),
    _p("c_0", "C[0], output row of the model (0 without predictor)"),
    _p("c_1", "C[1]"),
    _p("xs0_0", "(I - Phi)^-1 Gamma [0]: delay-free model state per Nm of steady command"),
    _p("xs0_1", "(I - Phi)^-1 Gamma [1]"),
    _p("xsd_0", "(I - Phi)^-1 (Gamma_a + Gamma_b) [0]: delayed model state per Nm"),
    _p("xsd_1", "(I - Phi)^-1 (Gamma_a + Gamma_b) [1]"),
    _p("fb0", "model-error filter F(z) numerator b0"),
    _p("fb1", "F(z) numerator b1"),
    _p("fb2", "F(z) numerator b2"),
    _p("fa1", "F(z) denominator a1"),
    _p("fa2", "F(z) denominator a2"),
    _p("f2b0", "second section F2(z) of F = F1 F2: numerator b0"),
    _p("f2b1", "F2(z) numerator b1"),
    _p("f2b2", "F2(z) numerator b2"),
    _p("f2a1", "F2(z) denominator a1"),
    _p("f2a2", "F2(z) denominator a2"),
    _p("d", "whole-sample part of the predictor delay", "int"),
    _p("nb", "delay line length d + 2", "int"),
    _s("i", "integral state, Nm"),
    _s("f", "filter state, Nm"),
    _s("x0_0", "delay-free model state [0]"),
    _s("x0_1", "delay-free model state [1]"),
    _s("xd_0", "delayed model state [0]"),
    _s("xd_1", "delayed model state [1]"),
    _s("fz1", "F(z) state 1"),
    _s("fz2", "F(z) state 2"),
    _s("f2z1", "F2(z) state 1"),
    _s("f2z2", "F2(z) state 2"),
    _s("m", "last model error y - yd (F's input), Nm"),
    _s("fault", "fault bits of the last sample", "int"),
    _s("prev_fault", "fault bits of the sample before", "int"),
    _s("nfault", "samples in fault since reset (saturates at 2^31 - 1)", "int"),
    _s("e", "last error, Nm"),
    _s("u", "last command, Nm"),
    _s("p_out", "last proportional part c0 e, Nm"),
    _s("i_out", "last integral part, Nm"),
    _s("f_out", "last filtered part, Nm"),
    _s("head", "index of the newest command in the delay line", "int"),
)
FIELDS = {f.name: f for f in LAYOUT}
PARAMS = tuple(f.name for f in LAYOUT if f.kind == "param")
STATES = tuple(f.name for f in LAYOUT if f.kind == "state")
#: position of each field in the flat float64 array of the numba kernel; the ring follows
INDEX = {f.name: k for k, f in enumerate(LAYOUT)}
RING_START = len(LAYOUT)

FAULT_SETPOINT = 1
FAULT_MEASUREMENT = 2
FAULT_STATE = 4
FAULT_BITS = {
    FAULT_SETPOINT: "setpoint not finite or beyond in_max",
    FAULT_MEASUREMENT: "measurement not finite or beyond in_max",
    FAULT_STATE: "internal state not finite (re-initialised at the safe output), or prime() given a non-finite command",
}
NFAULT_MAX = 2**31 - 1
#: |setpoint| and |measurement| above this are sensor faults (default of ``in_max``), Nm
INPUT_LIMIT_NM = 1e9
#: the delay line holds at most this many samples (bounds the memory of every back end)
MAX_DELAY_SAMPLES = 10_000


@dataclass(frozen=True)
class Procedure:
    """A procedure of the controller (step, reset, prime, ...): inputs, typed locals, body, and
    the local it returns (None: nothing)."""

    name: str
    inputs: tuple[str, ...]
    locals: dict = field(default_factory=dict)  # name -> "real" | "int" | "bool"
    body: tuple = ()
    returns: str | None = None


# ---------------------------------------------------------------------------------------------
# the equations
# ---------------------------------------------------------------------------------------------

V = type("V", (), {"__getattr__": lambda self, name: Ref(name)})()


def _clamp(target: str, lo: Expr, hi: Expr) -> If:
    x = Ref(target)
    return If(x > hi, (Assign(target, hi),), (If(x < lo, (Assign(target, lo),)),))


def _rest_at(cmd: Expr) -> tuple:
    """Every state at rest at a constant command ``cmd`` (the integral holds it, the models
    at their equilibrium, the delay line full of it)."""
    return (
        Assign("i", cmd),
        Assign("f", R(0.0)),
        Assign("x0_0", V.xs0_0 * cmd),
        Assign("x0_1", V.xs0_1 * cmd),
        Assign("xd_0", V.xsd_0 * cmd),
        Assign("xd_1", V.xsd_1 * cmd),
        Assign("fz1", R(0.0)),
        Assign("fz2", R(0.0)),
        Assign("f2z1", R(0.0)),
        Assign("f2z2", R(0.0)),
        Assign("m", R(0.0)),
        Assign("e", R(0.0)),
        Assign("u", cmd),
        Assign("p_out", R(0.0)),
        Assign("i_out", R(0.0)),
        Assign("f_out", R(0.0)),
        Assign("head", I(0)),
        FillRing(cmd),
    )


def _count_fault() -> If:
    return If(V.nfault < I(NFAULT_MAX), (Assign("nfault", V.nfault + I(1)),))


_GUARDED = ("i", "f", "x0_0", "x0_1", "xd_0", "xd_1", "fz1", "fz2", "f2z1", "f2z2", "m", "u")

STEP = Procedure(
    name="step",
    inputs=("setpoint", "measurement"),
    locals={
        "flt": "int",
        "ok": "bool",
        "y0": "real",
        "yd": "real",
        "mm": "real",
        "mf1": "real",
        "mf": "real",
        "err": "real",
        "pp": "real",
        "vv": "real",
        "uu": "real",
        "ww": "real",
        "jb": "int",
        "ja": "int",
        "ua": "real",
        "ub": "real",
        "t0": "real",
        "t1": "real",
    },
    returns="uu",
    body=(
        Assign("flt", I(0)),
        CheckRange("ok", "setpoint", V.in_max),
        If(NotB(BoolRef("ok")), (Assign("flt", V.flt + I(FAULT_SETPOINT)),)),
        CheckRange("ok", "measurement", V.in_max),
        If(NotB(BoolRef("ok")), (Assign("flt", V.flt + I(FAULT_MEASUREMENT)),)),
        # predictor outputs at this sample (they depend on commands up to k - 1 only)
        Assign("y0", V.c_0 * V.x0_0 + V.c_1 * V.x0_1),
        Assign("yd", V.c_0 * V.xd_0 + V.c_1 * V.xd_1),
        If(
            eq(V.flt, I(0)),
            (
                Assign("mm", V.measurement - V.yd),
                Assign("mf1", V.fb0 * V.mm + V.fz1),
                Assign("mf", V.f2b0 * V.mf1 + V.f2z1),
                Assign("err", V.setpoint - (V.y0 + V.mf)),
                _clamp("err", -V.e_max, V.e_max),
                # first good sample after a fault: start again from the command actually sent
                If(ne(V.prev_fault, I(0)), (Assign("i", V.u - V.c0 * V.err - V.f),)),
                Assign("pp", V.c0 * V.err),
                Assign("vv", V.pp + V.i + V.f),
                Assign("uu", V.vv),
                _clamp("uu", -V.u_max, V.u_max),
                Assign("p_out", V.pp),
                Assign("i_out", V.i),
                Assign("f_out", V.f),
                Assign("ww", V.uu - V.vv),
                Assign("i", V.i + (V.r_i * V.err + V.k_i * V.ww)),
                Assign("f", V.a * V.f + V.r_f * V.err + V.k_f * V.ww),
                Assign("fz1", V.fb1 * V.mm - V.fa1 * V.mf1 + V.fz2),
                Assign("fz2", V.fb2 * V.mm - V.fa2 * V.mf1),
                Assign("f2z1", V.f2b1 * V.mf1 - V.f2a1 * V.mf + V.f2z2),
                Assign("f2z2", V.f2b2 * V.mf1 - V.f2a2 * V.mf),
                Assign("m", V.mm),
                Assign("e", V.err),
            ),
            (
                Assign("uu", V.safe),
                _count_fault(),
            ),
        ),
        Assign("u", V.uu),
        # delay line and models, driven by the command actually sent
        Assign("head", V.head + I(1)),
        If(V.head >= V.nb, (Assign("head", I(0)),)),
        StoreRing(V.head, V.uu),
        Assign("jb", V.head - V.d),
        If(V.jb < I(0), (Assign("jb", V.jb + V.nb),)),
        Assign("ja", V.jb - I(1)),
        If(V.ja < I(0), (Assign("ja", V.ja + V.nb),)),
        Assign("ua", RingRef(V.ja)),
        Assign("ub", RingRef(V.jb)),
        Assign("t0", V.x0_0),
        Assign("t1", V.x0_1),
        Assign("x0_0", V.phi00 * V.t0 + V.phi01 * V.t1 + V.g0 * V.uu),
        Assign("x0_1", V.phi10 * V.t0 + V.phi11 * V.t1 + V.g1 * V.uu),
        Assign("t0", V.xd_0),
        Assign("t1", V.xd_1),
        Assign("xd_0", V.phi00 * V.t0 + V.phi01 * V.t1 + V.ga0 * V.ua + V.gb0 * V.ub),
        Assign("xd_1", V.phi10 * V.t0 + V.phi11 * V.t1 + V.ga1 * V.ua + V.gb1 * V.ub),
        # internal-state guard: never reached with validated coefficients, but a state that
        # is not finite must not poison every later sample
        *[
            CheckRange("ok", name, RealMax()) if k == 0 else If(BoolRef("ok"), (CheckRange("ok", name, RealMax()),))
            for k, name in enumerate(_GUARDED)
        ],
        If(
            NotB(BoolRef("ok")),
            (
                Assign("uu", V.safe),
                *_rest_at(V.safe),
                Assign("flt", V.flt + I(FAULT_STATE)),
                _count_fault(),
            ),
        ),
        Assign("fault", V.flt),
        Assign("prev_fault", V.flt),
    ),
)

RESET = Procedure(
    name="reset",
    inputs=(),
    body=(*_rest_at(R(0.0)), Assign("fault", I(0)), Assign("prev_fault", I(0)), Assign("nfault", I(0))),
)

PRIME = Procedure(
    name="prime",
    inputs=("command",),
    locals={"ok": "bool", "cmd": "real"},
    body=(
        Assign("fault", I(0)),
        Assign("prev_fault", I(0)),
        Assign("nfault", I(0)),
        CheckRange("ok", "command", RealMax()),
        If(
            BoolRef("ok"),
            (
                Assign("cmd", V.command),
                _clamp("cmd", -V.u_max, V.u_max),
            ),
            (
                Assign("cmd", V.safe),
                Assign("fault", I(FAULT_STATE)),
                Assign("nfault", I(1)),
            ),
        ),
        *_rest_at(V.cmd),
    ),
)

PROCEDURES = (STEP, RESET, PRIME)


# ---------------------------------------------------------------------------------------------
# coefficients of a configuration
# ---------------------------------------------------------------------------------------------


def coefficients(
    *,
    c0: float,
    r_i: float,
    r_f: float,
    a: float,
    k_i: float,
    k_f: float,
    torque_limit: float,
    safe_output: float,
    error_limit: float,
    phi,
    gamma,
    gamma_a,
    gamma_b,
    c,
    delay_samples: int,
    error_filter: Biquad | ErrorFilter,
    input_limit: float = INPUT_LIMIT_NM,
) -> dict:
    """Every parameter of :data:`LAYOUT` by name, from the design quantities (keywords only:
    seventeen numbers of one kind are too easily passed in the wrong order).

    Parameters
    ----------
    c0, r_i, r_f, a : float
        The discrete PID C(z) = c0 + r_i / (z - 1) + r_f / (z - a).
    k_i, k_f : float
        Its anti-windup gains (:func:`rdht.control.kernel.antiwindup_gains`).
    torque_limit, safe_output, error_limit : float
        Saturation of the command, command on a fault, clip of the error, Nm.
    phi, gamma, gamma_a, gamma_b, c : array_like
        The sampled predictor model (2x2, 2, 2, 2, 2); all zero without predictor.
    delay_samples : int
        Whole-sample part d of the predictor delay.
    error_filter : Biquad or ErrorFilter
        F(z) on the model-error path.
    input_limit : float
        Largest accepted |setpoint| and |measurement|, Nm.
    """
    phi = np.asarray(phi, dtype=float).reshape(2, 2)
    g, ga, gb = (np.asarray(v, dtype=float) for v in (gamma, gamma_a, gamma_b))
    if np.any(phi) or np.any(g):
        m = np.eye(2) - phi
        xs0 = np.linalg.solve(m, g)
        xsd = np.linalg.solve(m, ga + gb)
    else:
        xs0 = xsd = np.zeros(2)
    d = int(delay_samples)
    f1, f2 = ErrorFilter.of(error_filter).sections
    vals = dict(
        c0=c0,
        r_i=r_i,
        r_f=r_f,
        a=a,
        k_i=k_i,
        k_f=k_f,
        u_max=torque_limit,
        safe=safe_output,
        e_max=error_limit,
        in_max=input_limit,
        phi00=phi[0, 0],
        phi01=phi[0, 1],
        phi10=phi[1, 0],
        phi11=phi[1, 1],
        g0=g[0],
        g1=g[1],
        ga0=ga[0],
        ga1=ga[1],
        gb0=gb[0],
        gb1=gb[1],
        c_0=c[0],
        c_1=c[1],
        xs0_0=xs0[0],
        xs0_1=xs0[1],
        xsd_0=xsd[0],
        xsd_1=xsd[1],
        # F1's fb*/fa*, F2's f2b*/f2a*
        **{pre + k: v for pre, sec in (("f", f1), ("f2", f2)) for k, v in sec.to_dict().items()},
        d=d,
        nb=d + 2,
    )
    out = {}
    for name in PARAMS:
        out[name] = int(vals[name]) if FIELDS[name].type == "int" else float(vals[name])
    return out


# ---------------------------------------------------------------------------------------------
# adaptive predictor: new coefficients installed while running, between two samples (the
# Python of rdht.control.adaptive, rdht_ctl_set_coefficients of the C export). Bumpless as
# TorqueController.retune: the integral state absorbs the change of the direct gain c0 at the
# last error, so an unchanged error gives an unchanged command; the predictor models keep
# their states (output and rate: the same quantities in any model of (2)) and the delay line
# keeps its commands, so a new delay reads commands already stored. Refused, changing nothing
# (return 1), when the delay line length nb differs (it is the memory of the instance), the
# whole-sample delay d does not fit it (d < 0 or d + 2 > nb) or a coefficient is not finite.
# F's states are kept (with F = 1, the paper's structure, they are zero: exactly retune).
# ---------------------------------------------------------------------------------------------

#: inputs of SET_COEFFICIENTS: the new value of each parameter, "k_" + its name
SET_INPUTS = tuple("k_" + n for n in PARAMS)


def _set_coefficients_body() -> tuple:
    checks = [
        If(ne(Ref("k_nb"), V.nb), (Assign("rc", I(1)),)),
        If(Ref("k_d") < I(0), (Assign("rc", I(1)),)),
        If(Ref("k_d") > V.nb - I(2), (Assign("rc", I(1)),)),  # d + 2 > nb, the variable first (ST)
    ]
    for name in PARAMS:
        if FIELDS[name].type == "real":
            checks += [CheckRange("ok", "k_" + name, RealMax()), If(NotB(BoolRef("ok")), (Assign("rc", I(1)),))]
    install = (
        Assign("i", V.i + (V.c0 - Ref("k_c0")) * V.e),
        *(Assign(name, Ref("k_" + name)) for name in PARAMS if name != "nb"),
    )
    return (Assign("rc", I(0)), *checks, If(eq(V.rc, I(0)), install))


SET_COEFFICIENTS = Procedure(
    name="set_coefficients",
    inputs=SET_INPUTS,
    locals={"ok": "bool", "rc": "int"},
    body=_set_coefficients_body(),
    returns="rc",
)
