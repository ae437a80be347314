"""rdht_ctl_set_coefficients of the C export: the Python retune and the adaptive install, bit
for bit in double; refusals change nothing."""

import math

import numpy as np
import pytest

from rdht.control import adaptive as A
from rdht.control import kernel
from rdht.control.controller import TorqueController
from rdht.export import c as cexport
from rdht.model.plant import PlantModel

PLANT = PlantModel.from_table1(150)


def _stream(n, seed):
    # setpoints and measurements that saturate the command now and then (+/- 19.6 Nm), so the
    # anti-windup paths are exercised after the switch as well
    rng = np.random.default_rng(seed)
    return [(float(a), float(b)) for a, b in rng.standard_normal((n, 2)) * np.array([8.0, 3.0])]


def _run(ctl, stream):
    return [ctl.step(r, y) for r, y in stream]


def _c_state(c):
    st = c.named_state
    ring = st.pop("ring")
    return st, ring


def _py_state(s):
    st = kernel.read_state(s)
    ring = st.pop("ring")
    return st, ring


@pytest.fixture(scope="module")
def designed_c():
    """The designed controller's C, compiled once for the module and never stepped: each test
    takes a copy (the same library, the state and coefficients of a fresh instance)."""
    return cexport.CompiledController(TorqueController.design(PLANT, 25.0, 0.7071), "double")


def test_set_coefficients_in_c_is_the_python_retune_bit_for_bit(designed_c):
    py = TorqueController.design(PLANT, 25.0, 0.7071)
    c = designed_c.copy()
    a, b = _stream(300, 0), _stream(600, 1)
    assert _run(py, a) == _run(c, a)
    py.retune(17.5, 0.7071)
    assert c.set_coefficients(TorqueController.design(PLANT, 17.5, 0.7071).coefficients) == 0
    st_py, ring_py = _py_state(py.state)
    st_c, ring_c = _c_state(c)
    assert st_py == st_c and np.array_equal(ring_py, ring_c)
    assert c.coefficients == py.coefficients
    assert _run(py, b) == _run(c, b)


def test_set_coefficients_in_c_is_the_adaptive_install_bit_for_bit():
    # a new model (frequency, damping, gain) and a longer delay (3 -> 5 whole samples): the
    # delay line was sized for it, so the taps read commands already stored
    py = A.AdaptiveController(TorqueController.design(PLANT, 25.0, 0.7071), max_delay_s=0.012)
    c = cexport.CompiledController(py, "double")
    a, b = _stream(300, 2), _stream(600, 3)
    assert _run(py, a) == _run(c, a)
    new = PlantModel(28.4, 0.062, 5.3e-3, 1.07)
    coeffs, _ = py.design_coefficients(new, 25.0)
    py.install(new, 25.0)
    assert c.set_coefficients(coeffs) == 0
    assert _run(py, b) == _run(c, b)
    st_py, ring_py = _py_state(py.state)
    st_c, ring_c = _c_state(c)
    assert st_py == st_c and np.array_equal(ring_py, ring_c)


@pytest.mark.parametrize("change", [{"nb": 99}, {"d": 40}, {"d": -1}, {"c0": math.nan}, {"phi01": math.inf}], ids=str)
def test_a_refused_set_changes_nothing_in_c(change, designed_c):
    py = TorqueController.design(PLANT, 25.0, 0.7071)
    c = designed_c.copy()
    _run(c, _stream(50, 4))
    before = _c_state(c)
    assert c.set_coefficients(dict(py.coefficients, **change)) == 1
    after = _c_state(c)
    assert before[0] == after[0] and np.array_equal(before[1], after[1])
    assert c.coefficients == py.coefficients
    # and the instance still runs the designed coefficients
    py2 = TorqueController.design(PLANT, 25.0, 0.7071)
    _run(py2, _stream(50, 4))
    s = _stream(100, 5)
    assert _run(c, s) == _run(py2, s)


def test_the_header_declares_the_coefficient_structure_and_the_setter():
    h = cexport.generate_for(TorqueController.design(PLANT, 25.0, 0.7071), "float")["rdht_ctl.h"]
    assert "} rdht_coeffs_t;" in h
    assert "int rdht_ctl_set_coefficients(rdht_ctl_t *c, const rdht_coeffs_t *k);" in h
    for name in ("c0", "phi00", "gb1", "f2a2", "d", "nb"):
        assert f" {name};" in h


def test_the_float_build_installs_too():
    py = TorqueController.design(PLANT, 25.0, 0.7071)
    c = cexport.CompiledController(py, "float")
    _run(c, _stream(50, 6))
    assert c.set_coefficients(TorqueController.design(PLANT, 17.5, 0.7071).coefficients) == 0
    py2 = TorqueController.design(PLANT, 25.0, 0.7071)
    _run(py2, _stream(50, 6))
    py2.retune(17.5, 0.7071)
    s = _stream(200, 7)
    # float32 arithmetic against double: within 1e-4 of the 19.6 Nm limit (float's ~1e-7
    # relative rounding grown through the loop's states, as the existing float export test)
    np.testing.assert_allclose(_run(c, s), _run(py2, s), atol=19.6e-4)


# --- Structured Text: bUpdate with stCoefficients ---------------------------------------------


def _st(ctl):
    from st_interpreter import InterpretedController

    from rdht.export import st as stexport
    from rdht.export.c import meta_of

    text = stexport.generate(ctl.coefficients, meta_of(ctl))[stexport.ST_FILE]
    return InterpretedController(text, ctl.torque_limit, fp_exceptions=True)


def test_bupdate_in_structured_text_is_the_python_retune_bit_for_bit():
    py = TorqueController.design(PLANT, 25.0, 0.7071)
    st = _st(py)
    a, b = _stream(150, 8), _stream(250, 9)
    assert _run(py, a) == _run(st, a)
    py.retune(17.5, 0.7071)
    st.set_coefficients(TorqueController.design(PLANT, 17.5, 0.7071).coefficients)
    # the block installs before this cycle's sample: the cycle after Python's retune
    assert _run(py, b) == _run(st, b)
    assert st.update_result == 0


def test_bupdate_in_structured_text_is_the_adaptive_install_bit_for_bit():
    py = A.AdaptiveController(TorqueController.design(PLANT, 25.0, 0.7071), max_delay_s=0.012)
    st = _st(py)
    a, b = _stream(150, 10), _stream(250, 11)
    assert _run(py, a) == _run(st, a)
    new = PlantModel(28.4, 0.062, 5.3e-3, 1.07)
    coeffs, _ = py.design_coefficients(new, 25.0)
    py.install(new, 25.0)
    st.set_coefficients(coeffs)
    assert _run(py, b) == _run(st, b)
    st_state = st.named_state
    py_state = kernel.read_state(py.state)
    assert list(py_state.pop("ring")) == st_state.pop("ring")
    assert st_state == py_state


def test_a_refused_bupdate_changes_nothing_in_structured_text():
    py = TorqueController.design(PLANT, 25.0, 0.7071)
    st = _st(py)
    a, b = _stream(100, 12), _stream(100, 13)
    assert _run(py, a) == _run(st, a)
    st.set_coefficients(dict(py.coefficients, nb=99))
    assert _run(py, b) == _run(st, b)
    assert st.update_result == 1


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("TYPE T : STRUCT a : BOOL; END_STRUCT END_TYPE FUNCTION_BLOCK F END_FUNCTION_BLOCK", "LREAL or DINT"),
        (
            "TYPE T : STRUCT a : LREAL; END_STRUCT END_TYPE FUNCTION_BLOCK F VAR s : T; END_VAR END_FUNCTION_BLOCK",
            "a structure is a VAR_INPUT",
        ),
        (
            "TYPE T : STRUCT a : LREAL; END_STRUCT END_TYPE FUNCTION_BLOCK F VAR_INPUT s : T; END_VAR "
            "VAR x : LREAL; END_VAR x := s.b; END_FUNCTION_BLOCK",
            "has no field b",
        ),
        (
            "TYPE T : STRUCT a : LREAL; END_STRUCT END_TYPE FUNCTION_BLOCK F VAR_INPUT s : T; END_VAR "
            "s := 1.0; END_FUNCTION_BLOCK",
            "cannot be assigned",
        ),
    ],
)
def test_the_interpreter_keeps_structures_in_the_subset(text, match):
    from st_interpreter import STError, STFunctionBlock

    with pytest.raises(STError, match=match):
        STFunctionBlock(text)


def test_a_structure_input_must_have_every_field():
    from st_interpreter import STError, STFunctionBlock

    fb = STFunctionBlock(
        "TYPE T : STRUCT a : LREAL; n : DINT; END_STRUCT END_TYPE FUNCTION_BLOCK F VAR_INPUT s : T; END_VAR "
        "VAR_OUTPUT y : LREAL; END_VAR y := s.a * 2.0; END_FUNCTION_BLOCK"
    )
    assert fb(s={"a": 1.5, "n": 3}) == {"Y": 3.0}
    with pytest.raises(STError, match="exactly the fields"):
        fb(s={"a": 1.5})
    with pytest.raises(STError, match="must be an integer"):
        fb(s={"a": 1.5, "n": 2.5})
