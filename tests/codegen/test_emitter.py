"""The one walk over the IR and its three back ends: a procedure holding every kind of node is
written by each back end in its own syntax, with the same operations in the same order, and the
Python it writes computes what the IR says."""

import math

import pytest

from rdht.codegen.c import CEmitter
from rdht.codegen.python import PythonEmitter, const_name
from rdht.codegen.st import STEmitter
from rdht.control import equations as eq

# every node kind: a comparison, a boolean local and its negation, a range check, a ring store
# and fill, if/else, a negation, products and sums of a field, an input, a local and literals
PROC = eq.Procedure(
    name="probe",
    inputs=("setpoint",),
    locals={"ok": "bool", "w": "real"},
    body=(
        eq.CheckRange("ok", "setpoint", eq.RealMax()),
        eq.If(
            eq.NotB(eq.BoolRef("ok")),
            (eq.Assign("w", eq.R(0.5)),),
            (eq.Assign("w", -(eq.Ref("c0") * eq.Ref("setpoint")) + eq.R(2.0)),),
        ),
        eq.If(eq.BoolRef("ok"), (eq.StoreRing(eq.I(1), eq.Ref("w")),)),
        eq.If(eq.ne(eq.Ref("d"), eq.I(0)), (eq.FillRing(eq.Ref("w")),)),
        eq.Assign("u", eq.RingRef(eq.I(1))),
    ),
    returns="",
)


#: what each back end writes for PROC's body: the same operations in the same order
WRITTEN = {
    "python": (
        lambda: PythonEmitter(PROC),
        [
            "ok = (setpoint == setpoint) and (setpoint <= REAL_MAX) and (setpoint >= -REAL_MAX)",
            "if not ok:",
            "    w = 0.5",
            "else:",
            "    w = (-(s[P_C0] * setpoint)) + 2.0",
            "if ok:",
            "    s[RING + 1] = w",
            "if int(s[P_D]) != 0:",
            "    for _j in range(int(s[P_NB])):",
            "        s[RING + _j] = w",
            "s[S_U] = s[RING + 1]",
        ],
    ),
    "c": (
        lambda: CEmitter(PROC, "float"),
        [
            "ok = (setpoint == setpoint) && (setpoint <= 3.40282347e+38f) && (setpoint >= -3.40282347e+38f);",
            "if (!ok) {",
            "    w = 0.5f;",
            "} else {",
            "    w = ((-(c->k.c0 * setpoint)) + 2.0f);",
            "}",
            "if (ok) {",
            "    c->ring[1] = w;",
            "}",
            "if (c->k.d != 0) {",
            "    for (j = 0; j < RDHT_CTL_NB; ++j) {",
            "        c->ring[j] = w;",
            "    }",
            "}",
            "c->u = c->ring[1];",
        ],
    ),
    "st": (
        lambda: STEmitter(PROC),
        [
            "t_ok := FALSE;",
            "IF fSetpoint = fSetpoint THEN",
            "    IF (fSetpoint <= 1.7976931348623157E308) AND (fSetpoint >= (-1.7976931348623157E308)) THEN",
            "        t_ok := TRUE;",
            "    END_IF;",
            "END_IF;",
            "IF NOT t_ok THEN",
            "    t_w := 0.5;",
            "ELSE",
            "    t_w := ((-(K_C0 * fSetpoint)) + 2.0);",
            "END_IF;",
            "IF t_ok THEN",
            "    s_ring[1] := t_w;",
            "END_IF;",
            "IF K_D <> 0 THEN",
            "    FOR t_j := 0 TO (K_NB - 1) DO",
            "        s_ring[t_j] := t_w;",
            "    END_FOR;",
            "END_IF;",
            "s_u := s_ring[1];",
        ],
    ),
}


@pytest.mark.parametrize("back_end", list(WRITTEN))
def test_each_back_end_writes_every_node_in_its_syntax(back_end):
    emitter, expected = WRITTEN[back_end]
    assert emitter().statements(PROC.body, "") == expected


def test_the_python_written_computes_what_the_ir_says():
    source = PythonEmitter(PROC).function()
    ns = {const_name(f.name): eq.INDEX[f.name] for f in eq.LAYOUT}
    ns.update(RING=eq.RING_START, REAL_MAX=1.7976931348623157e308)
    exec(source, ns)
    nb = 3
    for setpoint, expected in ((4.0, -(1.5 * 4.0) + 2.0), (math.nan, 0.5)):
        s = [0.0] * (eq.RING_START + nb)
        s[eq.INDEX["c0"]], s[eq.INDEX["d"]], s[eq.INDEX["nb"]] = 1.5, 1.0, float(nb)
        ns["probe"](s, setpoint)
        # a finite setpoint stores w at ring[1] and the fill overwrites every element with it;
        # NaN skips the store, the fill still writes w = 0.5 everywhere
        assert s[eq.RING_START : eq.RING_START + nb] == [expected] * nb
        assert s[eq.INDEX["u"]] == expected
