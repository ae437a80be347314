"""A strict interpreter of exactly the Structured Text subset :mod:`rdht.export.st` emits, for
testing the generated function block against the Python kernel (no ST compiler installs from
the registries here).

Strict means: anything outside the subset is an error, never skipped, so the generator cannot
start emitting something this interpreter does not check. The subset: one FUNCTION_BLOCK with
VAR_INPUT / VAR_OUTPUT / VAR / VAR CONSTANT sections of LREAL, DINT, BOOL and
``ARRAY[0..N] OF LREAL``; statements ``x := e;``, ``a[i] := e;``, IF/ELSE/END_IF, FOR/TO/DO/END_FOR;
expressions of literals, variables, array elements, unary minus, ``+ - *`` and parentheses;
conditions ``b``, ``NOT b``, comparisons, and ``AND`` of parenthesized comparisons. Types are
checked (no implicit DINT/LREAL conversion), DINT overflow and array bounds are errors.

With ``fp_exceptions=True`` (a PLC with floating-point exceptions enabled) any arithmetic on a
non-finite operand, any non-finite result and any ordered comparison with a NaN raise
:class:`STFloatingPointError`; ``=`` and ``<>`` are quiet, as in IEEE 754.
"""

from __future__ import annotations

import math
import re

KEYWORDS = {
    "FUNCTION_BLOCK",
    "END_FUNCTION_BLOCK",
    "VAR_INPUT",
    "VAR_OUTPUT",
    "VAR",
    "CONSTANT",
    "END_VAR",
    "ARRAY",
    "OF",
    "LREAL",
    "DINT",
    "BOOL",
    "IF",
    "THEN",
    "ELSE",
    "END_IF",
    "FOR",
    "TO",
    "DO",
    "END_FOR",
    "AND",
    "NOT",
    "TRUE",
    "FALSE",
    "TYPE",
    "END_TYPE",
    "STRUCT",
    "END_STRUCT",
}
_TOKEN = re.compile(
    r"""
    (?P<ws>\s+)
  | (?P<comment>\(\*.*?\*\))
  | (?P<real>\d+\.\d+(?:[eE][+-]?\d+)?)
  | (?P<int>\d+(?!\w|\.\d))
  | (?P<ident>[A-Za-z_][A-Za-z0-9_]*)
  | (?P<op>:=|<=|>=|<>|\.\.|[=<>+\-*()\[\];:.])
""",
    re.VERBOSE | re.DOTALL,
)
DINT_RANGE = (-(2**31), 2**31 - 1)


class STError(ValueError):
    """The text is outside the subset, or a type or run-time rule is broken."""


class STFloatingPointError(ArithmeticError):
    """An operation that would raise a floating-point exception on the PLC."""


def tokenize(text: str) -> list[tuple[str, str, int]]:
    """The tokens of ``text`` as (kind, text, line); anything outside the subset is an :class:`STError`."""
    out, pos, line = [], 0, 1
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if not m:
            raise STError(f"line {line}: unexpected character {text[pos]!r}")
        kind, val = m.lastgroup, m.group()
        if kind == "comment" and "(*" in val[2:]:
            raise STError(f"line {line}: nested comments are outside the subset")
        if kind == "ident" and val.upper() in KEYWORDS:
            kind, val = "kw", val.upper()
        if kind not in ("ws", "comment"):
            out.append((kind, val, line))
        line += val.count("\n")
        pos = m.end()
    out.append(("eof", "", line))
    return out


# --- AST nodes (tuples, tagged) ------------------------------------------------------------------


class _Parser:
    def __init__(self, tokens):
        self.t = tokens
        self.k = 0
        self.vars: dict[str, dict] = {}  # NAME -> {type, section, size, init}
        self.types: dict[str, dict] = {}  # STRUCT NAME -> {FIELD: "LREAL" | "DINT"}

    def peek(self, off=0):
        return self.t[self.k + off]

    def next(self):
        tok = self.t[self.k]
        self.k += 1
        return tok

    def expect(self, kind, val=None):
        tok = self.next()
        if tok[0] != kind or (val is not None and tok[1] != val):
            want = val or kind
            raise STError(f"line {tok[2]}: expected {want!r}, got {tok[1]!r}")
        return tok

    def at(self, kind, val=None):
        tok = self.peek()
        return tok[0] == kind and (val is None or tok[1] == val)

    # declarations
    def parse(self):
        while self.at("kw", "TYPE"):
            self.type_decl()
        self.expect("kw", "FUNCTION_BLOCK")
        name = self.expect("ident")[1]
        while self.at("kw", "VAR_INPUT") or self.at("kw", "VAR_OUTPUT") or self.at("kw", "VAR"):
            self.section()
        body = self.stmts(("END_FUNCTION_BLOCK",))
        self.expect("kw", "END_FUNCTION_BLOCK")
        self.expect("eof")
        return name, body

    def type_decl(self):
        """``TYPE Name : STRUCT (field : LREAL | DINT;)* END_STRUCT END_TYPE``: read-only
        structures of numbers, for a function block's inputs."""
        self.expect("kw", "TYPE")
        tok = self.expect("ident")
        name = tok[1].upper()
        if name in self.types:
            raise STError(f"line {tok[2]}: type {tok[1]} declared twice")
        self.expect("op", ":")
        self.expect("kw", "STRUCT")
        fields: dict[str, str] = {}
        while not self.at("kw", "END_STRUCT"):
            f = self.expect("ident")
            self.expect("op", ":")
            t = self.next()
            if not (t[0] == "kw" and t[1] in ("LREAL", "DINT")):
                raise STError(f"line {t[2]}: structure fields are LREAL or DINT in the subset, got {t[1]!r}")
            if f[1].upper() in fields:
                raise STError(f"line {f[2]}: field {f[1]} declared twice")
            fields[f[1].upper()] = t[1]
            self.expect("op", ";")
        self.expect("kw", "END_STRUCT")
        if self.at("op", ";"):
            self.next()
        self.expect("kw", "END_TYPE")
        self.types[name] = fields

    def section(self):
        kind = self.next()[1]
        if kind == "VAR" and self.at("kw", "CONSTANT"):
            self.next()
            kind = "CONSTANT"
        while not self.at("kw", "END_VAR"):
            tok = self.expect("ident")
            name = tok[1].upper()
            if name in self.vars:
                raise STError(f"line {tok[2]}: {tok[1]} declared twice (identifiers are case-insensitive)")
            self.expect("op", ":")
            typ, size = self.type_()
            init = None
            if self.at("op", ":="):
                self.next()
                init = self.constant(typ, tok[2])
            if kind == "CONSTANT" and init is None:
                raise STError(f"line {tok[2]}: constant {tok[1]} has no value")
            if size is not None and init is not None:
                raise STError(f"line {tok[2]}: array initializers are outside the subset")
            if typ in self.types and (kind != "VAR_INPUT" or init is not None):
                raise STError(f"line {tok[2]}: a structure is a VAR_INPUT without initializer in the subset")
            self.expect("op", ";")
            self.vars[name] = {"type": typ, "section": kind, "size": size, "init": init}
        self.expect("kw", "END_VAR")

    def type_(self):
        tok = self.next()
        if tok[0] == "kw" and tok[1] in ("LREAL", "DINT", "BOOL"):
            return tok[1], None
        if tok[0] == "ident" and tok[1].upper() in self.types:
            return tok[1].upper(), None
        if tok == ("kw", "ARRAY", tok[2]):
            self.expect("op", "[")
            lo = int(self.expect("int")[1])
            self.expect("op", "..")
            hi = int(self.expect("int")[1])
            self.expect("op", "]")
            self.expect("kw", "OF")
            self.expect("kw", "LREAL")
            if lo != 0 or hi < 0:
                raise STError(f"line {tok[2]}: arrays must be ARRAY[0..N]")
            return "LREAL", hi + 1
        raise STError(f"line {tok[2]}: type {tok[1]!r} is outside the subset")

    def constant(self, typ, line):
        neg = False
        if self.at("op", "-"):
            self.next()
            neg = True
        tok = self.next()
        if typ == "LREAL" and tok[0] == "real":
            v = float(tok[1])
        elif typ == "DINT" and tok[0] == "int":
            v = int(tok[1])
        elif typ == "BOOL" and tok[0] == "kw" and tok[1] in ("TRUE", "FALSE") and not neg:
            return tok[1] == "TRUE"
        else:
            raise STError(f"line {line}: initial value {tok[1]!r} does not fit type {typ}")
        return -v if neg else v

    # statements
    def stmts(self, enders):
        out = []
        while not (self.peek()[0] == "kw" and self.peek()[1] in enders):
            out.append(self.stmt())
        return out

    def var(self, tok):
        name = tok[1].upper()
        if name not in self.vars:
            raise STError(f"line {tok[2]}: unknown identifier {tok[1]}")
        return name, self.vars[name]

    def stmt(self):
        tok = self.peek()
        if tok[0] == "kw" and tok[1] == "IF":
            self.next()
            cond = self.cond()
            self.expect("kw", "THEN")
            then = self.stmts(("ELSE", "END_IF"))
            orelse = []
            if self.at("kw", "ELSE"):
                self.next()
                orelse = self.stmts(("END_IF",))
            self.expect("kw", "END_IF")
            self.expect("op", ";")
            return ("if", cond, then, orelse)
        if tok[0] == "kw" and tok[1] == "FOR":
            self.next()
            name, v = self.var(self.expect("ident"))
            if v["type"] != "DINT" or v["size"] is not None or v["section"] not in ("VAR",):
                raise STError(f"line {tok[2]}: FOR needs a DINT variable of the VAR section")
            self.expect("op", ":=")
            lo = self.expr_typed("DINT", tok[2])
            self.expect("kw", "TO")
            hi = self.expr_typed("DINT", tok[2])
            self.expect("kw", "DO")
            body = self.stmts(("END_FOR",))
            self.expect("kw", "END_FOR")
            self.expect("op", ";")
            return ("for", name, lo, hi, body)
        if tok[0] == "ident":
            self.next()
            name, v = self.var(tok)
            if v["section"] in ("VAR_INPUT", "CONSTANT"):
                raise STError(f"line {tok[2]}: {tok[1]} cannot be assigned ({v['section']})")
            index = None
            if v["size"] is not None:
                self.expect("op", "[")
                index = self.expr_typed("DINT", tok[2])
                self.expect("op", "]")
            self.expect("op", ":=")
            if v["type"] == "BOOL":
                b = self.next()
                if not (b[0] == "kw" and b[1] in ("TRUE", "FALSE")):
                    raise STError(f"line {tok[2]}: a BOOL is assigned TRUE or FALSE only in the subset")
                value = ("lit", b[1] == "TRUE", "BOOL")
            else:
                value = self.expr_typed(v["type"], tok[2])
            self.expect("op", ";")
            return ("assign", name, index, value)
        raise STError(f"line {tok[2]}: unexpected {tok[1]!r} (outside the subset)")

    # conditions
    def cond(self):
        terms = [self.cterm()]
        while self.at("kw", "AND"):
            self.next()
            terms.append(self.cterm())
        return ("and", terms) if len(terms) > 1 else terms[0]

    def cterm(self):
        tok = self.peek()
        if tok[0] == "kw" and tok[1] == "NOT":
            self.next()
            name, v = self.var(self.expect("ident"))
            if v["type"] != "BOOL":
                raise STError(f"line {tok[2]}: NOT needs a BOOL")
            return ("not", name)
        if tok[0] == "op" and tok[1] == "(":
            self.next()
            c = self.comparison()
            self.expect("op", ")")
            return c
        if tok[0] == "ident" and self.peek(1)[0] == "kw" and self.peek(1)[1] in ("THEN", "AND"):
            name, v = self.var(self.next())
            if v["type"] != "BOOL" or v["size"] is not None:
                raise STError(f"line {tok[2]}: {tok[1]} is not a BOOL")
            return ("bool", name)
        return self.comparison()

    def comparison(self):
        line = self.peek()[2]
        a, ta = self.expr()
        tok = self.next()
        if not (tok[0] == "op" and tok[1] in ("=", "<>", "<", "<=", ">", ">=")):
            raise STError(f"line {line}: expected a comparison, got {tok[1]!r}")
        b, tb = self.expr()
        if ta != tb:
            raise STError(f"line {line}: comparison of {ta} with {tb}")
        return ("cmp", tok[1], a, b)

    # expressions: (node, type)
    def expr_typed(self, typ, line):
        node, t = self.expr()
        if t != typ:
            raise STError(f"line {line}: expression of type {t} where {typ} is needed")
        return node

    def expr(self):
        a, ta = self.term()
        while self.at("op", "+") or self.at("op", "-"):
            op = self.next()
            b, tb = self.term()
            if ta != tb:
                raise STError(f"line {op[2]}: {ta} {op[1]} {tb} (no implicit conversion)")
            a = ("bin", op[1], a, b, ta)
        return a, ta

    def term(self):
        a, ta = self.unary()
        while self.at("op", "*"):
            op = self.next()
            b, tb = self.unary()
            if ta != tb:
                raise STError(f"line {op[2]}: {ta} * {tb} (no implicit conversion)")
            a = ("bin", "*", a, b, ta)
        return a, ta

    def unary(self):
        if self.at("op", "-"):
            self.next()
            a, t = self.unary()
            return ("neg", a, t), t
        return self.primary()

    def primary(self):
        tok = self.next()
        if tok[0] == "real":
            return ("lit", float(tok[1]), "LREAL"), "LREAL"
        if tok[0] == "int":
            return ("lit", int(tok[1]), "DINT"), "DINT"
        if tok[0] == "op" and tok[1] == "(":
            node = self.expr()
            self.expect("op", ")")
            return node
        if tok[0] == "ident":
            name, v = self.var(tok)
            if v["type"] == "BOOL":
                raise STError(f"line {tok[2]}: BOOL {tok[1]} in arithmetic")
            if v["size"] is not None:
                self.expect("op", "[")
                index = self.expr_typed("DINT", tok[2])
                self.expect("op", "]")
                return ("elem", name, index), v["type"]
            if v["type"] in self.types:
                self.expect("op", ".")
                f = self.expect("ident")
                fields = self.types[v["type"]]
                if f[1].upper() not in fields:
                    raise STError(f"line {f[2]}: {tok[1]} has no field {f[1]}")
                return ("member", name, f[1].upper()), fields[f[1].upper()]
            return ("var", name), v["type"]
        raise STError(f"line {tok[2]}: unexpected {tok[1]!r} in an expression (outside the subset)")


class STFunctionBlock:
    """One instance of a parsed function block: inputs set per call, state kept between calls."""

    def __init__(self, text: str, fp_exceptions: bool = True) -> None:
        p = _Parser(tokenize(text))
        self.name, body = p.parse()
        self._decl = p.vars
        self.types = p.types
        self._fp = fp_exceptions
        self._mem: dict = {}
        for name, v in p.vars.items():
            if v["type"] in p.types:
                self._mem[name] = {f: (0.0 if t == "LREAL" else 0) for f, t in p.types[v["type"]].items()}
                continue
            default = {"LREAL": 0.0, "DINT": 0, "BOOL": False}[v["type"]]
            if v["size"] is not None:
                self._mem[name] = [0.0] * v["size"]
            else:
                self._mem[name] = default if v["init"] is None else v["init"]
        self.inputs = tuple(n for n, v in p.vars.items() if v["section"] == "VAR_INPUT")
        self.outputs = tuple(n for n, v in p.vars.items() if v["section"] == "VAR_OUTPUT")
        self._run = self._compile(body)

    def __call__(self, **inputs) -> dict:
        for k, val in inputs.items():
            name = k.upper()
            if name not in self.inputs:
                raise STError(f"{k} is not an input of {self.name}")
            typ = self._decl[name]["type"]
            if typ in self.types:
                val = self._struct(k, typ, val)
            elif typ == "BOOL":
                if not isinstance(val, bool):
                    raise STError(f"{k} must be a BOOL")
            elif typ == "LREAL":
                val = float(val)
            self._mem[name] = val
        self._run()
        return {n: self._mem[n] for n in self.outputs}

    def _struct(self, k: str, typ: str, val) -> dict:
        fields = self.types[typ]
        if not isinstance(val, dict) or {f.upper() for f in val} != set(fields):
            raise STError(f"{k} must be a {typ} with exactly the fields {sorted(fields)}")
        out = {}
        for f, x in val.items():
            if fields[f.upper()] == "DINT":
                if isinstance(x, bool) or int(x) != x:
                    raise STError(f"{k}.{f} must be an integer (DINT), got {x!r}")
                out[f.upper()] = self._int(int(x))
            else:
                out[f.upper()] = float(x)
        return out

    def get(self, name: str):
        """The current value of a variable of the block, by name."""
        return self._mem[name.upper()]

    def poke(self, name: str, value) -> None:
        """Overwrite a variable (tests: a corrupted state)."""
        self._mem[name.upper()] = value

    @property
    def fp_exceptions(self) -> bool:
        """Whether floating-point exceptions trap (fixed at construction: the body is compiled for it)."""
        return self._fp

    # evaluation: the tree is compiled once into one Python function (no walk per cycle)
    def _int(self, v: int) -> int:
        if not DINT_RANGE[0] <= v <= DINT_RANGE[1]:
            raise STError(f"DINT overflow: {v}")
        return v

    def _compile(self, stmts):
        """The statements as one function of no arguments: Python source generated from the
        tree (each operation and each check of the subset a few lines of it), compiled once."""
        gen = _PythonSource(self._fp)
        gen.statements(stmts, 1)
        source = "def run(m):\n" + "\n".join(gen.lines or ["    pass"]) + "\n"
        scope = {
            "isfinite": math.isfinite,
            "finite": self._finite,
            "STError": STError,
            "STFloatingPointError": STFloatingPointError,
        }
        exec(compile(source, f"<ST {self.name}>", "exec"), scope)
        run, mem = scope["run"], self._mem
        return lambda: run(mem)

    def _finite(self, *vals) -> None:
        """Raise on the first non-finite value of ``vals`` (a trapping floating-point unit)."""
        for v in vals:
            if not math.isfinite(v):
                raise STFloatingPointError(f"arithmetic on or producing a non-finite value ({v!r})")


class _PythonSource:
    """The Python lines of a statement list of the tree, in the order the tree evaluates it:
    every operand into a temporary first (left before right, an element's value before its
    index), then the operation and its checks (DINT range, array bounds and, with
    ``fp_exceptions``, a non-finite operand or result and an ordered comparison with a NaN)."""

    def __init__(self, fp_exceptions: bool) -> None:
        self.fp = fp_exceptions
        self.lines: list[str] = []
        self.k = 0

    def emit(self, depth: int, line: str) -> None:
        self.lines.append("    " * depth + line)

    def temp(self) -> str:
        self.k += 1
        return f"t{self.k}"

    def statements(self, stmts, depth: int) -> None:
        if not stmts:
            self.emit(depth, "pass")
        for st in stmts:
            self.statement(st, depth)

    def statement(self, st, depth: int) -> None:
        kind = st[0]
        if kind == "assign":
            _, name, index, value = st
            v = self.expr(value, depth)
            if index is None:
                self.emit(depth, f"m[{name!r}] = {v}")
                return
            i = self.expr(index, depth)
            self.bounds(name, i, depth)
            self.emit(depth, f"m[{name!r}][{i}] = {v}")
        elif kind == "if":
            self.emit(depth, f"if {self.cond(st[1], depth)}:")
            self.statements(st[2], depth + 1)
            self.emit(depth, "else:")
            self.statements(st[3], depth + 1)
        elif kind == "for":
            _, name, lo, hi, body = st
            i, end = self.expr(lo, depth), self.expr(hi, depth)
            self.emit(depth, f"m[{name!r}] = {i}")
            self.emit(depth, f"while m[{name!r}] <= {end}:")
            self.statements(body, depth + 1)
            nxt = self.temp()
            self.emit(depth + 1, f"{nxt} = m[{name!r}] + 1")
            self.dint(nxt, depth + 1)
            self.emit(depth + 1, f"m[{name!r}] = {nxt}")
        else:  # pragma: no cover - the parser builds no other node
            raise STError(f"unknown statement {kind}")

    def dint(self, t: str, depth: int) -> None:
        lo, hi = DINT_RANGE
        self.emit(depth, f"if not {lo} <= {t} <= {hi}:")
        self.emit(depth + 1, f'raise STError(f"DINT overflow: {{{t}}}")')

    def bounds(self, name: str, i: str, depth: int) -> None:
        self.emit(depth, f"if not 0 <= {i} < len(m[{name!r}]):")
        self.emit(depth + 1, f'raise STError(f"index {{{i}}} outside {name}[0..{{len(m[{name!r}]) - 1}}]")')

    def checked(self, depth: int, *vals: str) -> None:
        """With fp_exceptions: raise on the first non-finite of ``vals`` (temporaries)."""
        if self.fp:
            self.emit(depth, f"if not ({' and '.join(f'isfinite({v})' for v in vals)}):")
            self.emit(depth + 1, f"finite({', '.join(vals)})")

    def expr(self, n, depth: int) -> str:
        """Emit the lines that compute expression ``n``; the temporary that holds it."""
        kind, t = n[0], self.temp()
        if kind == "var":
            self.emit(depth, f"{t} = m[{n[1]!r}]")
        elif kind == "lit":
            self.emit(depth, f"{t} = {n[1]!r}")
        elif kind == "member":
            self.emit(depth, f"{t} = m[{n[1]!r}][{n[2]!r}]")
        elif kind == "elem":
            i = self.expr(n[2], depth)
            self.bounds(n[1], i, depth)
            self.emit(depth, f"{t} = m[{n[1]!r}][{i}]")
        elif kind == "bin":
            _, op, a, b, typ = n
            x, y = self.expr(a, depth), self.expr(b, depth)
            if typ == "LREAL":
                self.checked(depth, x, y)
            self.emit(depth, f"{t} = {x} {op} {y}")
            if typ == "LREAL":
                self.checked(depth, t)
            else:
                self.dint(t, depth)
        elif kind == "neg":
            x = self.expr(n[1], depth)
            if n[2] == "LREAL":
                self.checked(depth, x)
            self.emit(depth, f"{t} = -{x}")
            if n[2] != "LREAL":
                self.dint(t, depth)
        else:  # pragma: no cover
            raise STError(f"unknown expression {kind}")
        return t

    def cond(self, c, depth: int) -> str:
        """Emit the lines that compute condition ``c``; the temporary that holds it."""
        kind = c[0]
        if kind in ("bool", "not"):
            t = self.temp()
            self.emit(depth, f"{t} = {'not ' if kind == 'not' else ''}m[{c[1]!r}]")
            return t
        if kind == "and":  # every side evaluated, as on a PLC
            parts = [self.cond(p, depth) for p in c[1]]
            t = self.temp()
            self.emit(depth, f"{t} = {' and '.join(parts)}")
            return t
        _, op, a, b = c
        x, y = self.expr(a, depth), self.expr(b, depth)
        if self.fp and op not in ("=", "<>"):  # equality is quiet on a NaN
            self.emit(depth, f"if isinstance({x}, float) and ({x} != {x} or {y} != {y}):")
            self.emit(depth + 1, f'raise STFloatingPointError("ordered comparison {op} with a NaN")')
        t = self.temp()
        self.emit(depth, f"{t} = {x} {_PY_COMPARISON[op]} {y}")
        return t


_PY_COMPARISON = {"=": "==", "<>": "!=", "<": "<", "<=": "<=", ">": ">", ">=": ">="}


class InterpretedController:
    """The generated function block run by :class:`STFunctionBlock`, with the runtime
    interface of :class:`~rdht.control.controller.TorqueController` (``reset``/``prime`` set
    ``bReset``/``bPrime`` for the next cycle, as a PLC program would)."""

    def __init__(self, st_text: str, torque_limit: float, fp_exceptions: bool = True) -> None:
        self.fb = STFunctionBlock(st_text, fp_exceptions=fp_exceptions)
        self.torque_limit = torque_limit
        self._pending = {"bReset": False, "bPrime": False}
        self._fault = 0

    def step(self, setpoint: float, measurement: float) -> float:
        """One cycle with ``setpoint`` and ``measurement`` (Nm); the command (Nm)."""
        out = self.fb(fSetpoint=setpoint, fMeasurement=measurement, **self._pending)
        self._pending = {"bReset": False, "bPrime": False}
        if "BUPDATE" in self.fb.inputs:
            self._pending["bUpdate"] = False
        self._fault = out["NFAULT"]
        self.update_result = out.get("NUPDATERESULT")
        return out["FCOMMAND"]

    def set_coefficients(self, coefficients: dict) -> None:
        """``bUpdate`` with ``stCoefficients`` = ``coefficients`` (every parameter by name) for
        the next cycle, as a PC-side adapter writes them; ``update_result`` after that cycle
        is the block's ``nUpdateResult`` (0 installed, 1 refused)."""
        from rdht.control import equations as eq

        self._pending["bUpdate"] = True
        self._pending["stCoefficients"] = {n: coefficients[n] for n in eq.PARAMS}

    def reset(self) -> None:
        """The next cycle runs with ``bReset`` TRUE (the state at rest before its sample)."""
        self._pending["bReset"] = True

    def prime(self, command: float) -> None:
        """The next cycle runs with ``bPrime`` TRUE: the state at rest at ``command`` (Nm) before its sample."""
        self._pending["bPrime"] = True
        self.fb.poke("fPrimeCommand", float(command))

    @property
    def fault(self) -> int:
        """Fault bits of the last cycle (``nFault``)."""
        return self._fault

    def poke(self, state: str, value) -> None:
        """Overwrite the block's state ``s_<state>`` (tests: a corrupted state)."""
        self.fb.poke("s_" + state, value)

    @property
    def named_state(self) -> dict:
        """Every state of the block by the kernel's names, the delay line as a list."""
        from rdht.control import equations as eq

        out = {n: self.fb.get("s_" + n) for n in eq.STATES}
        out["ring"] = list(self.fb.get("s_ring"))
        return out
