"""The hose wall as a standard linear solid (``hose_wall_relaxation_s`` > 0, the paper bench's):
the integration stays stable at the substeps ``physics.pack`` chooses, converges with more
substeps, and the linearised model is the kernel's physics."""

import math
from dataclasses import replace

import numpy as np
import pytest

from rdht.ident.excitation import chirp
from rdht.ident.frf import estimate_frf, log_grid
from rdht.twin import Bench, clamped, paper_bench, physics
from rdht.twin.calibrate import identify_twin
from rdht.twin.linear import linear_model
from rdht.twin.live import LiveTwin

# the paper bench's wall: loss time = relaxation time (the high-frequency stiffness twice the
# static one); the same bench without the wall's loss, for what the wall changes
ELASTIC = {"hose_wall_loss_s": 0.0, "hose_wall_relaxation_s": 0.0}


def _walled(hose_m, **changes):
    base = paper_bench(hose_m)
    return replace(base, transmission=replace(base.transmission, **changes))


def _spectral_radius(params, monkeypatch=None, n_sub=None) -> float:
    """Largest |eigenvalue| of the kernel's one-sample map at rest (finite differences of
    ``physics.advance``), the structural eigenvalues at exactly 1 (angles, friction states at
    rest) left out; ``n_sub`` forces the substeps per sample."""
    if n_sub is not None:
        monkeypatch.setattr(physics, "_wall_substeps", lambda n, *args: max(n, n_sub))
    p = physics.pack(params, math.inf, 0.0, 0.0)
    x0, ring = physics.initial_state(p)
    f0 = x0.copy()
    physics.advance(p, f0, ring.copy(), 0.0, 0.0)
    # a small perturbation on each state's scale (angles in rad, line volumes in m^3, wall
    # states in Pa, added to the 6 bar preload): the map is linear about rest, so the size
    # only keeps the perturbation above rounding and far from the pressure floor
    n = int(p[physics.P.n_seg])
    scale = np.full(x0.size, 1e-13)
    scale[: physics.N_SCALAR_STATE] = 1e-9
    for start in physics.line_offsets(n)[1::2]:
        scale[start + n + 1 : start + 2 * (n + 1)] = 1e-3
    jac = np.zeros((x0.size, x0.size))
    for i in range(x0.size):
        if i == physics.X.tick:
            continue
        eps = scale[i]
        x = x0.copy()
        x[i] += eps
        physics.advance(p, x, ring.copy(), 0.0, 0.0)
        jac[:, i] = (x - f0) / eps
    ev = np.linalg.eigvals(jac)
    return float(np.max(np.abs(ev[np.abs(ev - 1.0) > 1e-6])))


@pytest.mark.parametrize("hose_m", [1.0, 1.5, 2.0])
def test_wall_keeps_the_lines_substeps_and_a_stable_map(hose_m):
    """A wall twice as stiff at high frequencies as at rest keeps the substeps the line needs
    without it (four at 1.5 and 2 m, six for the 1 m line's shorter segments: its state per pair
    of nodes does not see the line's top mode) and every eigenvalue of the one-sample map inside
    the unit circle."""
    params = _walled(hose_m)
    n_sub = physics.pack(params, math.inf, 0.0, 0.0)[physics.P.n_sub]
    assert n_sub == physics.pack(_walled(hose_m, **ELASTIC), math.inf, 0.0, 0.0)[physics.P.n_sub]
    assert n_sub == (6 if hose_m == 1.0 else 4)
    assert _spectral_radius(params) < 1.0


def test_a_stiffer_wall_gets_the_substeps_it_needs(monkeypatch):
    """Three times as stiff at high frequencies: the map at four substeps is unstable (so the
    check can fail), and at the substeps pack chooses it is stable."""
    params = _walled(2.0, hose_wall_loss_s=2e-3, hose_wall_relaxation_s=1e-3)
    assert physics.pack(params, math.inf, 0.0, 0.0)[physics.P.n_sub] > 4
    assert _spectral_radius(params) < 1.0
    assert _spectral_radius(params, monkeypatch, n_sub=4) > 1.0


def test_wall_is_converged_at_the_substeps_pack_chooses():
    """The Table I fit of a noise-free clamped chirp at the chosen substeps and at four times
    as many agree within the default twin's convergence bounds (tests/twin/test_integration.py:
    0.3 % / 1.5 % / 0.03 ms)."""
    base = _walled(1.5)
    fine = replace(base, substeps=16)
    a = identify_twin(base, hose_lengths_m=(1.5,), duration_s=10.0)[1.5].plant
    b = identify_twin(fine, hose_lengths_m=(1.5,), duration_s=10.0)[1.5].plant
    assert a.freq_hz == pytest.approx(b.freq_hz, rel=0.003)
    assert a.zeta == pytest.approx(b.zeta, rel=0.015)
    assert a.delay_s == pytest.approx(b.delay_s, abs=0.03e-3)


@pytest.mark.parametrize(
    "wall",
    [
        # the default wall is tests/twin/test_twin.py's case; here the two other kinds of loss:
        # a stiffer standard linear solid (more substeps) and a Kelvin-Voigt wall with loss,
        # whose explicit update needs 31 substeps (README), each with its Table I friction factor
        {"hose_wall_loss_s": 2e-3, "hose_wall_relaxation_s": 1e-3},
        {"hose_wall_loss_s": 0.7e-3, "hose_wall_relaxation_s": 0.0, "hose_friction_factor": 13.87},
    ],
    ids=["stiffer-sls", "kelvin-voigt"],
)
def test_linear_model_matches_the_kernel_with_the_wall(wall):
    """A noise-free clamped chirp's FRF of T_p against the linearised model within 1.5 % and 1
    degree off the resonance (the default twin's bounds, tests/twin/test_twin.py); and the
    wall damps the link's mode
    near 96 Hz (the second resonance) more than without it, as its loss factor says."""
    params = _walled(1.5, **wall)
    log = Bench(params, noise=False).chirp(0.0, 100.0, 10.0, 0.5)
    grid = log_grid(2.0, 60.0, 20)
    frf = estimate_frf(log["T_d"], log["T_p_true"], 1000.0, freq_hz=grid, warn=False)
    lin = linear_model(params).frequency_response(frf.freq_hz)
    off = (frf.freq_hz < 25.0) | (frf.freq_hz > 40.0)
    np.testing.assert_allclose(np.abs(frf.response[off]), np.abs(lin[off]), rtol=0.015)
    assert np.max(np.abs(np.degrees(np.angle(frf.response[off] / lin[off])))) < 1.0
    _, z_w = linear_model(params).modes()
    _, z_0 = linear_model(_walled(1.5, **ELASTIC)).modes()
    assert z_w[1] > z_0[1] + 0.005


def test_wall_loss_factor_is_that_of_its_complex_stiffness():
    """The loss factor the params report is Im/Re of the standard linear solid's stiffness
    1 + r j w tau / (1 + j w tau) (to rounding), peaks at r / (2 sqrt(1 + r)) at
    1 / (2 pi tau sqrt(1 + r)) (the closed forms params.py quotes), and a Kelvin-Voigt wall's
    is w beta."""
    t = paper_bench().transmission
    beta, tau = t.hose_wall_loss_s, t.hose_wall_relaxation_s
    f = np.geomspace(1.0, 1000.0, 200)
    x = 2 * math.pi * f * tau
    k = 1.0 + (beta / tau) * 1j * x / (1.0 + 1j * x)
    np.testing.assert_allclose([t.hose_wall_loss_factor(fi) for fi in f], k.imag / k.real, rtol=1e-12)
    r = beta / tau
    f_peak = 1.0 / (2 * math.pi * tau * math.sqrt(1.0 + r))
    assert t.hose_wall_loss_factor(f_peak) == pytest.approx(r / (2 * math.sqrt(1.0 + r)), rel=1e-12)
    assert t.hose_wall_loss_factor(f_peak) > max(t.hose_wall_loss_factor(f_peak * s) for s in (0.9, 1.1))
    kv = replace(t, hose_wall_relaxation_s=0.0)
    assert kv.hose_wall_loss_factor(96.0) == pytest.approx(2 * math.pi * 96.0 * beta, rel=1e-12)


@pytest.mark.parametrize("walled", [True, False])
def test_each_wall_runs_its_own_compiled_pass_and_ticks_equal_the_run(walled):
    """The compiled loop and the per-tick step (LiveTwin, through ``physics.advance``) take the
    line pass of the wall ``physics.pack`` describes, each compiled on its own: tick by tick
    equals the bench's run to the last bit (same physics, same seeded sensor errors and noise
    stream), and the wall states move under the standard linear solid (the paper bench's) and stay
    exactly 0 under a Kelvin-Voigt wall (here the one without loss), which has none."""
    params = _walled(1.5) if walled else _walled(1.5, **ELASTIC)
    u = chirp(0.0, 100.0, 0.6, 2.0).value  # from 0 Nm, where both settle
    ref = Bench(params, seed=4).run(clamped(params), commands=u)
    twin = LiveTwin(params, seed=4)
    y = np.array([twin.tick(c) for c in u])
    np.testing.assert_array_equal(y[:, 0], ref["T_p"])
    np.testing.assert_array_equal(y[:, 1], ref["T_o"])
    state = physics.state_by_name(twin._p, twin._x)
    walls = np.concatenate([state["s_A"], state["s_B"]])
    # the wall pressure under a 2 Nm chirp is of order beta / C times the node's volume rate:
    # far above 1 Pa; the Kelvin-Voigt pass never writes the states
    assert (np.max(np.abs(walls)) > 1.0) if walled else np.all(walls == 0.0)
