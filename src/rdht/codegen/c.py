"""C99 back end: the bodies of ``rdht_ctl_step`` and its siblings in ``rdht_ctl.c``.

The coefficients live in the instance (``c->k``), so that ``rdht_ctl_set_coefficients`` can
install a new design between two steps; states are members of the instance, the delay line
is ``c->ring``. Literals carry enough digits to read back exactly in the chosen precision.
"""

from __future__ import annotations

import numpy as np

from rdht.codegen.emitter import INDENT, Emitter, uses_fill
from rdht.control import equations as eq

PRECISIONS = ("double", "float")

_REAL_MAX = {"double": "1.7976931348623157e+308", "float": "3.40282347e+38f"}


def c_literal(value: float, precision: str) -> str:
    """A ``double`` or ``float`` literal that reads back as exactly ``value`` in that precision
    (17 significant digits for a double, 9 for a float, which round-trip)."""
    if precision == "float":
        s = f"{float(np.float32(value)):.9g}"
        if "e" not in s and "." not in s and "inf" not in s:
            s += ".0"
        return s + "f"
    s = f"{float(value):.17g}"
    if "e" not in s and "." not in s:
        s += ".0"
    return s


class CEmitter(Emitter):
    """C99 syntax for :class:`~rdht.codegen.emitter.Emitter` in ``precision`` ("double" or
    "float"): fields through the instance pointer ``c``, inputs and locals by name."""

    AND = "&&"

    def __init__(self, proc: eq.Procedure, precision: str):
        super().__init__(proc)
        self.real = precision

    def ref(self, name: str) -> str:
        """A local or input by name, a coefficient as ``c->k.name``, a state as ``c->name``."""
        if self.is_variable(name):
            return name
        return f"c->k.{name}" if eq.FIELDS[name].kind == "param" else f"c->{name}"

    def number(self, x: eq.Num) -> str:
        """A decimal integer or an exact literal of the real type."""
        return str(int(x.value)) if x.type == "int" else c_literal(x.value, self.real)

    def ring(self, index: str) -> str:
        """``c->ring[index]``."""
        return f"c->ring[{index}]"

    def real_max(self) -> str:
        """DBL_MAX or FLT_MAX written out (the C includes no header but its own)."""
        return _REAL_MAX[self.real]

    def negation(self, text: str) -> str:
        """``!x``."""
        return f"!{text}"

    def store(self, target: str, value: str) -> str:
        """``target = value;``."""
        return f"{target} = {value};"

    def loop(self) -> tuple[str, str, str | None]:
        """A ``for`` over ``RDHT_CTL_NB``, the delay line's length."""
        return "for (j = 0; j < RDHT_CTL_NB; ++j) {", "j", "}"

    def block(self, cond: str) -> tuple[str, str, str | None]:
        """``if (cond) {`` / ``} else {`` / ``}``."""
        return f"if ({cond}) {{", "} else {", "}"

    def body(self) -> list[str]:
        """The lines inside the function's braces: local declarations, statements, return."""
        ctype = {"real": self.real, "int": "long", "bool": "int"}
        init = {"real": c_literal(0.0, self.real), "int": "0", "bool": "0"}
        lines = [f"{INDENT}{ctype[t]} {n} = {init[t]};" for n, t in self.proc.locals.items()]
        if uses_fill(self.proc.body):
            lines.append(f"{INDENT}long j;")
        lines += self.statements(self.proc.body, INDENT)
        if self.proc.returns:
            lines.append(f"{INDENT}return {self.proc.returns};")
        return lines
