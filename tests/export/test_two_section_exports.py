"""C and ST exports with a general (non-identity) second section of F: bit-identical to the
Python kernel, faults included."""

import math

import numpy as np
from two_section_filter import PLANT
from two_section_filter import general as _general

from rdht.control import equations as eq
from rdht.control.controller import TorqueController


def _drive(ctl, n, seed, corrupt=None):
    """Closed loop on the exactly sampled plant, with NaN/inf/huge inputs, reset, prime and
    (``corrupt``: a callable (ctl, name)) NaN written into the F2 states."""
    rng = np.random.default_rng(seed)
    dp = PLANT.discretize(1e-3)
    d = dp.delay_samples
    hist = [0.0] * (n + d + 2)
    xa = xb = 0.0
    bad = [math.nan, math.inf, -math.inf, 1e300, 2e9]
    badk = {int(k): bad[i % len(bad)] for i, k in enumerate(rng.choice(n, n // 60, replace=False))}
    events = {n // 5: ("reset",), n // 3: ("prime", 2.5), n // 2: ("prime", math.nan)}
    if corrupt is not None:
        events[(2 * n) // 3] = ("corrupt", "f2z1")
        events[(5 * n) // 6] = ("corrupt", "f2z2")
    u_out, f_out = np.empty(n), np.empty(n, dtype=int)
    for k in range(n):
        ev = events.get(k)
        if ev and ev[0] == "reset":
            ctl.reset()
        elif ev and ev[0] == "prime":
            ctl.prime(ev[1])
        elif ev:
            corrupt(ctl, ev[1])
        r = 4.0 if (k // 150) % 2 else -2.0
        if k % 97 == 0:
            r = 60.0  # saturation
        y = badk.get(k, xa)
        u = ctl.step(r, y)
        u_out[k], f_out[k] = u, ctl.fault
        hist[k + d + 1] = u
        ua, ub = hist[k], hist[k + 1]
        (p00, p01), (p10, p11) = dp.phi
        xa, xb = (
            p00 * xa + p01 * xb + dp.gamma_a[0] * ua + dp.gamma_b[0] * ub,
            p10 * xa + p11 * xb + dp.gamma_a[1] * ua + dp.gamma_b[1] * ub,
        )
    return u_out, f_out


def test_c_double_is_bit_identical_with_two_general_sections(tmp_path):
    from rdht.export import c as cexport

    cexport.find_compiler()  # no compiler: fail, never skip
    ref = _general(safe_output=0.3)
    cc = cexport.CompiledController(ref, "double", build_dir=tmp_path)

    def corrupt(ctl, name):
        if isinstance(ctl, TorqueController):
            ctl.state[eq.INDEX[name]] = math.nan
        else:
            setattr(ctl._c, name, math.nan)

    u_py, f_py = _drive(ref, 3000, 5, corrupt)
    u_c, f_c = _drive(cc, 3000, 5, corrupt)
    assert np.array_equal(u_c, u_py) and np.array_equal(f_c, f_py)
    assert np.any(f_py & eq.FAULT_STATE) and np.any(f_py & eq.FAULT_MEASUREMENT)
    for key, v in ref.named_state.items():
        assert np.array_equal(np.asarray(cc.named_state[key], float), np.asarray(v, float)), key


def test_st_is_bit_identical_with_two_general_sections():
    from st_interpreter import InterpretedController

    from rdht.export import st as stexport

    ref = _general(safe_output=0.3)
    ic = InterpretedController(stexport.generate_for(ref)[stexport.ST_FILE], ref.torque_limit, fp_exceptions=False)

    def corrupt(ctl, name):
        if isinstance(ctl, TorqueController):
            ctl.state[eq.INDEX[name]] = math.nan
        else:
            ctl.poke(name, math.nan)

    u_py, f_py = _drive(ref, 900, 6, corrupt)
    u_st, f_st = _drive(ic, 900, 6, corrupt)
    assert np.array_equal(u_st, u_py) and np.array_equal(f_st, f_py)
    assert np.any(f_py & eq.FAULT_STATE)
    st_state = ic.named_state
    for key in ("f2z1", "f2z2", "fz1", "fz2", "u"):
        assert float(st_state[key]) == float(ref.named_state[key]), key


def test_st_declares_the_second_section_with_its_values():
    from rdht.export import st as stexport

    ref = _general()
    text = stexport.generate_for(ref)[stexport.ST_FILE]
    for name in ("f2b0", "f2b1", "f2b2", "f2a1", "f2a2", "s_f2z1", "s_f2z2"):
        assert name in text.lower() or name.upper() in text, name
