"""The interaction port: sampled-port passivity against Colgate and Schenkel's closed form, the
joint model against the designed loop, the region and Z-width, the measured port against the
model on the twin, and the refusals."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from rdht import PlantModel, TorqueController
from rdht._validate import InputError
from rdht.control import analysis
from rdht.control import interaction as I
from rdht.ident.frf import FrequencyResponse

DT = 1e-3
PLANT = PlantModel(32.02, 0.0831, 0.00325)  # Table I's 150 cm plant, sampled convention


def _wall_port(mass_kg, damping, dt=DT):
    """Colgate and Schenkel's device: a mass with physical damping b, a motor force that is the
    held command, the command the virtual wall's output alone (no torque loop)."""
    return I.SampledPort(
        dt,
        z_c=lambda s: mass_kg * s + damping,
        command_path=lambda s: -np.ones_like(s),
        g_y=lambda s: np.zeros_like(s),
        loop=lambda z: (0.0, 1.0),
    )


@pytest.mark.parametrize(
    ("k", "b_wall", "dt"),
    [(1000.0, 0.0, 1e-3), (1000.0, 0.3, 1e-3), (1000.0, -0.3, 1e-3), (200.0, 1.0, 1e-3), (5000.0, 0.5, 2e-4)],
)
def test_colgate_schenkel_bound_is_the_degenerate_case(k, b_wall, dt):
    # the sampled virtual wall K + B (1 - 1/z) / T on a damped mass is passive iff
    # b > K T / 2 + |B| (Colgate & Schenkel, J. Robotic Systems 14(1), 1997), for any mass: the
    # damping the port lacks is b - min(effective damping); < 1 % asked, the alias sums' tail in
    # closed form gives 3e-5 or better
    wall = I.VirtualWall(k, b_wall)
    bound = k * dt / 2 + abs(b_wall)
    for mass in (0.01, 1.0):
        port = _wall_port(mass, 1.0, dt)
        res = I.passivity(port, wall, freq_hz=np.concatenate([[1e-3], I.port_grid_hz(dt, 300)]))
        assert_allclose(1.0 - res.min_real_part, bound, rtol=0.01)
        # and the verdict flips across the bound
        assert I.passivity(_wall_port(mass, 1.02 * bound, dt), wall).passive
        assert not I.passivity(_wall_port(mass, 0.98 * bound, dt), wall).passive


def test_continuous_port_effective_damping_is_re_z():
    # no sampled path: the harmonic transfer function is diagonal, its effective damping Re Z
    port = I.SampledPort(DT, lambda s: 0.3 + 0.01 * s + 2.0 / s, lambda s: 0 * s, lambda s: 0 * s, lambda z: (0.0, 0.0))
    f = np.array([1.0, 10.0, 100.0])
    assert_allclose(port.effective_damping(f), 0.3, rtol=1e-9)


@pytest.fixture(scope="module")
def smith():
    return TorqueController.design(PLANT, target_freq_hz=25.0, target_zeta=0.7071, dt=DT, torque_limit=19.6)


@pytest.fixture(scope="module")
def filtered():
    return TorqueController.design(
        PLANT, target_freq_hz=25.0, target_zeta=0.7071, dt=DT, torque_limit=19.6, structure="filtered_smith"
    )


def test_rigid_output_held_by_a_stiff_arm_gives_the_designed_loop(smith, filtered):
    # a rigid grip on an arm far stiffer than the transmission holds theta_o ~ 0: the coupled
    # loop's poles are the designed loop's (the held plant is the design plant exactly)
    jm = I.JointModel(PLANT, I.OutputSide(769.0, 0.015, 0.02))
    assert_allclose(jm.held_plant.freq_hz, PLANT.freq_hz, rtol=1e-12)
    assert_allclose(jm.held_plant.zeta, PLANT.zeta, rtol=1e-12)
    # the predictor keeps the plant's own poles in the loop (the slowest): exp(-zeta w T)
    slowest = math.exp(-PLANT.zeta * PLANT.omega_rad_s * DT)
    for ctl in (smith, filtered):
        rad = jm.coupled_poles(ctl, (np.array([1e9]), np.array([1e3]), np.array([0.05])))
        # 1e9 Nm/rad against 769: the residual motion shifts the radius by ~1e-7
        assert_allclose(rad[0], slowest, atol=1e-6)
        # analysis' roots of the characteristic polynomial, where that pole is double (plant and
        # predictor model): a root finder resolves a double root to ~sqrt(eps) relative
        assert_allclose(np.max(np.abs(analysis.closed_loop_poles(ctl, PLANT))), slowest, atol=2e-4)


def test_compliant_interface_keeps_the_identified_poles():
    # the identification held the link on the load cell: the motor side is fitted so that this
    # held system has the plant's pole pair exactly
    out = I.OutputSide(769.0, 0.015, 0.02, 4563.0, 0.456, 0.0152)
    jm = I.JointModel(PLANT, out)
    jmm, dm, k = jm.motor_inertia_kgm2, jm.motor_damping_nms_per_rad, 769.0
    # characteristic polynomial of motor and link on the interface to ground
    p = np.polyadd(
        np.polymul([jmm, dm, k], [0.015, 0.02 + 0.456, k + 4563.0]),
        [-(k**2)],
    )
    w = 2 * np.pi * PLANT.freq_hz
    sp = complex(-PLANT.zeta * w, w * math.sqrt(1 - PLANT.zeta**2))
    assert abs(np.polyval(p, sp)) < 1e-9 * abs(np.polyval(np.abs(p), abs(sp)))


def test_expm_batch_matches_scipy():
    from scipy.linalg import expm

    rng = np.random.default_rng(3)
    a = rng.standard_normal((20, 6, 6)) * 4.0
    ref = np.array([expm(x) for x in a])
    assert_allclose(I._expm(a), ref, rtol=1e-10, atol=1e-10 * np.abs(ref).max())


def test_nyquist_on_the_model_fundamental_agrees_with_the_state_space(smith):
    # two independent routes to the coupled verdict: the sampled loop's poles (exact ZOH) and the
    # Nyquist count on the port's fundamental impedance (which neglects aliasing: both agree
    # where the arm's dynamics lie well below Nyquist)
    out = I.OutputSide(769.0, 0.015, 0.02, 4563.0, 0.456, 0.0152)
    jm = I.JointModel(PLANT, out)
    env = I.ArmEnvelope("elbow", (0.4, 300.0), (0.01, 2.0), (0.04, 0.1))
    region = I.stable_region(jm, smith, env, 16, 16)
    st = np.array([p.stable for p in region])
    assert 5 < np.count_nonzero(~st) < st.size - 5  # the map crosses the boundary
    f = np.geomspace(0.1, 499.0, 3000)
    arms = tuple(
        np.array([getattr(p, a) for p in region])
        for a in ("stiffness_nm_per_rad", "damping_nms_per_rad", "inertia_kgm2")
    )
    ny = I.nyquist_stable(f, jm.port(smith).impedance(f), out, arms)
    rad = np.array([p.pole_radius for p in region])
    clear = np.abs(rad - 1.0) > 2e-4  # points on the boundary may go either way
    assert np.array_equal(ny[clear], st[clear])


def test_zwidth_is_the_passivity_boundary():
    # the Z-width of the damped mass is Colgate and Schenkel's: K max = 2 (b - |B|) / T
    port = _wall_port(0.1, 1.0)
    zw = I.zwidth(port, [0.0, 0.2, 1.5], rtol=1e-4)
    assert_allclose(zw[0].max_stiffness_nm_per_rad, 2 * 1.0 / DT, rtol=0.01)
    assert_allclose(zw[1].max_stiffness_nm_per_rad, 2 * 0.8 / DT, rtol=0.01)
    assert zw[2].max_stiffness_nm_per_rad is None  # |B| > b: not passive even without a spring


def test_added_damping_shifts_the_effective_damping(smith):
    port = I.JointModel(PLANT, I.OutputSide(769.0, 0.015, 0.02)).port(smith)
    f = np.array([3.0, 16.0, 60.0])
    assert_allclose(port.with_damping(0.7).effective_damping(f) - port.effective_damping(f), 0.7, atol=1e-6)


def test_report_json_keys(smith):
    jm = I.JointModel(PLANT, I.OutputSide(769.0, 0.015, 0.02, 4563.0, 0.456, 0.0152))
    env = I.ArmEnvelope("elbow", (0.4, 130.0), (0.02, 6.5), (0.04, 0.1))
    d = I.analyze(jm, smith, env, n_grid=4).to_dict()
    for key in ("passive", "min_real_part", "non_passive_band_hz", "stable_region", "zwidth"):
        assert key in d
    assert set(d["stable_region"][0]) == {"stiffness_nm_per_rad", "damping_nms_per_rad", "inertia_kgm2", "stable"}
    assert set(d["zwidth"][0]) == {"damping_nms_per_rad", "max_stiffness_nm_per_rad"}
    assert len(d["stable_region"]) == 4 * 4 * 2
    assert d["passive"] is False and d["min_real_part"] < 0  # the paper's loop is not passive at the output
    assert all(lo <= d["freq_hz_at_min"] <= hi for lo, hi in d["non_passive_band_hz"][:1])


def test_port_frf_coherence_graded_as_a_fit():
    f = np.linspace(1, 150, 200)
    good = FrequencyResponse(f, 1 + 1j * f, np.full(f.size, 0.99), 10)
    poor = FrequencyResponse(f, 1 + 1j * f, np.where(f < 120, 0.5, 0.99), 10)
    assert I.grade_port_frf(good) == ("good", ())
    quality, reasons = I.grade_port_frf(poor)
    assert quality == "poor" and "coherence >= 0.9" in reasons[0]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"stiffness_nm_per_rad": -1.0}, "stiffness_nm_per_rad must be"),
        ({"damping_nms_per_rad": 0.0}, "damping_nms_per_rad must be"),
        ({"link_inertia_kgm2": float("nan")}, "link_inertia_kgm2 must be"),
        ({"interface_stiffness_nm_per_rad": 0.0}, "interface_stiffness_nm_per_rad must be > 0"),
    ],
)
def test_output_side_refusals(kwargs, match):
    base = {"stiffness_nm_per_rad": 769.0, "link_inertia_kgm2": 0.015, "damping_nms_per_rad": 0.02}
    with pytest.raises(InputError, match=match):
        I.OutputSide(**{**base, **kwargs})


def test_joint_model_refuses_a_too_soft_output_side():
    # a link on a 100 Nm/rad interface resonates below 32 Hz: no positive motor-side inertia puts
    # the held system's mode at the plant's
    with pytest.raises(InputError, match="output side is too soft"):
        I.JointModel(PLANT, I.OutputSide(769.0, 0.015, 0.02, 100.0, 0.0, 0.0152))


def test_arm_and_envelope_refusals():
    with pytest.raises(InputError, match="inertia_kgm2 must be"):
        I.Arm(1.0, 1.0, -0.1)
    with pytest.raises(InputError, match="low <= high"):
        I.ArmEnvelope("x", (2.0, 1.0), (0.1, 1.0), (0.04, 0.1))
    with pytest.raises(InputError, match="stiffness_nm_per_rad must be"):
        I.VirtualWall(float("inf"))


def test_the_designs_compared(smith, filtered):
    # the paper's own design (its printed 150 cm gains, kb-form (6) by Tustin, Table I's plant in
    # the predictor) beside the two structures designed by (7) on the sampled plant: none is
    # passive at the output; filtered_smith, whose F(z) falls off above the plant's mode, lacks
    # the least damping, and the paper's gains (the same target, rounded and discretized by
    # Tustin) behave like smith within 20 %
    from rdht.control.tuning import KbPid
    from rdht.model.constants import PAPER_PRINTED_GAINS_150

    paper = TorqueController(KbPid(**PAPER_PRINTED_GAINS_150), model=PLANT, dt=DT, torque_limit=19.6)
    jm = I.JointModel(PLANT, I.OutputSide(769.0, 0.015, 0.02, 4563.0, 0.456, 0.0152))
    r = {
        name: I.passivity(jm.port(c)).min_real_part
        for name, c in (("smith", smith), ("filtered", filtered), ("paper", paper))
    }
    assert all(v < 0 for v in r.values())
    assert r["filtered"] > r["smith"]
    assert_allclose(r["paper"], r["smith"], rtol=0.2)
    # the open loop (command held at 0) is passive: its effective damping is the viscous 0.02
    assert_allclose(I.passivity(jm.port(None)).min_real_part, 0.02, rtol=1e-3)


def test_given_motor_side_solves_the_transmission_for_the_identified_poles():
    # motor side given: the transmission's stiffness and loss (K = k + c s) are what puts the
    # held system's mode at the plant's pole; the friction's in-motion parts are not in that solve
    out = I.OutputSide(
        None, 0.015, 0.02, 4563.0, 0.456, 0.0152, motor_inertia_kgm2=0.0164, motor_damping_nms_per_rad=0.26
    )
    jm = I.JointModel(PLANT, out)
    k, c = jm.identified.transmission_stiffness_nm_per_rad, jm.identified.transmission_damping_nms_per_rad
    assert k > 0 and c > 0
    p = np.polysub(
        np.polymul(np.polyadd([0.0164, 0.26, 0.0], [c, k]), np.polyadd([0.015, 0.02 + 0.456, 4563.0], [c, k])),
        np.polymul([c, k], [c, k]),
    )
    w = 2 * np.pi * PLANT.freq_hz
    sp = complex(-PLANT.zeta * w, w * math.sqrt(1 - PLANT.zeta**2))
    assert abs(np.polyval(p, sp)) < 1e-9 * abs(np.polyval(np.abs(p), abs(sp)))
    moving = I.OutputSide(**{**out.__dict__, "motor_friction_damping_nms_per_rad": 0.05})
    assert I.JointModel(PLANT, moving).identified.transmission_damping_nms_per_rad == c


@pytest.mark.parametrize("lossy", [False, True])
def test_held_transfer_is_the_sampled_held_plant(lossy):
    # two routes to the sampled held plant: the state space's exact ZOH with the fractional delay
    # (held_transfer) and the SOPDT's own sampling (held_plant); both exact, so they agree to
    # rounding, lossless or with the transmission's loss and the friction's spring in motion
    if lossy:
        out = I.OutputSide(
            None,
            0.015,
            0.02,
            4563.0,
            0.456,
            0.0152,
            motor_inertia_kgm2=0.0164,
            motor_damping_nms_per_rad=0.26,
            motor_friction_damping_nms_per_rad=0.05,
            motor_friction_stiffness_nm_per_rad=1.4,
        )
    else:
        out = I.OutputSide(769.0, 0.015, 0.02, 4563.0, 0.456, 0.0152)
    jm = I.JointModel(PLANT, out)
    z = np.exp(1j * 2 * np.pi * np.array([0.5, 10.0, 32.0, 200.0, 499.0]) * DT)
    assert_allclose(jm.held_transfer(z, DT), jm.held_plant.discretize(DT).transfer(z), rtol=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"motor_inertia_kgm2": 0.016}, "go together"),
        ({"motor_inertia_kgm2": 0.016, "motor_damping_nms_per_rad": 0.2}, "not both"),
        ({"stiffness_nm_per_rad": None}, "not neither"),
        ({"friction_stiffness_nm_per_rad": -1.0}, "friction_stiffness_nm_per_rad must be"),
    ],
)
def test_output_side_motor_side_refusals(kwargs, match):
    base = {"stiffness_nm_per_rad": 769.0, "link_inertia_kgm2": 0.015, "damping_nms_per_rad": 0.02}
    with pytest.raises(InputError, match=match):
        I.OutputSide(**{**base, **kwargs})
