"""IEC 61131-3 Structured Text back end: the statements of ``FB_RdhtTorqueController``.

Coefficients are the block's ``K_*`` variables, states its ``s_*`` variables, locals ``t_*``;
the procedure inputs are the block's inputs (and, for the coefficient update, the fields of
its ``stCoefficients`` input). The range test is nested so that no ordered comparison ever
sees a NaN, for PLCs that run with floating-point exceptions enabled.
"""

from __future__ import annotations

from typing import ClassVar

from rdht.codegen.emitter import INDENT, Emitter
from rdht.control import equations as eq

LREAL_MAX = "1.7976931348623157E308"

#: the block's input of each procedure input
INPUTS = {"setpoint": "fSetpoint", "measurement": "fMeasurement", "command": "fPrimeCommand"}
#: ST type of each IR type
TYPES = {"real": "LREAL", "int": "DINT", "bool": "BOOL"}

_LOCAL_INIT = {"real": "0.0", "int": "0", "bool": "FALSE"}


def lreal(x: float) -> str:
    """An LREAL literal that reads back as exactly ``x`` (shortest round-trip digits)."""
    s = repr(float(x))
    if s in ("nan", "inf", "-inf"):
        raise ValueError(f"a coefficient is not finite: {x!r}")
    mant, _, exp = s.partition("e")
    if "." not in mant:
        mant += ".0"
    return mant + (f"E{int(exp)}" if exp else "")


def param_name(name: str) -> str:
    """The block variable of a coefficient: ``K_<NAME>``."""
    return "K_" + name.upper()


def state_name(name: str) -> str:
    """The block variable of a state: ``s_<name>``."""
    return "s_" + name


def local_name(name: str) -> str:
    """The block variable of a procedure local: ``t_<name>``."""
    return "t_" + name


class STEmitter(Emitter):
    """Structured Text syntax for :class:`~rdht.codegen.emitter.Emitter`."""

    COMPARISONS: ClassVar[dict[str, str]] = {"==": "=", "!=": "<>"}

    def ref(self, name: str) -> str:
        """A block input, a field of ``stCoefficients`` (the update's ``k_<name>`` inputs), a
        local ``t_*``, a coefficient ``K_*`` or a state ``s_*``."""
        if name in self.proc.inputs:
            if self.proc is eq.SET_COEFFICIENTS:
                return "stCoefficients." + name[2:]
            return INPUTS[name]
        if name in self.proc.locals:
            return local_name(name)
        return param_name(name) if eq.FIELDS[name].kind == "param" else state_name(name)

    def number(self, x: eq.Num) -> str:
        """A DINT or an exact LREAL literal."""
        return str(int(x.value)) if x.type == "int" else lreal(x.value)

    def ring(self, index: str) -> str:
        """``s_ring[index]``."""
        return f"s_ring[{index}]"

    def real_max(self) -> str:
        """The largest finite LREAL written out."""
        return LREAL_MAX

    def boolean(self, name: str) -> str:
        """A boolean local ``t_*``."""
        return local_name(name)

    def negation(self, text: str) -> str:
        """``NOT x``."""
        return f"NOT {text}"

    def store(self, target: str, value: str) -> str:
        """``target := value;``."""
        return f"{target} := {value};"

    def check_range(self, st: eq.CheckRange) -> list[str]:
        """The NaN test first (an equality: quiet), then ordered comparisons on a number."""
        x, b, t = self.ref(st.x), self.expr(st.bound), local_name(st.target)
        return [
            f"{t} := FALSE;",
            f"IF {x} = {x} THEN",
            f"{INDENT}IF ({x} <= {b}) AND ({x} >= (-{b})) THEN",
            f"{INDENT}{INDENT}{t} := TRUE;",
            f"{INDENT}END_IF;",
            "END_IF;",
        ]

    def loop(self) -> tuple[str, str, str | None]:
        """A ``FOR`` over the delay line's indices ``0 .. K_NB - 1``."""
        return "FOR t_j := 0 TO (K_NB - 1) DO", "t_j", "END_FOR;"

    def block(self, cond: str) -> tuple[str, str, str | None]:
        """``IF cond THEN`` / ``ELSE`` / ``END_IF;``."""
        return f"IF {cond} THEN", "ELSE", "END_IF;"

    def body(self) -> list[str]:
        """The locals set to zero, then the statements, unindented."""
        lines = [f"{local_name(n)} := {_LOCAL_INIT[t]};" for n, t in self.proc.locals.items()]
        return lines + self.statements(self.proc.body, "")
