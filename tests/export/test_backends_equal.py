"""The one description of the difference equations and its three back ends (numba, C, ST)."""

import os

from rdht.codegen import python as pygen
from rdht.control import equations


def test_generated_kernel_is_current():
    """The numba kernel module is exactly what the description generates (no hand edits, no drift)."""
    path = os.path.join(os.path.dirname(equations.__file__), "_kernel_generated.py")
    with open(path, encoding="utf-8") as f:
        assert f.read() == pygen.python_source(), "run: python -m rdht.codegen.python"


# --- shared harness: one scripted closed-loop stream for every back end -------------------------

import math  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from rdht.control.controller import TorqueController  # noqa: E402
from rdht.control.filters import Biquad  # noqa: E402
from rdht.control.tuning import DiscretePid  # noqa: E402
from rdht.model.plant import PlantModel  # noqa: E402

PLANT = PlantModel.from_table1(150)


def controllers():
    """Every structure, the bare PID, explicit gains on the back-calculation path (a zero of
    C(z) at -2.58, yet a stable loop: single precision is compared in stable loops only, an
    unstable one amplifies any rounding), a
    non-identity F(z) (so every coefficient of the generic equations is exercised), a
    non-zero safe output and an integer-sample delay."""
    out = {
        f"design-{s}": TorqueController.design(PLANT, 25.0, 0.7071, structure=s) for s in TorqueController.structures
    }
    out["no-predictor"] = TorqueController.design(PLANT, 25.0, 0.7071, smith=False)
    out["explicit-backcalc"] = TorqueController(
        DiscretePid(c0=0.01, r_i=0.03, r_f=0.005, a=0.5, dt_s=1e-3), model=PLANT, safe_output=0.7, torque_limit=8.0
    )
    pid = TorqueController.design(PLANT, 20.0, 1.0).pid
    out["filtered-d2"] = TorqueController(
        pid, model=PlantModel(32.02, 0.0831, 2e-3), error_filter=Biquad(0.6, 0.3, 0.1, -0.4, 0.05)
    )
    return out


def scripted_stream(n: int, seed: int = 0):
    """(setpoint, measurement corruption, events) for ``n`` samples: steps, a chirp, a
    saturation episode, NaN/inf/huge inputs on both channels, resets and primes (incl. NaN)."""
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    t = k * 1e-3
    r = np.where((k // 700) % 2 == 1, 4.0, -2.0)  # steps
    seg = (k >= n // 4) & (k < n // 2)
    r[seg] = 3.0 * np.sin(
        2 * np.pi * (1.0 + 40.0 * (t[seg] - t[seg][0]) / (t[seg][-1] - t[seg][0] + 1e-9)) * (t[seg] - t[seg][0])
    )  # chirp 1 -> 41 Hz
    sat = (k >= n // 2) & (k < n // 2 + n // 10)
    r[sat] = 60.0  # far beyond the limit: a long saturation
    r = r + 0.05 * rng.standard_normal(n)
    bad = [math.nan, math.inf, -math.inf, 1e300, -1e300, 2e9, -1e12]
    corrupt_y = {int(j): bad[i % len(bad)] for i, j in enumerate(rng.choice(n, size=n // 150, replace=False))}
    corrupt_r = {int(j): bad[(i + 3) % len(bad)] for i, j in enumerate(rng.choice(n, size=n // 300, replace=False))}
    for j in range(n // 3, n // 3 + 40):  # a sensor outage
        corrupt_y[j] = math.nan
    events = {
        n // 5: ("reset",),
        (2 * n) // 5: ("prime", 2.5),
        (3 * n) // 4: ("prime", math.nan),
        (4 * n) // 5: ("prime", 1e300),
        (9 * n) // 10: ("reset",),
        (17 * n) // 20: ("corrupt", "x0_1"),
        (19 * n) // 20: ("corrupt", "i"),
    }
    return r, corrupt_r, corrupt_y, events


def drive(ctl, script, plant=PLANT, dt=1e-3):
    """Run ``ctl`` (anything with step/reset/prime/fault) in closed loop with the exactly
    sampled plant; returns (commands, faults after each step, faults after each event)."""
    r, corrupt_r, corrupt_y, events = script
    dp = plant.discretize(dt)
    d = dp.delay_samples
    (p00, p01), (p10, p11) = dp.phi.tolist()
    ga, gb = dp.gamma_a.tolist(), dp.gamma_b.tolist()
    n = len(r)
    hist = [0.0] * (n + d + 2)
    xa = xb = 0.0
    u_out = np.empty(n)
    f_out = np.empty(n, dtype=int)
    step = ctl.step
    ev_faults = []
    for k in range(n):
        ev = events.get(k)
        if ev is not None:
            if ev[0] == "reset":
                ctl.reset()
            elif ev[0] == "prime":
                ctl.prime(ev[1])
            else:
                corrupt(ctl, ev[1])
            ev_faults.append(ctl.fault)
        y = xa
        u = step(corrupt_r.get(k, r[k]), corrupt_y.get(k, y))
        u_out[k] = u
        f_out[k] = ctl.fault
        hist[k + d + 1] = u
        ua, ub = hist[k], hist[k + 1]
        xa, xb = p00 * xa + p01 * xb + ga[0] * ua + gb[0] * ub, p10 * xa + p11 * xb + ga[1] * ua + gb[1] * ub
    return u_out, f_out, ev_faults


def corrupt(ctl, name):
    """Make one internal state NaN, as a memory fault would (to exercise the state guard)."""
    if isinstance(ctl, TorqueController):
        ctl.state[equations.INDEX[name]] = math.nan
    elif hasattr(ctl, "_c"):  # the compiled C
        setattr(ctl._c, name, math.nan)
    else:  # the Structured Text interpreter
        ctl.poke(name, math.nan)


def test_stream_covers_every_path():
    """The harness reaches saturation, each fault bit and the bumpless restart."""
    ctl = controllers()["design-smith"]
    u, f, _ = drive(ctl, scripted_stream(20_000))
    assert np.any(np.abs(u) == ctl.torque_limit)
    for bit in (1, 2, 4):
        assert np.any(f & bit), bit
    assert np.all(np.isfinite(u)) and np.max(np.abs(u)) <= ctl.torque_limit


# --- C ------------------------------------------------------------------------------------------

import subprocess  # noqa: E402

from rdht.export import c as cexport  # noqa: E402

N_C = 24_000


@pytest.fixture(scope="module")
def c_builds(tmp_path_factory):
    cexport.find_compiler()  # no compiler: fail loudly, never skip
    out = {}
    for name, ctl in controllers().items():
        for prec in cexport.PRECISIONS:
            out[name, prec] = cexport.CompiledController(ctl, prec, build_dir=tmp_path_factory.mktemp(f"{name}-{prec}"))
    return out


@pytest.mark.parametrize("name", list(controllers()))
def test_c_double_is_bit_identical_to_the_kernel(name, c_builds):
    script = scripted_stream(N_C, seed=1)
    ref = controllers()[name]
    u_py, f_py, e_py = drive(ref, script)
    u_c, f_c, e_c = drive(c_builds[name, "double"], script)
    assert e_c == e_py
    # bit for bit: same IEEE operations in the same order, no contraction (-ffp-contract=off)
    assert np.array_equal(u_c, u_py), np.max(np.abs(u_c - u_py))
    assert np.array_equal(f_c, f_py)
    state_c, state_py = c_builds[name, "double"].named_state, ref.named_state
    for key, v in state_py.items():
        assert np.array_equal(state_c[key], v), key


@pytest.mark.parametrize("name", list(controllers()))
def as_float32(script):
    """The stream as a single-precision target receives it (1e300 becomes inf)."""
    r, cr, cy, ev = script
    f = lambda v: float(np.float32(v))  # noqa: E731
    with np.errstate(over="ignore"):
        return (
            r.astype(np.float32).astype(float),
            {k: f(v) for k, v in cr.items()},
            {k: f(v) for k, v in cy.items()},
            {k: (e[0], f(e[1])) if e[0] == "prime" else e for k, e in ev.items()},
        )


@pytest.mark.parametrize("name", list(controllers()))
def test_c_float_within_1e5_of_the_limit(name, c_builds):
    script = as_float32(scripted_stream(N_C, seed=2))
    ref = controllers()[name]
    u_py, f_py, e_py = drive(ref, script)
    u_c, f_c, e_c = drive(c_builds[name, "float"], script)
    assert e_c == e_py
    # single precision: the required bound, 1e-5 of the torque limit, per sample
    assert np.max(np.abs(u_c - u_py)) <= 1e-5 * ref.torque_limit
    assert np.array_equal(f_c, f_py)


def test_c_open_loop_random_stream_bit_identical(c_builds):
    """Inputs that no loop would produce (any float, both channels), 20,000 samples."""
    rng = np.random.default_rng(7)
    vals = np.concatenate(
        [
            rng.normal(0, 5, 15000),
            rng.normal(0, 1e10, 2000),
            np.array([math.nan, math.inf, -math.inf, 0.0, -0.0, 5e-324, 1e308] * 430),
        ]
    )
    r, y = rng.permutation(vals), rng.permutation(vals)
    ref = controllers()["design-smith"]
    cc = c_builds["design-smith", "double"]
    cc.reset()
    u_py = np.array([ref.step(a, b) for a, b in zip(r, y, strict=True)])
    u_c = np.array([cc.step(a, b) for a, b in zip(r, y, strict=True)])
    assert len(r) >= 20_000 and np.array_equal(u_c, u_py)


def test_c_object_compiles_cleanly_without_contraction_flag_and_has_no_globals_and_no_calls(tmp_path):
    """-std=c99 -Wall -Wextra -Werror -pedantic -O2, the flags a firmware build uses: no
    diagnostic (and the header comment says why the tests add -ffp-contract=off). nm on that
    object: only code and read-only data (the const coefficients), no .data/.bss (no
    globals), no undefined symbol (no heap, no I/O, no library call at all)."""
    import shutil

    nm = shutil.which("nm")
    assert nm, "nm (binutils) is needed to inspect the object file"
    firmware = [f for f in cexport.CFLAGS if f != "-ffp-contract=off"]
    assert firmware == ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]
    for prec in cexport.PRECISIONS:
        d = tmp_path / prec
        d.mkdir()
        cexport.write(controllers()["filtered-d2"], d, prec)
        text = (d / "rdht_ctl.c").read_text()
        assert "#include <" not in text and "malloc" not in text and "printf" not in text
        assert "-ffp-contract=off" in (d / "rdht_ctl.h").read_text()
        obj = d / f"rdht_ctl_{prec}.o"
        proc = subprocess.run(
            [cexport.find_compiler(), *firmware, "-c", str(d / "rdht_ctl.c"), "-o", str(obj)],
            capture_output=True,
            text=True,
        )
        assert proc.returncode == 0 and not proc.stderr.strip(), proc.stderr
        syms = [
            line.split()
            for line in subprocess.run([nm, str(obj)], capture_output=True, text=True, check=True).stdout.splitlines()
        ]
        kinds = {s[-2] for s in syms}
        assert kinds <= {"T", "t", "r", "R", "n", "N"}, kinds
        exported = {s[-1] for s in syms if s[-2] == "T"}
        assert exported == {
            "rdht_ctl_init",
            "rdht_ctl_reset",
            "rdht_ctl_step",
            "rdht_ctl_fault",
            "rdht_ctl_prime",
            "rdht_ctl_set_coefficients",
        }


def test_c_api_names(tmp_path):
    ctl = controllers()["design-smith"]
    files = cexport.generate_for(ctl, "float")
    h = files["rdht_ctl.h"]
    for sig in (
        "} rdht_ctl_t;",
        "void rdht_ctl_init(rdht_ctl_t *c);",
        "void rdht_ctl_reset(rdht_ctl_t *c);",
        "float rdht_ctl_step(rdht_ctl_t *c, float setpoint, float measurement);",
        "int rdht_ctl_fault(const rdht_ctl_t *c);",
        "void rdht_ctl_prime(rdht_ctl_t *c, float command);",
    ):
        assert sig in h
    with pytest.raises(ValueError, match="precision must be one of"):
        cexport.generate_for(ctl, "half")


def test_c_compile_errors_are_reported(tmp_path):
    (tmp_path / "rdht_ctl.c").write_text("int f(void) { return 1 }\n")
    with pytest.raises(RuntimeError, match="failed"):
        cexport.build_shared(tmp_path)


# --- Structured Text ------------------------------------------------------------------------------

import sys  # noqa: E402

from st_interpreter import InterpretedController, STError, STFloatingPointError, STFunctionBlock  # noqa: E402

from rdht.export import st as stexport  # noqa: E402

N_ST = 2_000  # the interpreter walks a tree per statement: fewer samples, every path still covered
_BLARK_SCRIPT = """
import sys, blark.parse as p
bad = [(r.item.identifier if r.item else "?", str(r.exception)[:300]) for f in sys.argv[1:] for r in p.parse(f) if r.exception]
print(bad or "ok")
"""
#: the lines that continue a compound statement at its own indentation
_ST_CLOSERS = ("ELSE", "END_IF;", "END_FOR;")


def st_statements(lines: list[str], depth: int = 0) -> list:
    """The statements of generated ST ``lines`` (indented four spaces per level, ``depth`` here):
    each a list of its parts, (line, nested statements): a compound statement's head, its
    ELSE and its END_* at the head's indentation."""
    out, i, pad = [], 0, "    " * depth
    while i < len(lines):
        assert lines[i].startswith(pad) and not lines[i][len(pad)].isspace(), lines[i]
        parts = [(lines[i], [])]
        i += 1
        while i < len(lines):
            if lines[i].startswith(pad + "    "):
                j = i
                while j < len(lines) and lines[j].startswith(pad + "    "):
                    j += 1
                parts[-1][1].extend(st_statements(lines[i:j], depth + 1))
                i = j
            elif lines[i][len(pad) :] in _ST_CLOSERS:
                parts.append((lines[i], []))
                i += 1
                if lines[i - 1][len(pad) :] != "ELSE":
                    break
            else:
                break
        out.append(parts)
    return out


def st_lines(statements) -> list[str]:
    """The lines of ``statements`` (:func:`st_statements` inverted)."""
    return [x for s in statements for line, kids in s for x in (line, *st_lines(kids))]


def st_form(statement, names) -> str:
    """A statement's own lines (a compound one's head, ELSE and END_*, each followed by ``...``
    where it holds statements) with every declared name (``names``, a compiled pattern) as
    ``x`` and without indentation: two statements of one form differ only in which declared
    variables or structure fields they name, and in the statements they hold."""
    return "\n".join(names.sub("x", line.strip()) + ("\n..." if kids else "") for line, kids in statement)


def st_forms(statements, names) -> set[str]:
    """The forms of ``statements`` and of every statement nested in them."""
    return {f for s in statements for f in (st_form(s, names), *st_forms([k for _, ks in s for k in ks], names))}


def one_of_each_form(lines: list[str], names) -> list[str]:
    """``lines`` (the block's body) with the statements left out that neither are of a form
    not seen before nor hold one; a part of a compound statement kept keeps at least its first
    statement (no statement list is left empty)."""
    seen = set()

    def keep(statements):
        kept = []
        for s in statements:
            new = st_form(s, names) not in seen
            seen.add(st_form(s, names))
            parts = [(line, keep(kids), kids) for line, kids in s]
            if new or any(k for _, k, _ in parts):
                kept.append([(line, k or kids[:1]) for line, k, kids in parts])
        return kept

    return st_lines(keep(st_statements(lines)))


def declared_names(files: dict[str, str]):
    """A pattern of every name the generated .st declares (the block's inputs, outputs,
    variables and coefficients; the coefficient structure's fields)."""
    import re

    names = set(re.findall(r"^\s*(\w+)\s*:", files[stexport.ST_FILE], re.M))
    return re.compile(r"\b(" + "|".join(sorted(names, key=len, reverse=True)) + r")\b")


def blark_case(ctl) -> dict[str, str]:
    """{file name: text} of the TwinCAT files blark checks: the .TcDUT as generated, and the
    .TcPOU with its declaration whole and its body cut to one statement of each form.

    Why this checks what the whole .TcPOU would: blark's Earley parser takes time in
    proportion to the text, and the body repeats a few forms many times (a check per
    coefficient); statements of one form are the same sequence of tokens (the same keywords,
    operators and literals) in which only declared identifiers differ, so the grammar accepts
    all of them or none. Every declared name is parsed as an identifier where it is declared
    (the declaration and the .TcDUT are parsed whole); test_the_blark_case_holds_every_form
    shows that each form of the body is in the cut one."""
    files = stexport.generate_for(ctl)
    body = "\n".join(stexport.implementation())
    cut = "\n".join(one_of_each_form(stexport.implementation(), declared_names(files)))
    assert files[stexport.TCPOU_FILE].count(body) == 1
    return {
        stexport.TCPOU_FILE: files[stexport.TCPOU_FILE].replace(body, cut),
        stexport.TCDUT_FILE: files[stexport.TCDUT_FILE],
    }


@pytest.fixture(scope="module")
def st_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("st")
    stexport.write(controllers()["filtered-d2"], d)
    return d


def _start_blark():
    """TwinCAT-grammar syntax check of the generated .TcPOU and .TcDUT with blark (a test-only
    extra), on :func:`blark_case`. Its Earley parser is slow, so it starts in a subprocess when
    the module's first test runs and runs beside the other tests; the last test of the module
    collects it."""
    import importlib.util
    import tempfile

    if importlib.util.find_spec("blark") is None:
        return None
    d = tempfile.mkdtemp(prefix="rdht_blark_")
    paths = []
    for name, text in blark_case(controllers()["filtered-d2"]).items():
        paths.append(os.path.join(d, name))
        with open(paths[-1], "w", encoding="utf-8") as fh:
            fh.write(text)
    return subprocess.Popen(
        [sys.executable, "-c", _BLARK_SCRIPT, *paths],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    ), d


_BLARK = None  # (process, folder), set by _blark_beside_the_module


@pytest.fixture(scope="module", autouse=True)
def _blark_beside_the_module():
    """Starts the blark check with the module's first test, in the one process that runs this
    module (started at import, every process that collected the module paid for a parse whose
    result only one of them read); stops it if its test did not run."""
    global _BLARK
    _BLARK = _start_blark()
    yield
    if _BLARK is not None and _BLARK[0].poll() is None:
        import shutil

        _BLARK[0].kill()
        _BLARK[0].communicate()
        shutil.rmtree(_BLARK[1], ignore_errors=True)


def test_st_files_written(st_dir):
    assert sorted(p.name for p in st_dir.iterdir()) == [stexport.TCPOU_FILE, stexport.ST_FILE, stexport.TCDUT_FILE]
    text = (st_dir / stexport.ST_FILE).read_text()
    assert text.count("FUNCTION_BLOCK FB_RdhtTorqueController") == 1
    for name in (
        "fSetpoint : LREAL",
        "fMeasurement : LREAL",
        "bReset : BOOL",
        "fCommand : LREAL",
        "nFault : DINT",
        "s_ring : ARRAY[0..3] OF LREAL",
    ):
        assert name in text
    import re

    code = re.sub(r"\(\*.*?\*\)", "", text, flags=re.DOTALL)  # without comments
    for forbidden in ("POINTER", "REFERENCE", "ADR", "__NEW", "/", "^", "SIZEOF", "MEMCPY"):
        assert forbidden not in code, forbidden  # no pointers, no dynamic memory, no division


def test_tcpou_is_well_formed_xml(st_dir):
    import xml.etree.ElementTree as ET

    root = ET.parse(st_dir / stexport.TCPOU_FILE).getroot()
    assert root.tag == "TcPlcObject"
    pou = root.find("POU")
    assert pou.get("Name") == "FB_RdhtTorqueController" and pou.get("Id").startswith("{")
    decl, impl = pou.find("Declaration").text, pou.find("Implementation/ST").text
    assert "END_FUNCTION_BLOCK" not in decl and "FUNCTION_BLOCK FB_RdhtTorqueController" in decl
    st_text = (st_dir / stexport.ST_FILE).read_text()
    # the .st declares the coefficient structure first (TwinCAT has it as its own DUT)
    types = "\n".join(stexport.coefficients_type()) + "\n\n"
    assert st_text == types + decl.rstrip("\n") + "\n" + impl.rstrip("\n") + "\nEND_FUNCTION_BLOCK\n"
    dut = ET.parse(st_dir / stexport.TCDUT_FILE).getroot().find("DUT")
    assert dut.get("Name") == stexport.COEFFS_TYPE and dut.find("Declaration").text.strip() == types.strip()


@pytest.mark.parametrize("name", list(controllers()))
def test_st_matches_the_kernel_with_fp_exceptions_enabled(name):
    """The ST, run by the strict interpreter with floating-point exceptions trapping, gives the
    kernel's commands and fault bits bit for bit over steps, chirp, saturation, NaN/inf/huge
    inputs, reset and prime: no arithmetic ever touches a non-finite value."""
    ref = controllers()[name]
    r, cr, cy, ev = scripted_stream(N_ST, seed=3)
    ev = {k: e for k, e in ev.items() if e[0] != "corrupt"}  # a corrupted state traps on a PLC
    ic = InterpretedController(stexport.generate_for(ref)[stexport.ST_FILE], ref.torque_limit, fp_exceptions=True)
    u_py, f_py, _ = drive(ref, (r, cr, cy, ev))
    u_st, f_st, _ = drive(ic, (r, cr, cy, ev))
    assert np.array_equal(u_st, u_py) and np.array_equal(f_st, f_py)
    assert np.any(f_py & 1) and np.any(f_py & 2) and np.any(np.abs(u_py) == ref.torque_limit)
    st_state, py_state = ic.named_state, ref.named_state
    for key, v in py_state.items():
        assert np.array_equal(np.asarray(st_state[key], dtype=float), np.asarray(v, dtype=float)), key


def test_st_state_guard_without_fp_traps():
    """With IEEE semantics (no trapping) a corrupted state is caught by the guard, as in the kernel."""
    ref = controllers()["design-smith"]
    script = scripted_stream(N_ST, seed=4)
    ic = InterpretedController(stexport.generate_for(ref)[stexport.ST_FILE], ref.torque_limit, fp_exceptions=False)
    u_py, f_py, _ = drive(ref, script)
    u_st, f_st, _ = drive(ic, script)
    assert np.any(f_py & 4)
    assert np.array_equal(u_st, u_py) and np.array_equal(f_st, f_py)


def test_st_corrupted_state_traps_with_fp_exceptions():
    ref = controllers()["design-smith"]
    ic = InterpretedController(stexport.generate_for(ref)[stexport.ST_FILE], ref.torque_limit)
    ic.step(1.0, 0.0)
    ic.poke("x0_1", math.nan)
    with pytest.raises(STFloatingPointError):
        ic.step(1.0, 0.0)


FB = (
    "FUNCTION_BLOCK X\nVAR_INPUT\n a : LREAL;\nEND_VAR\n"
    "VAR\n b : LREAL;\n n : DINT;\n ok : BOOL;\n r : ARRAY[0..1] OF LREAL;\nEND_VAR\n"
)


@pytest.mark.parametrize(
    "body, match",
    [
        ("b := a / 2.0;", "unexpected character '/'"),
        ("b := ABS(a);", "unknown identifier ABS"),
        ("n := b;", "expression of type LREAL where DINT is needed"),
        ("b := a + 1;", "no implicit conversion"),
        ("a := 1.0;", "cannot be assigned"),
        ("c := 1.0;", "unknown identifier"),
        ("WHILE ok DO b := 1.0; END_WHILE;", "unknown identifier WHILE|unexpected"),
        ("IF a > 1 THEN b := 1.0; END_IF;", "comparison of LREAL with DINT"),
        ("IF a > 1.0 THEN b := 1.0; ELSIF a < 0.0 THEN b := 2.0; END_IF;", "ELSIF|unknown identifier"),
        ("ok := a > 1.0;", "TRUE or FALSE only"),
        ("b := r[2];", None),  # parses; fails at run time
    ],
)
def test_st_interpreter_rejects_anything_outside_the_subset(body, match):
    text = FB + body + "\nEND_FUNCTION_BLOCK\n"
    if match is None:
        fb = STFunctionBlock(text)
        with pytest.raises(STError, match=r"index 2 outside R\[0..1\]"):
            fb(a=0.0)
        return
    with pytest.raises(STError, match=match):
        STFunctionBlock(text)


def test_st_interpreter_fp_traps_and_quiet_equality():
    fb = STFunctionBlock(
        FB + "IF a = a THEN ok := TRUE; ELSE ok := FALSE; END_IF;\n"
        "IF ok THEN b := a * 2.0; END_IF;\nEND_FUNCTION_BLOCK\n"
    )
    fb(a=math.nan)  # NaN = NaN is quiet, and the guarded product is skipped
    assert fb.get("ok") is False
    fb(a=1.5)
    assert fb.get("ok") is True and fb.get("b") == 3.0
    with pytest.raises(STFloatingPointError):  # overflow to inf traps
        STFunctionBlock(FB + "b := a * 10.0;\nEND_FUNCTION_BLOCK\n")(a=1e308)
    with pytest.raises(STFloatingPointError, match="ordered comparison"):
        STFunctionBlock(FB + "IF a > 0.0 THEN b := 1.0; END_IF;\nEND_FUNCTION_BLOCK\n")(a=math.nan)
    with pytest.raises(STError, match="DINT overflow"):
        STFunctionBlock(FB + "n := 2147483647;\nn := n + 1;\nEND_FUNCTION_BLOCK\n")(a=0.0)


def test_st_lreal_literals_round_trip():
    for x in (0.1, -0.181647467093284, 1e-5, 2.2866521680988685e-14, 1.7976931348623157e308, 5e-324, 196.0):
        lit = stexport.lreal(x)
        assert "." in lit.split("E")[0] and float(lit) == x
    with pytest.raises(ValueError, match="not finite"):
        stexport.lreal(math.inf)


def test_the_blark_case_holds_every_form():
    """The body blark parses is the generated one with statements left out, never changed, and
    every form of statement in the generated body (at every depth) is in it."""
    ctl = controllers()["filtered-d2"]
    files = stexport.generate_for(ctl)
    names = declared_names(files)
    body = stexport.implementation()
    assert st_lines(st_statements(body)) == body  # the statements are read back to the same lines
    cut = one_of_each_form(body, names)
    it = iter(body)
    assert all(line in it for line in cut)  # a subsequence of the body's lines
    assert st_forms(st_statements(cut), names) == st_forms(st_statements(body), names)
    assert len(cut) < len(body) / 4  # what makes the parse fast
    # a name is a declared one only: keywords, operators and literals stay in the form
    assert st_form(st_statements(["IF K_NB > 1.0 THEN", "    t_ok := TRUE;", "END_IF;"])[0], names) == (
        "IF x > 1.0 THEN\n...\nEND_IF;"
    )
    assert st_form(st_statements(["t_ok := NOT s_m;"])[0], names) == "x := NOT x;"
    case = blark_case(ctl)
    assert case[stexport.TCDUT_FILE] == files[stexport.TCDUT_FILE]
    decl = "\n".join(stexport.declaration(ctl.coefficients, cexport.meta_of(ctl)))
    assert decl in case[stexport.TCPOU_FILE]  # the declaration whole


def test_st_blark_syntax():
    """Last in the module: the TwinCAT grammar (blark) accepts the .TcPOU's declaration and
    every form of statement of its body (:func:`blark_case`), and the .TcDUT."""
    import shutil

    if _BLARK is None:
        pytest.importorskip("blark")
    proc, d = _BLARK
    try:
        out, err = proc.communicate(timeout=600)
    finally:
        shutil.rmtree(d, ignore_errors=True)
    assert proc.returncode == 0, err
    assert out.strip() == "ok", out


# --- rdht export ----------------------------------------------------------------------------------

from conftest import tune_argv  # noqa: E402

from rdht.cli import main  # noqa: E402


@pytest.fixture(scope="module")
def ctl_json(tmp_path_factory):
    d = tmp_path_factory.mktemp("ctl")
    assert main([*tune_argv(), "--save", str(d / "ctl.json")]) == 0
    return d / "ctl.json"


def test_export_help_lists_targets(capsys):
    assert main(["export", "--help"]) == 0
    out = capsys.readouterr().out
    assert "{c,st,fmu}" in out and "rdht_ctl.h" in out and "FB_RdhtTorqueController" in out and "--fmi" in out


def test_export_pipeline_c_and_st(ctl_json, tmp_path, capsys):
    """tune --save -> export: the exported C, compiled, runs what the loaded controller runs."""
    assert main(["export", str(ctl_json), "--target", "c", "--out", str(tmp_path / "c"), "--precision", "double"]) == 0
    assert sorted(p.name for p in (tmp_path / "c").iterdir()) == ["rdht_ctl.c", "rdht_ctl.h"]
    assert main(["export", str(ctl_json), "--target", "st", "--out", str(tmp_path / "st")]) == 0
    assert sorted(p.name for p in (tmp_path / "st").iterdir()) == [
        stexport.TCPOU_FILE,
        stexport.ST_FILE,
        stexport.TCDUT_FILE,
    ]
    ctl = TorqueController.load(ctl_json)
    assert (tmp_path / "c" / "rdht_ctl.c").read_text() == cexport.generate_for(ctl)["rdht_ctl.c"]
    assert (tmp_path / "st" / stexport.ST_FILE).read_text() == stexport.generate_for(ctl)[stexport.ST_FILE]
    capsys.readouterr()


@pytest.mark.parametrize("case", ["missing", "schema", "target", "out-is-file", "no-parent", "unwritable", "st-float"])
def test_export_errors_one_line_nothing_written(case, ctl_json, tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["export", str(ctl_json), "--target", "c", "--out", str(out)]
    needle = {
        "missing": "does not exist",
        "schema": '"format" must be "rdht-controller"',
        "target": "invalid choice: 'java'",
        "out-is-file": "exists and is not a directory",
        "no-parent": "parent directory",
        "unwritable": "cannot create it",
        "st-float": "--precision applies to --target c only",
    }[case]
    if case == "missing":
        argv[1] = str(tmp_path / "none.json")
    elif case == "schema":
        (tmp_path / "plant.json").write_text('{"format": "rdht-plant", "version": 1}')
        argv[1] = str(tmp_path / "plant.json")
    elif case == "target":
        argv[3] = "java"
    elif case == "out-is-file":
        out.write_text("x")
    elif case == "no-parent":
        argv[-1] = str(tmp_path / "a" / "b")
    elif case == "unwritable":
        argv[-1] = "/proc/rdht-export-test"  # not creatable, even as root
    elif case == "st-float":
        argv[3:4] = ["st", "--precision", "float"]
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("rdht: error:") and needle in err and err.count("\n") == 1, err
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written
    if case == "out-is-file":
        assert out.read_text() == "x"


def test_export_overwrites_atomically(ctl_json, tmp_path, monkeypatch):
    """A failure while writing leaves the previous files whole and no temporary behind."""
    assert main(["export", str(ctl_json), "--target", "c", "--out", str(tmp_path)]) == 0
    old = (tmp_path / "rdht_ctl.c").read_text()
    import os as _os

    real_replace = _os.replace
    calls = []

    def failing_replace(a, b):
        calls.append(b)
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(_os, "replace", failing_replace)
    assert main(["export", str(ctl_json), "--target", "c", "--out", str(tmp_path), "--precision", "float"]) == 2
    monkeypatch.setattr(_os, "replace", real_replace)
    assert calls and (tmp_path / "rdht_ctl.c").read_text() == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rdht_ctl.c", "rdht_ctl.h"]


# --- software in the loop: the compiled C on the digital twin -----------------------------------


def test_sil_twin_run_with_compiled_c_equals_python_controller(c_builds):
    from rdht.twin.bench import Bench, clamped

    ctl = controllers()["design-smith"]
    cc = c_builds["design-smith", "double"]
    cc.reset()
    state_before = cc.named_state
    k = np.arange(3000)
    sp = np.where((k // 600) % 2 == 1, 3.0, 0.5) + 0.5 * np.sin(2 * np.pi * 7.0 * k * 1e-3)
    sp[2000:2300] = 40.0  # a saturation episode
    log_py = Bench(seed=11).run(clamped(), controller=ctl, setpoint=sp)
    log_c = Bench(seed=11).run(clamped(), controller=cc, setpoint=sp)
    for name, v in log_py.channels.items():
        assert np.array_equal(log_c[name], v), name  # bit for bit, every channel
    assert np.max(np.abs(log_py["T_d"])) == ctl.torque_limit
    after = cc.named_state  # the bench stepped a copy
    assert all(np.array_equal(after[key], v) for key, v in state_before.items())


def test_to_control_matches_the_kernel_without_saturation():
    control = pytest.importorskip("control")
    for name in ("design-smith", "filtered-d2", "no-predictor"):
        ref = controllers()[name]
        sys_ = ref.to_control()
        assert sys_.dt == ref.dt and sys_.ninputs == 2 and sys_.noutputs == 1
        rng = np.random.default_rng(2)
        # the controller alone (no plant closing the loop) has poles on or beyond the unit circle
        # (the integrator; the predictor's inner loop): a short, small record stays linear
        r, y = 1e-3 * rng.standard_normal((2, 120))
        resp = control.forced_response(sys_, T=np.arange(120) * ref.dt, U=np.vstack([r, y]))
        u = np.array([ref.step(a, b) for a, b in zip(r, y, strict=True)])
        assert np.max(np.abs(u)) < 0.5 * ref.torque_limit
        # same linear map, different operation order: rounding-level agreement
        np.testing.assert_allclose(np.ravel(resp.outputs), u, rtol=0, atol=1e-12)
    # without predictor and with F = 1 the transfer from the error is the PID's C(z)
    ref = controllers()["no-predictor"]
    num, den = ref.pid.tf()
    g = control.ss2tf(ref.to_control())[0, 0]
    z = np.exp(1j * np.linspace(0.1, 3.0, 7))
    np.testing.assert_allclose(g(z), np.polyval(num, z) / np.polyval(den, z), rtol=1e-9)
