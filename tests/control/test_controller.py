import functools
import math
import warnings

import numpy as np
import pytest
from conftest import ZETA_T
from hypothesis import given
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from rdht.control import analysis, kernel
from rdht.control.controller import TorqueController
from rdht.control.tuning import DiscretePid, tune, tune_discrete
from rdht.model.plant import PlantModel


@pytest.fixture
def ctl(plant150):
    return TorqueController.design(plant150, target_freq_hz=25.0, target_zeta=ZETA_T)


def _run_python(ctl, plant, r):
    """Closed loop stepped through the Python-facing ``step`` (the runtime path)."""
    dp = plant.discretize(ctl.dt)
    d = dp.delay_samples
    u_hist = np.zeros(len(r) + d + 2)
    x = np.zeros(2)
    y = np.empty(len(r))
    for k, rk in enumerate(r):
        y[k] = dp.c @ x
        u = ctl.step(rk, y[k])
        u_hist[k + d + 1] = u
        x = dp.phi @ x + dp.gamma_a * u_hist[k] + dp.gamma_b * u_hist[k + 1]
    return y


def test_runtime_step_and_compiled_simulation_agree(ctl, plant150):
    r = np.where(np.arange(300) > 10, 1.0, 0.0)
    y_py = _run_python(ctl, plant150, r)
    ctl.reset()
    y_sim = analysis.simulate_loop(ctl, plant150, r).output
    assert_allclose(y_py, y_sim, rtol=0, atol=1e-14)


def test_reset_clears_state(ctl):
    first = [ctl.step(1.0, 0.0) for _ in range(5)]
    ctl.reset()
    again = [ctl.step(1.0, 0.0) for _ in range(5)]
    assert first == again


def test_no_predictor_is_the_plain_pid(plant150):
    pid = tune_discrete(plant150, 25.0, ZETA_T, 1e-3)
    c = TorqueController(pid, smith=False)
    rng = np.random.default_rng(1)
    e = rng.normal(size=50)
    u = [c.step(ek, 0.0) for ek in e]
    # reference: direct recursion of C(z) = num/den
    num, den = pid.tf()
    from scipy.signal import lfilter

    assert_allclose(u, lfilter(num, den, e), rtol=1e-10, atol=1e-12)


def test_fractional_delay_beats_rounding():
    """What rounding 3.75 samples to 4 costs: RMS deviation from G_t roughly 10x larger."""
    plant150 = PlantModel(32.02, 0.0831, 3.75e-3)  # a pure delay of 3.75 samples at 1 kHz
    n = 200
    t = np.arange(n) * 1e-3
    ref = PlantModel(freq_hz=25.0, zeta=ZETA_T, delay_s=plant150.delay_s).step_response(t)
    rms = {}
    with pytest.warns(UserWarning, match="rounded from 3.75 to 4 samples"):
        TorqueController.design(plant150, 25.0, ZETA_T, delay_handling="round")
    for mode in ("exact", "round"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            c = TorqueController.design(plant150, 25.0, ZETA_T, delay_handling=mode)
        y = analysis.simulate_loop(c, plant150, np.ones(n)).output
        rms[mode] = float(np.sqrt(np.mean((y - ref) ** 2)))
    assert rms["exact"] < 0.001
    assert rms["round"] > 5 * rms["exact"]


def test_saturation_and_antiwindup_recovery(plant150):
    """1 s beyond the limit, then a step down: recovery with a small overshoot, unlike a
    clamp-only PID whose integrator winds up."""
    c = TorqueController.design(plant150, 25.0, ZETA_T)
    n1, n2 = 1000, 400
    r = np.concatenate([np.full(n1, 30.0), np.full(n2, 5.0)])
    res = analysis.simulate_loop(c, plant150, r)
    assert np.max(np.abs(res.command)) <= 19.6
    assert_allclose(res.command[200:n1], 19.6)
    tail = res.output[n1:]
    step = 19.6 - 5.0
    undershoot = (5.0 - tail.min()) / step
    assert undershoot < 0.10
    assert abs(tail[-1] - 5.0) < 0.02

    # same loop with a clamp-only integrator (plain PID that keeps integrating) for contrast
    pid = c.pid
    i = f = 0.0
    dp = plant150.discretize(1e-3)
    d = dp.delay_samples
    hist = np.zeros(n1 + n2 + d + 2)
    x, y0, yd = np.zeros(2), np.zeros(2), np.zeros(2)
    m = c.config.predictor()
    ys = []
    for k, rk in enumerate(r):
        y = dp.c @ x
        e = rk - (y - m.c @ yd + m.c @ y0)
        u = min(19.6, max(-19.6, pid.c0 * e + i + f))
        i += pid.r_i * e
        f = pid.a * f + pid.r_f * e
        hist[k + d + 1] = u
        x = dp.phi @ x + dp.gamma_a * hist[k] + dp.gamma_b * hist[k + 1]
        y0 = m.phi @ y0 + m.gamma * u
        yd = m.phi @ yd + m.gamma_a * hist[k] + m.gamma_b * hist[k + 1]
        ys.append(y)
    naive_err = np.mean(np.abs(np.array(ys[n1:]) - 5.0))
    assert naive_err > 10 * np.mean(np.abs(tail - 5.0))


def test_non_finite_inputs_give_safe_output_and_recover(ctl, plant150):
    for _ in range(50):
        ctl.step(2.0, 1.5)
    u = ctl.step(2.0, math.nan)
    assert u == 0.0 and ctl.fault == kernel.FAULT_MEASUREMENT
    u = ctl.step(math.inf, 1.0)
    assert u == 0.0 and ctl.fault == kernel.FAULT_SETPOINT
    assert ctl.step(math.nan, -math.inf) == 0.0 and ctl.fault == 3
    assert ctl.fault_samples == 3
    u = ctl.step(2.0, 1.0)
    assert ctl.fault == 0
    assert abs(u) < 0.6  # restarts from the safe output, not from the frozen integrator


def test_recovery_after_fault_converges(plant150):
    c = TorqueController.design(plant150, 25.0, ZETA_T)
    n = 1200  # the cancelled plant mode rings at the open-loop damping: give it time
    r = np.full(n, 2.0)
    noise = np.zeros(n)
    noise[200:260] = np.nan
    res = analysis.simulate_loop(c, plant150, r, measurement_noise=noise)
    assert np.all(res.command[200:260] == 0.0)
    assert abs(res.output[-1] - 2.0) < 1e-3


@given(
    st.lists(
        st.tuples(st.floats(allow_nan=True, allow_infinity=True), st.floats(allow_nan=True, allow_infinity=True)),
        min_size=1,
        max_size=80,
    )
)
def test_any_float_sequence_gives_finite_bounded_commands(seq):
    c = TorqueController.design(PlantModel.from_table1(150), 25.0, ZETA_T, torque_limit=19.6)
    for r, y in seq:
        u = c.step(r, y)
        assert math.isfinite(u) and abs(u) <= 19.6
    assert np.all(np.isfinite(c.state))


def test_bumpless_retune(plant150):
    c = TorqueController.design(plant150, 25.0, ZETA_T)
    n = 400
    outs = []
    y_meas = 0.0
    dp = plant150.discretize(1e-3)
    d = dp.delay_samples
    hist = np.zeros(n + d + 2)
    x = np.zeros(2)
    for k in range(n):
        if k == 150:
            c.retune(10.0, 1.0)
        y_meas = dp.c @ x
        u = c.step(1.0 + 0.5 * math.sin(2 * math.pi * 3 * k * 1e-3), y_meas)
        outs.append(u)
        hist[k + d + 1] = u
        x = dp.phi @ x + dp.gamma_a * hist[k] + dp.gamma_b * hist[k + 1]
    du = np.abs(np.diff(outs))
    typical = np.median(du[100:150])
    assert du[149] < 5 * typical + 1e-3  # the sample across the switch
    assert c.target == (10.0, 1.0)
    # a hard switch (new gains, untouched state) does bump, so the test can fail
    c2 = TorqueController.design(plant150, 25.0, ZETA_T)
    for _ in range(150):
        u_before = c2.step(1.0, 0.2)
    from rdht.control import kernel as K

    pid = tune_discrete(plant150, 10.0, 1.0, 1e-3)
    K.write_gains(c2.state, pid.c0, pid.r_i, pid.r_f, pid.a)
    assert abs(c2.step(1.0, 0.2) - u_before) > 5 * typical


def test_constructible_from_explicit_gains(plant150):
    g = tune(plant150, 25.0, ZETA_T)
    c = TorqueController(g.to_parallel(), model=plant150, discretization="tustin")
    assert c.pid.method == "tustin"
    c = TorqueController(DiscretePid(c0=0.5, r_i=0.1, r_f=-0.2, a=0.8, dt_s=1e-3), smith=False)
    assert c.step(1.0, 0.0) == pytest.approx(0.5)
    assert c.components == {"proportional": 0.5, "integral": 0.0, "filtered": 0.0}


def test_controller_validation(plant150):
    pid = tune_discrete(plant150, 25.0, ZETA_T, 1e-3)
    with pytest.raises(ValueError, match="torque_limit"):
        TorqueController(pid, model=plant150, torque_limit=-1)
    with pytest.raises(ValueError, match="smith=True needs a plant model"):
        TorqueController(pid)
    with pytest.raises(ValueError, match="safe_output"):
        TorqueController(pid, model=plant150, safe_output=25.0)
    with pytest.raises(ValueError, match="dt"):
        TorqueController(pid, model=plant150, dt=2e-3)
    with pytest.raises(ValueError, match="delay_handling"):
        TorqueController(pid, model=plant150, delay_handling="pade")
    with pytest.raises(TypeError):
        TorqueController({"kp": 1})


def test_prime_starts_in_steady_state(plant150):
    c = TorqueController.design(plant150, 25.0, ZETA_T)
    c.prime(3.0)
    outs = [c.step(3.0, 3.0) for _ in range(50)]
    np.testing.assert_allclose(outs, 3.0, atol=1e-9)


# --- the torque command on every entry point ----------------------------------------------

from hypothesis import settings  # noqa: E402
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, rule  # noqa: E402

from rdht.control import equations  # noqa: E402

PAPER_PLANT = PlantModel(32.02, 0.0831, 3.75e-3)
any_float = st.floats(allow_nan=True, allow_infinity=True)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_prime_non_finite_primes_at_safe_output_with_fault(bad):
    c = TorqueController.design(PAPER_PLANT, 25.0, 0.7071, dt=1e-3, smith=True, torque_limit=19.6, safe_output=0.5)
    c.prime(bad)
    assert c.fault == kernel.FAULT_STATE and c.fault_samples == 1
    assert c.last_output == 0.5
    outs = [c.step(1.0, 0.5) for _ in range(3)]
    assert all(math.isfinite(u) for u in outs) and c.fault == 0


def test_prime_beyond_limit_is_saturated():
    c = TorqueController.design(PAPER_PLANT, 25.0, 0.7071, dt=1e-3, torque_limit=19.6)
    c.prime(1e300)
    assert c.last_output == 19.6 and c.named_state["i"] == 19.6 and c.fault == 0
    c.prime(-1e300)
    assert c.last_output == -19.6


@pytest.mark.parametrize("c0", [0.1, 1e-6, -0.1])
def test_explicit_gains_stay_finite_through_long_saturation(c0):
    """Was NaN from sample 512 with c0=0.1, r_i=0.5 (Hanus conditioning is unstable for a
    controller with a zero outside the unit circle; such gains get back-calculation)."""
    c = TorqueController(DiscretePid(c0=c0, r_i=0.5, r_f=0.0, a=0.0, dt_s=1e-3), model=PAPER_PLANT)
    outs = np.array([c.step(100.0, 0.0) for _ in range(600)])
    assert np.all(np.isfinite(outs)) and np.max(np.abs(outs)) <= c.torque_limit
    assert c.fault == 0 and np.all(np.isfinite(c.state))
    assert outs[-1] == c.torque_limit  # saturated towards the setpoint, as it should


def test_antiwindup_choice_follows_controller_zeros(plant150):
    pid = tune_discrete(plant150, 25.0, ZETA_T, 1e-3)
    assert kernel.antiwindup_gains(pid.c0, pid.r_i, pid.r_f, pid.a) == (pid.r_i / pid.c0, pid.r_f / pid.c0)
    assert kernel.antiwindup_gains(0.1, 0.5, 0.0, 0.0) == (1.0, 0.0)  # zero at z = -4
    assert kernel.antiwindup_gains(0.0, 0.5, 0.1, 0.5) == (1.0, 0.0)  # strictly proper


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(target_zeta=1e-9), r"target_zeta must lie in \[0.1, 10\]"),
        (dict(target_zeta=1e300), r"target_zeta must lie in \[0.1, 10\]"),
        (dict(target_freq_hz=600.0), "below the Nyquist frequency 500 Hz"),
        (dict(target_freq_hz=-1.0), "target_freq_hz must be a finite number > 0"),
        (dict(dt=1e-15), r"dt must lie in \[1e-06, 1\] s"),
        (dict(dt=2.0), r"dt must lie in \[1e-06, 1\] s"),
        (dict(dt=0.02, target_freq_hz=10.0), "plant's natural frequency 32.02 Hz is not below the Nyquist"),
        (dict(plant=PlantModel(32.02, 0.0831, 1e3)), "the delay line holds at most 10000 samples"),
        (dict(torque_limit=1e308), "torque_limit must be <= 1e\\+09 Nm"),
        (dict(smith="False"), "smith must be True or False"),
        (dict(structure="magic"), "structure must be one of"),
    ],
)
def test_design_inputs_are_bounded(kwargs, match):
    args = dict(plant=PAPER_PLANT, target_freq_hz=25.0, target_zeta=0.7071)
    args.update(kwargs)
    with pytest.raises((ValueError, TypeError), match=match):
        TorqueController.design(**args)


def test_gain_bounds_and_flag_types(plant150):
    with pytest.raises(ValueError, match=r"c0 must lie within \+/- 1e\+06"):
        TorqueController(DiscretePid(c0=1e7, r_i=0.1, r_f=0.0, a=0.0, dt_s=1e-3), smith=False)
    with pytest.raises(TypeError, match="smith must be True or False"):
        TorqueController(tune_discrete(plant150, 25.0, ZETA_T, 1e-3), model=plant150, smith=1)
    c = TorqueController.design(plant150, 25.0, ZETA_T)
    with pytest.raises(TypeError, match="setpoint must be a real number, got None"):
        c.step(None, 0.0)
    with pytest.raises(TypeError, match="command must be a real number"):
        c.prime("1")


def test_argument_types_hit_the_one_compiled_signature(plant150):
    c = TorqueController.design(plant150, 25.0, ZETA_T)
    ref = TorqueController.design(plant150, 25.0, ZETA_T)
    n_sig = len(kernel.step.signatures)
    for v in [1, True, np.float32(0.5), np.float16(0.25), np.int64(2), np.bool_(False), 0.75]:
        assert c.step(v, v) == ref.step(float(v), float(v))
    c.step(10**400, 0.0)  # an int beyond the float range is not a finite number
    assert c.fault == kernel.FAULT_SETPOINT
    assert len(kernel.step.signatures) == n_sig  # no compile at run time


def test_state_guard_reinitialises_bumplessly(plant150):
    c = TorqueController.design(plant150, 25.0, ZETA_T, safe_output=1.0)
    for _ in range(100):
        c.step(2.0, 1.9)
    c.state[kernel.S_X0_1] = math.nan  # a corrupted predictor state
    assert c.step(2.0, 1.9) == 1.0
    assert c.fault == kernel.FAULT_STATE and c.fault_samples == 1
    st_ = c.named_state
    assert st_["i"] == 1.0 and np.all(st_["ring"] == 1.0)  # at rest at the safe output
    u = c.step(2.0, 1.9)
    assert c.fault == 0 and abs(u - 1.0) < 0.05  # bumpless restart from the command sent
    c.state[kernel.S_F] = math.inf
    assert c.step(2.0, 1.9) == 1.0 and c.fault == kernel.FAULT_STATE
    assert np.all(np.isfinite(c.state))


def test_named_state_matches_layout(plant150):
    c = TorqueController.design(plant150, 25.0, ZETA_T)
    c.step(1.0, 0.0)
    ns = c.named_state
    assert set(ns) == set(equations.STATES) | {"ring"}
    assert ns["u"] == c.last_output and ns["fault"] == 0
    assert c.coefficients["c0"] == c.pid.c0 and c.coefficients["nb"] == c.coefficients["d"] + 2
    assert len(c.state) == kernel.layout_size(c.coefficients["d"])


def _controllers():
    """One factory per kind of controller the machine drives; each example builds only the one
    it draws (a fresh controller: the rules change its state)."""
    plant = PlantModel.from_table1(150)
    out = [
        functools.partial(TorqueController.design, plant, 25.0, ZETA_T, structure=s)
        for s in TorqueController.structures
    ]
    out.append(functools.partial(TorqueController.design, plant, 25.0, ZETA_T, smith=False))
    out.append(lambda: TorqueController(DiscretePid(c0=0.1, r_i=0.5, r_f=0.0, a=0.0, dt_s=1e-3), model=plant))
    out.append(
        lambda: TorqueController(
            DiscretePid(c0=-3.0, r_i=2.0, r_f=-1.0, a=0.9, dt_s=1e-3), smith=False, torque_limit=5.0, safe_output=-1.0
        )
    )
    out.append(lambda: TorqueController(tune(plant, 25.0, ZETA_T).to_parallel(), model=plant))
    return tuple(out)


_CONTROLLERS = _controllers()


class ControllerMachine(RuleBasedStateMachine):
    """Every public entry point in any order; the command is always finite and within the
    limit, and a non-finite input always raises its fault bit."""

    @initialize(which=st.integers(0, len(_CONTROLLERS) - 1))
    def make(self, which):
        self.c = _CONTROLLERS[which]()
        self.u = 0.0

    @rule(r=any_float, y=any_float)
    def step(self, r, y):
        self.u = self.c.step(r, y)
        assert math.isfinite(self.u) and abs(self.u) <= self.c.torque_limit
        if not math.isfinite(r):
            assert self.c.fault & kernel.FAULT_SETPOINT
        if not math.isfinite(y):
            assert self.c.fault & kernel.FAULT_MEASUREMENT

    @rule(cmd=any_float)
    def prime(self, cmd):
        self.c.prime(cmd)
        assert math.isfinite(self.c.last_output) and abs(self.c.last_output) <= self.c.torque_limit
        if not math.isfinite(cmd):
            assert self.c.fault & kernel.FAULT_STATE

    @rule(f=st.floats(0.5, 60.0), z=st.floats(0.1, 3.0))
    def retune(self, f, z):
        if self.c.model is None:
            return
        try:
            self.c.retune(f, z)
        except ValueError as exc:  # a target the sampled design cannot reach is refused
            assert "cannot be reached" in str(exc) or "must" in str(exc)

    @rule(c0=st.floats(-100, 100), r_i=st.floats(-10, 10), r_f=st.floats(-10, 10), a=st.floats(-0.99, 0.99))
    def set_gains(self, c0, r_i, r_f, a):
        try:
            self.c.set_gains(DiscretePid(c0=c0, r_i=r_i, r_f=r_f, a=a, dt_s=self.c.dt))
        except ValueError as exc:  # a structure whose F(z) is designed from the PID refuses other gains
            assert self.c.config.structure != "smith" and "designs its filter F(z) from the PID" in str(exc)

    @rule()
    def reset(self):
        self.c.reset()
        assert self.c.fault == 0 and self.c.fault_samples == 0

    @invariant()
    def state_finite(self):
        if hasattr(self, "c"):
            assert np.all(np.isfinite(self.c.state))


TestControllerMachine = ControllerMachine.TestCase
TestControllerMachine.settings = settings(max_examples=40, stateful_step_count=40, deadline=None, derandomize=True)


# --- a design-only controller for `rdht tune`; a controller that runs stays warm -------

_FRESH_PROCESS = r"""
from rdht.control import kernel
from rdht.control.controller import TorqueController
from rdht.model.plant import PlantModel

loaded = lambda: (len(kernel.step.signatures), len(kernel._reset.signatures))
p = PlantModel.from_table1(150)
d = TorqueController.design(p, 25.0, 0.7071, design_only=True)
d.reset(); d.prime(1.0); d.save(OUT)
print(loaded())
c = TorqueController.design(p, 25.0, 0.7071)
print(loaded())  # before any step
"""


def test_design_only_loads_no_kernel_and_a_running_controller_loads_it_before_its_first_step(tmp_path):
    # a fresh interpreter: in this one earlier tests have loaded the kernel already
    import os
    import subprocess
    import sys

    code = _FRESH_PROCESS.replace("OUT", repr(str(tmp_path / "ctl.json")))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    assert out.stdout.split("\n")[:2] == ["(0, 0)", "(1, 1)"]


@pytest.mark.parametrize("structure", ["smith", "filtered_smith"])
def test_design_only_is_the_same_controller_without_step(plant150, structure):
    run = TorqueController.design(plant150, 25.0, ZETA_T, structure=structure)
    des = TorqueController.design(plant150, 25.0, ZETA_T, structure=structure, design_only=True)
    assert des.design_only and not run.design_only
    assert des.state.tobytes() == run.state.tobytes() and des.coefficients == run.coefficients
    with pytest.raises(RuntimeError, match=r"built with design_only=True .* copy made with copy"):
        des.step(1.0, 0.0)
    for c in (run, des):  # the pure-Python reset / prime compute what the compiled ones do
        c.prime(3.5)
    assert des.state.tobytes() == run.state.tobytes()
    for c in (run, des):
        c.prime(math.nan)
    assert des.state.tobytes() == run.state.tobytes() and des.fault == kernel.FAULT_STATE
    for c in (run, des):
        c.reset()
    assert des.state.tobytes() == run.state.tobytes()
    assert analysis.is_stable(des, plant150)
    assert analysis.delay_mismatch_margins(des) == analysis.delay_mismatch_margins(run)
    live = des.copy(design_only=False)
    assert not live.design_only and des.copy().design_only
    r = np.sin(np.arange(200) * 0.05)
    assert [live.step(x, 0.3 * x) for x in r] == [run.step(x, 0.3 * x) for x in r]
    with pytest.raises(TypeError, match="design_only must be True or False"):
        TorqueController.design(plant150, 25.0, ZETA_T, design_only="yes")
