"""The human arm on the twin, the port chirp against the model's port impedance, and the
twin's check of the coupled-stability verdict."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from rdht import PlantModel, TorqueController
from rdht._validate import InputError
from rdht.control import interaction as I
from rdht.twin import Bench, hand
from rdht.twin.hri import check_arms, dahl_describing_function, hri_chirp, output_side
from rdht.twin.human import DOCUMENTED, ArmImpedance, arm
from rdht.twin.params import paper_bench

PLANT = PlantModel(32.02, 0.0831, 0.00325)


@pytest.fixture(scope="module")
def params():
    return paper_bench(1.5)


@pytest.fixture(scope="module")
def smith():
    return TorqueController.design(PLANT, target_freq_hz=25.0, target_zeta=0.7071, dt=1e-3, torque_limit=19.6)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((-1.0, 0.1, 0.05), "stiffness_nm_per_rad must be a finite number >= 0"),
        ((10.0, float("nan"), 0.05), "damping_nms_per_rad must be a finite number >= 0"),
        ((10.0, 0.1, float("inf")), "inertia_kgm2 must be a finite number >= 0"),
        ((500.0, 0.1, 0.05), "stiffness_nm_per_rad = 500 is outside the documented human range 0.4-130"),
        ((10.0, 0.001, 0.05), "damping_nms_per_rad = 0.001 is outside the documented human range"),
        ((10.0, 0.1, 0.5), "inertia_kgm2 = 0.5 is outside the documented human range"),
    ],
)
def test_arm_refuses_values_outside_the_documented_ranges(args, match):
    with pytest.raises(InputError, match=match):
        arm(*args)


def test_documented_ranges_hold_the_issue_elbow():
    assert DOCUMENTED["stiffness_nm_per_rad"][0] <= 0.4 and DOCUMENTED["stiffness_nm_per_rad"][1] >= 130.0
    assert DOCUMENTED["inertia_kgm2"][0] <= 0.04 and DOCUMENTED["inertia_kgm2"][1] >= 0.1


def test_arm_on_the_bench_is_the_hand_at_the_lever(params, smith):
    # the arm about the joint is the hand at the handle with J / b^2, B / b^2, K / b^2: the same run
    a = arm(60.0, 0.3, 0.05)
    b2 = params.output.lever_m**2
    same = ArmImpedance("same", 0.05 / b2, 0.3 / b2, 60.0 / b2)
    sp = np.zeros(300)
    sp[20:40] = 1.0
    r1 = Bench(params, seed=1).run(a, controller=smith, setpoint=sp)
    r2 = Bench(params, seed=1).run(hand(same), controller=smith, setpoint=sp)
    assert np.array_equal(r1["theta_o"], r2["theta_o"])
    assert np.array_equal(r1["T_o"], r2["T_o"])
    assert np.max(np.abs(r1["theta_o"])) > 1e-3  # the arm moved


def test_port_chirp_measures_the_models_port(params, smith):
    # the same curve both ways on the twin: the model's fundamental impedance against the chirp's
    # H1 estimate over the coherent 2-150 Hz. The model's friction is its viscous part: above
    # ~5 Hz the chirp's 0.3 rad/s move the link less than the Dahl break-away (pre-sliding). The
    # median relative difference is bounded at 15 %: the model lumps the distributed line into
    # one motor-side inertia and one lossy transmission, and the chirp's estimate is noisy
    # (measured: 8 %)
    log = hri_chirp(Bench(params, seed=0), smith, duration_s=10.0)
    frf = I.port_frf(log["theta_o_enc"], log["T_o"], 1000.0)
    assert I.grade_port_frf(frf)[0] == "good"
    m = (frf.freq_hz >= 2.0) & (frf.freq_hz <= 150.0) & (frf.coherence >= 0.9)
    assert np.count_nonzero(m) > 200
    zm = I.JointModel(PLANT, output_side(params)).port(smith).impedance(frf.freq_hz[m])
    zt = frf.response[m]
    rel = np.abs(zm - zt) / np.maximum(np.abs(zm), np.abs(zt))
    assert np.median(rel) < 0.15
    # the port's resonance (the peak of |Z|) within 10 % in frequency
    f = frf.freq_hz[m]
    assert_allclose(f[np.argmax(np.abs(zm))], f[np.argmax(np.abs(zt))], rtol=0.10)
    # both say the port is not passive between 8 and 25 Hz, with the same least real part within
    # 20 % (measured: 1.5 %; the bound leaves room for the chirp's noise, which the minimum of a
    # noisy estimate picks up)
    band = (f > 8.0) & (f < 25.0)
    assert zm[band].real.min() < 0 and zt[band].real.min() < 0
    assert_allclose(zt[band].real.min(), zm[band].real.min(), rtol=0.2)


def test_twin_agrees_with_the_predicted_verdict(params, smith):
    # a small real check in the suite (the full 24-point grid of both structures is in
    # benchmarks/bench_hri.py and rdht reproduce): away from the onset the verdicts agree, and
    # the onset stiffness at B = 0.1 and 0.2 Nm s/rad lies within 10 % on the twin
    check = check_arms(Bench(params, seed=0, noise=False), smith, PLANT, [40.0, 80.0, 130.0], [0.1, 0.2], 0.04)
    far = [p for p in check.points if not check.near_onset(p)]
    assert len(far) >= 4
    assert all(p.predicted_stable == p.twin_stable for p in far)
    assert {p.predicted_stable for p in far} == {True, False}  # the check crosses the boundary
    for on in check.onsets:
        assert math.isfinite(on.twin_nm_per_rad)
        assert on.relative_difference <= 0.10


def test_output_side_describing_function(params):
    # at an infinite angle amplitude the Dahl friction is Coulomb's: a damper 4 F_c / (pi V) in
    # motion, on the link and on the motor side, and no spring; the viscous parts (the identified
    # motor side, the link's damping) do not move
    viscous = output_side(params)
    moving = output_side(params, 1.0)
    t, o, m = params.transmission, params.output, params.motor
    f_c = t.output_coulomb_friction_nm + o.bearing_coulomb_friction_nm
    f_m = m.coulomb_friction_nm + t.input_coulomb_friction_nm
    assert moving.damping_nms_per_rad == viscous.damping_nms_per_rad
    assert moving.motor_damping_nms_per_rad == viscous.motor_damping_nms_per_rad
    assert viscous.friction_damping_nms_per_rad == 0.0 and viscous.motor_friction_damping_nms_per_rad == 0.0
    assert_allclose(moving.friction_damping_nms_per_rad, 4 * f_c / math.pi, rtol=1e-12)
    assert_allclose(moving.motor_friction_damping_nms_per_rad, 4 * f_m / math.pi, rtol=1e-12)
    assert moving.friction_stiffness_nm_per_rad == 0.0 and moving.motor_friction_stiffness_nm_per_rad == 0.0
    with pytest.raises(InputError, match="velocity_amplitude_rad_s must be > 0"):
        output_side(params, 0.0)
    with pytest.raises(InputError, match="angle_amplitude_rad must be > 0"):
        output_side(params, 1.0, -0.1)


@pytest.mark.parametrize("ratio", [0.3, 1.0, 3.1, 30.0])
def test_dahl_describing_function_is_the_twins_friction_fundamental(ratio):
    # an independent route: the twin's own Dahl update (physics._dahl, exact per step) driven
    # through sinusoidal cycles in 10000 steps each until its memory of the start is gone (a
    # travel of 40 theta_c: e^-40), the last cycle's fundamental by the FFT; the closed-form
    # cycle integrated by Simpson agrees to 1e-4 of Coulomb's 4 F_c / pi
    from rdht.twin import physics

    f_c, th_c = 0.27, 0.05
    amp = ratio * th_c
    n, cycles = 10000, max(2, math.ceil(40.0 / (4.0 * ratio)) + 1)
    phase = 2 * np.pi * np.arange(n * cycles + 1) / n
    theta = amp * np.sin(phase)
    f = np.empty_like(theta)
    f[0] = 0.0
    for i in range(1, theta.size):
        f[i] = physics._dahl(f[i - 1], theta[i] - theta[i - 1], f_c, th_c)
    last = f[-n - 1 : -1]
    c = np.fft.rfft(last)[1] * 2 / n  # a cos + b sin -> c = a - j b
    in_phase, quadrature = -c.imag, c.real
    k, q = dahl_describing_function(f_c, th_c, amp)
    scale = 4 * f_c / math.pi
    assert_allclose(k * amp, in_phase, atol=1e-4 * scale)
    assert_allclose(q, quadrature, atol=1e-4 * scale)
    # and its limits: elastic (F_c / theta_c, no loss) for small motions, Coulomb's for large
    k_small, q_small = dahl_describing_function(f_c, th_c, 1e-4 * th_c)
    assert_allclose(k_small, f_c / th_c, rtol=1e-3)
    assert q_small < 1e-3 * scale
    k_big, q_big = dahl_describing_function(f_c, th_c, 1e4 * th_c)
    assert_allclose(q_big, scale, rtol=1e-3)
    # what is left in phase is the turning points' transition, of phase width sqrt(2 theta_c / A):
    # (4 F_c / pi) sqrt(pi theta_c / (2 A)) to leading order (1 % at A = 1e4 theta_c)
    assert_allclose(k_big * 1e4 * th_c, scale * math.sqrt(math.pi / 2e4), rtol=1e-2)
