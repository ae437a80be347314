"""The walk over the IR of :mod:`rdht.control.equations` that every back end shares.

An :class:`Emitter` turns one :class:`~rdht.control.equations.Procedure`'s statements into
lines of text. The walk (which node is what, the order of operands, the full parentheses that
fix the IEEE 754 evaluation order, the nesting of ``if``/``else``) is written once here; a back
end subclasses it and says only how its language spells a reference, a literal, a statement
and a block, so the Python, C and Structured Text evaluate the same operations in the same order.
"""

from __future__ import annotations

from typing import ClassVar

from rdht.control import equations as eq

INDENT = "    "


class Emitter:
    """The shared visitor: expressions, conditions and statements of one procedure.

    Parameters
    ----------
    proc : rdht.control.equations.Procedure
        The procedure whose body is emitted; its ``inputs`` and ``locals`` decide how a name
        is referenced.

    Notes
    -----
    A back end overrides the syntax hooks (:meth:`ref`, :meth:`number`, :meth:`ring`,
    :meth:`real_max`, :meth:`boolean`, :meth:`negation`, :meth:`store`, :meth:`loop`,
    :meth:`block`, where it differs :meth:`target`, :meth:`value` and :meth:`check_range`) and
    :attr:`COMPARISONS` and :attr:`AND`; :meth:`expr`, :meth:`cond`, the statements
    (:meth:`assign`, :meth:`check_range`, :meth:`store_ring`, :meth:`fill_ring`) and
    :meth:`statements` are the walk.
    """

    #: spelling of the IR's comparison operators where it differs from the IR's own
    COMPARISONS: ClassVar[dict[str, str]] = {}
    #: the conjunction of the one-expression range test (see :meth:`check_range`)
    AND: ClassVar[str] = ""

    def __init__(self, proc: eq.Procedure):
        self.proc = proc

    def is_variable(self, name: str) -> bool:
        """Whether ``name`` is an input or a local of the procedure (not a field of the layout)."""
        return name in self.proc.inputs or name in self.proc.locals

    # -- syntax hooks (each back end) ------------------------------------------------------------
    def ref(self, name: str) -> str:
        """The text that reads the parameter, state, input or local ``name``."""
        raise NotImplementedError

    def number(self, x: eq.Num) -> str:
        """The literal of a real or integer constant."""
        raise NotImplementedError

    def ring(self, index: str) -> str:
        """The element of the delay line at the (already emitted) integer ``index``."""
        raise NotImplementedError

    def real_max(self) -> str:
        """The largest finite value of the back end's real type."""
        raise NotImplementedError

    def boolean(self, name: str) -> str:
        """A boolean local by name."""
        return name

    def negation(self, text: str) -> str:
        """The logical negation of a boolean local's text."""
        raise NotImplementedError

    def store(self, target: str, value: str) -> str:
        """The statement that stores the (emitted) ``value`` into the (emitted) ``target``."""
        raise NotImplementedError

    def loop(self) -> tuple[str, str, str | None]:
        """(opening line, index variable, closing line or None) of a loop over the delay line."""
        raise NotImplementedError

    def target(self, name: str) -> str:
        """The text that a parameter, state or local ``name`` is assigned through."""
        return self.ref(name)

    def value(self, x: eq.Expr) -> str:
        """An expression on the right of an assignment."""
        return self.expr(x)

    def block(self, cond: str) -> tuple[str, str, str | None]:
        """(opening line, ``else`` line, closing line or None) of an ``if`` on ``cond``."""
        raise NotImplementedError

    # -- the walk ---------------------------------------------------------------------------------
    def expr(self, x: eq.Expr) -> str:
        """An expression, every binary operation and negation in parentheses (the IR's order)."""
        if isinstance(x, eq.Num):
            return self.number(x)
        if isinstance(x, eq.Ref):
            return self.ref(x.name)
        if isinstance(x, eq.RingRef):
            return self.ring(self.expr(x.index))
        if isinstance(x, eq.RealMax):
            return self.real_max()
        if isinstance(x, eq.Bin):
            return f"({self.expr(x.a)} {x.op} {self.expr(x.b)})"
        if isinstance(x, eq.Neg):
            return f"(-{self.expr(x.a)})"
        raise TypeError(x)

    def cond(self, c) -> str:
        """A condition: a boolean local, its negation, or a comparison of two expressions."""
        if isinstance(c, eq.BoolRef):
            return self.boolean(c.name)
        if isinstance(c, eq.NotB):
            return self.negation(self.boolean(c.a.name))
        return f"{self.expr(c.a)} {self.COMPARISONS.get(c.op, c.op)} {self.expr(c.b)}"

    def assign(self, st: eq.Assign) -> list[str]:
        """The lines of ``target = value``."""
        return [self.store(self.target(st.target), self.value(st.value))]

    def check_range(self, st: eq.CheckRange) -> list[str]:
        """The NaN-safe range test as one boolean expression whose :attr:`AND` short-circuits
        after the NaN test (an equality); a back end that must nest it overrides this."""
        x, b, a = self.ref(st.x), self.expr(st.bound), self.AND
        return [self.store(st.target, f"({x} == {x}) {a} ({x} <= {b}) {a} ({x} >= -{b})")]

    def store_ring(self, st: eq.StoreRing) -> list[str]:
        """The lines that store a value into the delay line."""
        return [self.store(self.ring(self.expr(st.index)), self.value(st.value))]

    def fill_ring(self, st: eq.FillRing) -> list[str]:
        """The loop that sets every element of the delay line to one value."""
        head, j, tail = self.loop()
        lines = [head, INDENT + self.store(self.ring(j), self.value(st.value))]
        return lines if tail is None else [*lines, tail]

    def statement(self, st) -> list[str]:
        """The lines of one statement other than ``if``, unindented."""
        if isinstance(st, eq.Assign):
            return self.assign(st)
        if isinstance(st, eq.CheckRange):
            return self.check_range(st)
        if isinstance(st, eq.StoreRing):
            return self.store_ring(st)
        if isinstance(st, eq.FillRing):
            return self.fill_ring(st)
        raise TypeError(st)

    def statements(self, body, ind: str) -> list[str]:
        """The lines of a statement list at indentation ``ind``, ``if`` blocks nested."""
        lines: list[str] = []
        for st in body:
            if isinstance(st, eq.If):
                head, middle, tail = self.block(self.cond(st.cond))
                lines.append(ind + head)
                lines += self.statements(st.then, ind + INDENT)
                if st.orelse:
                    lines.append(ind + middle)
                    lines += self.statements(st.orelse, ind + INDENT)
                if tail is not None:
                    lines.append(ind + tail)
            else:
                lines += [ind + s for s in self.statement(st)]
        return lines


def uses_fill(body) -> bool:
    """Whether a statement list fills the delay line anywhere (a back end declares its loop index)."""
    for st in body:
        if isinstance(st, eq.FillRing):
            return True
        if isinstance(st, eq.If) and (uses_fill(st.then) or uses_fill(st.orelse)):
            return True
    return False
