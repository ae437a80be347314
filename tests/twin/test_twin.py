"""The digital twin: calibration, physics checks, limits, determinism."""

import math
import warnings
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rdht.control.controller import TorqueController
from rdht.ident.frf import estimate_frf, log_grid, spread
from rdht.model.constants import MEASURED_STIFFNESS_NM_PER_RAD
from rdht.twin import Bench, clamped, free_link, hand, imposed_motion, paper_bench, physics
from rdht.twin.calibrate import identify_twin, table1_errors
from rdht.twin.checks import STIFFNESS_TOLERANCE, delay_budget, static_checks
from rdht.twin.linear import linear_model


@pytest.fixture(scope="module")
def fits():
    return identify_twin(hose_lengths_m=(1.0, 1.5, 1.75, 2.0), noise=True, seed=3)


def test_twin_reproduces_table1_with_one_parameter_set(fits):
    errs = table1_errors(fits)
    for cm, e in errs.items():
        assert abs(e["freq_rel_err"]) < 0.03, (cm, e)
        assert abs(e["zeta_rel_err"]) < 0.15, (cm, e)
        assert abs(e["delay_err_ms"]) < 0.3, (cm, e)


def test_intermediate_length_gives_intermediate_values(fits):
    a, m, b = fits[1.5].plant, fits[1.75].plant, fits[2.0].plant
    assert b.freq_hz < m.freq_hz < a.freq_hz
    assert a.delay_s < m.delay_s < b.delay_s
    assert min(a.zeta, b.zeta) <= m.zeta <= max(a.zeta, b.zeta)


def test_linearity_family_overlaps_below_60_hz():
    grid = log_grid(1, 60, 8)  # bands wide enough that sensor noise averages out at 1 Hz
    for L in (1.0, 1.5, 2.0):
        bench = Bench.with_hose(L, seed=1)
        frfs = []
        for bias in (0.0, 0.5, 1.0):
            for amp in (0.35, 0.5, 0.75):
                log = bench.chirp(bias=bias, amplitude=amp)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    frfs.append(estimate_frf(log["T_d"], log["T_p"], 1000.0, freq_hz=grid))
        n = min(f.freq_hz.size for f in frfs)
        assert all(f.freq_hz.size == n for f in frfs)
        sp = spread(frfs, [(1.0, 60.0)])
        assert sp[0]["max_rel_mag_dev"] < 0.05, (L, sp)


def _peak(frf, lo, hi):
    m = (frf.freq_hz >= lo) & (frf.freq_hz <= hi)
    i = np.argmax(np.abs(frf.response[m]))
    return frf.freq_hz[m][i], np.abs(frf.response[m])[i]


def test_second_resonance_shows_in_load_cell_not_in_pressure():
    bench = Bench.with_hose(1.5, seed=2)
    log = bench.chirp()
    grid = log_grid(40, 99, 300)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        po = estimate_frf(log["T_d"], log["T_o"], 1000.0, freq_hz=grid)
        pp = estimate_frf(log["T_d"], log["T_p"], 1000.0, freq_hz=grid)
    f_o, a_o = _peak(po, 80, 99)
    f_p, a_p = _peak(pp, 80, 99)
    base_o = np.abs(po.response[np.argmin(np.abs(po.freq_hz - 65))])
    print(f"P_o second peak {a_o:.2f} at {f_o:.1f} Hz; P_p largest value in 80-99 Hz {a_p:.2f} at {f_p:.1f} Hz")
    assert 80 < f_o < 99 and a_o > 1.5 * base_o  # a real peak in P_o
    assert a_p < 0.5 * a_o and a_p < 1.0  # hardly visible in P_p


def test_link_mode_damping_ratio_is_the_one_mode_roots_and_inside_its_sourced_range():
    """The link's own mode (J theta'' + c b^2 theta' + k b^2 theta = 0): the closed form of
    OutputParams.link_mode_damping_ratio against the roots of its characteristic polynomial,
    for the paper bench and a stiffer, more damped cell; and the paper bench's value inside the
    0.5-7 % that the structural damping of bolted assemblies gives (params.py states the sources)."""
    base = paper_bench().output
    for o in (base, replace(base, load_cell_stiffness_n_m=9.0e4, load_cell_damping_n_s_m=20.0)):
        b2 = o.lever_m**2
        s = np.roots([o.link_inertia_kg_m2, o.load_cell_damping_n_s_m * b2, o.load_cell_stiffness_n_m * b2])[0]
        # the roots of a quadratic: rounding only
        assert o.link_mode_damping_ratio == pytest.approx(-s.real / abs(s), rel=1e-9)
    assert 0.005 <= base.link_mode_damping_ratio <= 0.07


def test_static_accuracy_and_quasi_static_stiffness():
    c = static_checks(Bench.with_hose(1.5, seed=4))
    print(f"static accuracy of T_p vs load cell: {100 * c.accuracy_fraction_of_max:.2f} % of 20 Nm")
    assert 0.002 < c.accuracy_fraction_of_max < 0.015  # about 1 %: sensor errors + friction after the sensor
    k = c.stiffness_nm_per_rad
    print(f"quasi-static stiffness motor->output {k:.1f} Nm/rad vs {MEASURED_STIFFNESS_NM_PER_RAD:.0f} measured")
    # a check against the bench's measured 230 Nm/rad, within STIFFNESS_TOLERANCE (its reason
    # is in rdht.twin.checks), with the same one parameter set that gives Table I
    assert c.stiffness_tolerance == STIFFNESS_TOLERANCE == 0.05
    assert c.stiffness_ok, c
    assert abs(k / MEASURED_STIFFNESS_NM_PER_RAD - 1.0) <= 0.05
    # the check can fail: a stiffer output side moves it out
    stiff = paper_bench(1.5)
    stiff = replace(stiff, transmission=replace(stiff.transmission, input_side_stiffness_n_m=2e7))
    assert not static_checks(Bench(stiff, seed=4)).stiffness_ok


def _with_segments(params, n: int, n_min: int | None = None):
    """``params`` with exactly ``n`` line segments (``n_min``: the minimum, default unchanged)."""
    t = params.transmission
    t = replace(t, line_segments_per_metre=n / t.hose_length_m, line_segments_min=n_min or t.line_segments_min)
    assert t.line_segments == n
    return replace(params, transmission=t)


# the paper's three hoses and the other lengths the tests run the twin at
@pytest.mark.parametrize("hose_m", [0.1, 0.42, 1.0, 1.23, 1.5, 2.0])
def test_line_modes_converge_from_n_to_2n_segments(hose_m):
    """The distributed line: the clamped bench's four lowest modes (the fluid column's first
    mode, the load cell and link, the rotor on the input side, the line's own first mode) move
    < 1 % when the line's segments double."""
    base = paper_bench(hose_m)
    n = base.transmission.line_segments
    f1, _ = linear_model(base).modes()
    f2, _ = linear_model(_with_segments(base, 2 * n)).modes()
    print(hose_m, n, f1[:4].round(2), f2[:4].round(2))
    np.testing.assert_allclose(f1[:4], f2[:4], rtol=0.01)
    # and the line is really distributed: too few segments miss the line's own mode by more
    f_coarse, _ = linear_model(_with_segments(base, 2, n_min=2)).modes()
    assert abs(f_coarse[3] / f2[3] - 1.0) > 0.01


def test_segment_rule_per_metre_with_a_minimum():
    """Seven segments per metre, at least ten: the benchmark's 1.5 m line keeps its ten (and
    four substeps), the 2 m line has fourteen, the 1 m line ten (its shorter segments need six
    substeps); and a minimum below ten misses the 1 % of the convergence test at 1 m (so the
    minimum is needed)."""
    segments = {L: paper_bench(L).transmission.line_segments for L in (1.0, 1.5, 2.0)}
    assert segments == {1.0: 10, 1.5: 10, 2.0: 14}
    n_sub = {L: int(physics.pack(paper_bench(L), math.inf, 0.0, 0.0)[physics.P.n_sub]) for L in (1.0, 1.5, 2.0)}
    assert n_sub == {1.0: 6, 1.5: 4, 2.0: 4}
    base = paper_bench(1.0)
    f1, _ = linear_model(_with_segments(base, 7, n_min=2)).modes()
    f2, _ = linear_model(_with_segments(base, 14, n_min=2)).modes()
    assert abs(f1[3] / f2[3] - 1.0) > 0.01


def test_linear_model_matches_the_compiled_kernel(fits):
    """The linearised model (modes, delay budget) is the kernel's physics: a noise-free
    clamped chirp gives the same FRF within 1.5 % and 1 degree off resonance (band-averaged FRF
    bins against point values: the resonance itself is compared through the fit), and the
    same Table I fit within 0.5 % / 5 % / 0.1 ms (friction and cogging are nonlinear in the
    kernel, linearised here)."""
    params = paper_bench(1.5)
    log = Bench(params, noise=False).chirp(0.0, 100.0, 10.0, 0.5)
    grid = log_grid(2.0, 60.0, 20)
    frf = estimate_frf(log["T_d"], log["T_p_true"], 1000.0, freq_hz=grid, warn=False)
    model = linear_model(params)
    lin = model.frequency_response(frf.freq_hz)
    off = (frf.freq_hz < 25.0) | (frf.freq_hz > 40.0)
    np.testing.assert_allclose(np.abs(frf.response[off]), np.abs(lin[off]), rtol=0.015)
    assert np.max(np.abs(np.degrees(np.angle(frf.response[off] / lin[off])))) < 1.0
    f = np.arange(1.0, 80.0, 0.1)
    from rdht.ident.fit import fit_sopdt
    from rdht.ident.frf import FrequencyResponse

    lin_fit = fit_sopdt(
        FrequencyResponse(f, model.frequency_response(f), np.ones_like(f), np.ones(f.size, int)),
        (1.0, 80.0),
        model="continuous",
    ).plant
    sim = fits[1.5].plant
    assert lin_fit.freq_hz == pytest.approx(sim.freq_hz, rel=0.005)
    assert lin_fit.zeta == pytest.approx(sim.zeta, rel=0.05)
    assert lin_fit.delay_s == pytest.approx(sim.delay_s, abs=0.1e-3)


def test_delay_budget_splits_table1_delay():
    for hose_m in (1.0, 1.5, 2.0):
        b = delay_budget(hose_m)
        print({k: round(v * 1e3, 3) for k, v in b.__dict__.items() if k.endswith("_s")})
        parts = b.line_s + b.drive_s + b.loss_s + b.hold_s + b.explicit_s
        assert b.identified_s == pytest.approx(parts, abs=1e-12)  # additive by construction
        assert b.physical_s == pytest.approx(b.line_s + b.drive_s + b.loss_s, abs=1e-12)
        assert abs(b.identified_s - b.paper_s) < 0.3e-3  # Table I's tolerance
        # the hold: half a sample, plus what its sinc roll-off (1.1 % at 80 Hz) moves in the fit
        assert b.hold_s == pytest.approx(0.5e-3, abs=0.15e-3)
        # the line's wave propagation and higher modes explain almost none of the delay: its
        # transit time (2-4 ms) sits in the first mode, its own modes are far above 80 Hz
        assert abs(b.line_s) < 0.05e-3 < b.wave_transit_s
        assert 0.15e-3 < b.drive_s < 0.25e-3  # a 0.2 ms current loop
        assert b.loss_s < 0.0  # Kelvin-Voigt losses lead
        # the fit reads the explicit (pure) delay back to within its non-additivity
        assert abs(b.residual_s) < 0.15e-3
    assert math.isnan(delay_budget(1.2).paper_s)


def test_backdrive_torque_open_and_closed_loop(fits):
    bench = Bench.with_hose(1.5, seed=5)
    ctl = TorqueController.design(
        identify_twin(hose_lengths_m=(1.5,), model="sampled")[1.5].plant, 25.0, math.sqrt(0.5)
    )
    n = 12000
    cond = imposed_motion(20.0, 0.25)
    lo = bench.run(cond, commands=np.zeros(n))
    lc = bench.run(cond, controller=ctl, setpoint=np.zeros(n))
    s = slice(4000, None)
    assert np.degrees(np.max(np.abs(lo["theta_o"][s]))) == pytest.approx(20.0, abs=0.5)
    open_bound = np.max(np.abs(lo["T_o"][s]))
    closed_bound = np.max(np.abs(lc["T_o"][s]))
    print(f"backdrive torque bound: open {open_bound:.2f} Nm, closed {closed_bound:.2f} Nm")
    assert 0.4 < open_bound < 0.9
    assert closed_bound < open_bound / 2.0


def test_command_saturates_and_pressures_stay_non_negative():
    bench = Bench.with_hose(1.5, noise=False)
    cmd = np.concatenate([np.linspace(0, 30, 1000), np.full(500, 30.0), np.full(500, -30.0)])
    log = bench.run(clamped(bench.params), commands=cmd)
    assert np.max(np.abs(log["T_m"])) <= 19.6 + 1e-9
    assert np.min(log["p_A"]) >= 0.0 and np.min(log["p_B"]) >= 0.0
    assert np.min(log["p_B"]) == 0.0  # one side unloads at high torque: the floor is reached
    assert np.max(log["T_p_true"]) == pytest.approx(19.6, rel=0.02)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-100, 100), min_size=1, max_size=40), st.sampled_from(["clamped", "free", "hand"]))
def test_any_bounded_command_sequence_stays_finite(cmds, cond):
    bench = Bench.with_hose(1.5, seed=0)
    condition = {"clamped": clamped(bench.params), "free": free_link(), "hand": hand(1)}[cond]
    u = np.repeat(np.asarray(cmds), 25)
    log = bench.run(condition, commands=u, settle_s=0.0)
    for name in ("T_p", "T_o", "p_A", "p_B", "theta_m", "T_m"):
        assert np.all(np.isfinite(log[name])), name
    assert np.min(log["p_A"]) >= 0 and np.min(log["p_B"]) >= 0


def test_seeded_noise_is_reproducible_and_noise_free_mode_exists():
    a = Bench.with_hose(1.5, seed=7).chirp(duration_s=1.0)
    b = Bench.with_hose(1.5, seed=7).chirp(duration_s=1.0)
    c = Bench.with_hose(1.5, seed=8).chirp(duration_s=1.0)
    clean = Bench.with_hose(1.5, noise=False).chirp(duration_s=1.0)
    assert np.array_equal(a["T_p"], b["T_p"]) and not np.array_equal(a["T_p"], c["T_p"])
    resid = a["T_p"] - clean["T_p"]
    assert 0.01 < np.std(resid) < 0.1
    assert np.allclose(clean["T_p"], clean["T_p_true"], atol=1e-3)  # quantization only


def test_closed_loop_on_twin_equals_runtime_controller_stepped_by_hand():
    """The simulator and the runtime object share one kernel: same commands sample by sample."""
    params = paper_bench(1.5)
    plant = identify_twin(hose_lengths_m=(1.5,), model="sampled")[1.5].plant
    ctl = TorqueController.design(plant, 25.0, math.sqrt(0.5))
    sp = np.where(np.arange(300) > 20, 1.0, 0.0)
    bench = Bench(params, noise=False)
    sim = bench.run(clamped(params), controller=ctl, setpoint=sp, settle_s=0.0)
    cond = clamped(params)
    p = physics.pack(params, cond.mass_kg, cond.damping_n_s_m, cond.stiffness_n_m)
    x, ring = physics.initial_state(p)
    log = np.zeros((1, physics.N_CHANNELS))
    cmds = []
    for k in range(sp.size):
        physics.sense(p, x, 0.0, 0.0, np.zeros(3), log[0])
        u = ctl.step(sp[k], log[0, physics.C_TP])
        cmds.append(u)
        ring[k % ring.size] = u
        physics.advance(p, x, ring, 0.0, 0.0)
    np.testing.assert_allclose(cmds, sim["T_d"], rtol=0, atol=1e-12)


def test_any_hose_length_and_validation():
    assert Bench.with_hose(0.42).chirp(duration_s=0.5)["T_p"].size == 500
    with pytest.raises(ValueError, match="hose_length_m"):
        paper_bench(-1.0)
    with pytest.raises(ValueError, match="either commands"):
        Bench().run(clamped())
    from rdht.twin.params import OutputParams, TransmissionParams

    with pytest.raises(ValueError, match="handle_mass_kg must be a finite number > 0"):
        OutputParams(handle_mass_kg=0.0)
    with pytest.raises(ValueError, match="line_segments_per_metre must be a finite number > 0"):
        TransmissionParams(line_segments_per_metre=0.0)
    for bad in (1, 2.5, True):
        with pytest.raises(ValueError, match="line_segments_min must be an integer >= 2"):
            TransmissionParams(line_segments_min=bad)
    with pytest.raises(ValueError, match="output_friction_per_nm must be a finite number >= 0"):
        TransmissionParams(output_friction_per_nm=-0.1)
    # short hoses get the substeps their stiffer segments need (stability), long ones more segments
    p_short = physics.pack(paper_bench(0.1), math.inf, 0.0, 0.0)
    p_main = physics.pack(paper_bench(1.5), math.inf, 0.0, 0.0)
    assert p_short[physics.P.n_sub] > p_main[physics.P.n_sub] == paper_bench(1.5).substeps
    assert np.all(np.isfinite(Bench.with_hose(0.1, noise=False).chirp(duration_s=0.5)["T_p"]))


def test_pressures_are_pascal_inside_and_bar_in_the_csv(tmp_path):
    log = Bench.with_hose(1.5, noise=False).chirp(duration_s=0.3)
    p0 = paper_bench(1.5).transmission.preload_pa
    assert np.median(log["p_A"]) == pytest.approx(p0, rel=0.05)  # Pa: 6e5
    path = tmp_path / "log.csv"
    log.to_csv(path)
    header = path.read_text().splitlines()[0]
    assert [c.strip() for c in header.split(",")] == ["t", "T_d", "T_p", "T_o", "p_A", "p_B", "theta_m"]
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_allclose(data[:, 4], log["p_A"] * 1e-5, rtol=1e-6)  # bar in the file


def test_seed_accepts_a_seed_sequence_for_per_experiment_streams():
    root = np.random.SeedSequence(11)
    a = Bench.with_hose(1.5, seed=np.random.SeedSequence(11)).chirp(duration_s=0.3)
    b = Bench.with_hose(1.5, seed=root).chirp(duration_s=0.3)
    child = Bench.with_hose(1.5, seed=root.spawn(1)[0]).chirp(duration_s=0.3)
    assert np.array_equal(a["T_p"], b["T_p"]) and not np.array_equal(a["T_p"], child["T_p"])
    with pytest.raises(ValueError, match="seed must be an integer >= 0 or a numpy.random.SeedSequence"):
        Bench(seed="x")
    with pytest.raises(ValueError, match="seed must be"):
        Bench(seed=-1)


def test_state_layout_is_declared_once_and_read_back_by_name():
    params = paper_bench(1.5)
    p = physics.pack(params, math.inf, 0.0, 0.0)
    assert p.size == physics.N_PARAMS == len(physics.PARAM_FIELDS)
    assert p[physics.P.aer] == pytest.approx(params.transmission.torque_per_pa_m3)
    assert list(physics.P) == list(range(physics.N_PARAMS))
    x, ring = physics.initial_state(p)
    n = params.transmission.line_segments
    # per side: n flows, n + 1 node volumes and n + 1 hose-wall states
    assert x.size == physics.state_size(n) == physics.N_SCALAR_STATE + 2 * (3 * n + 2)
    ring[:] = 2.0
    for _ in range(800):  # 0.8 s at 2 Nm: settled, so the node rates are ~0
        physics.advance(p, x, ring, 0.0, 0.0)
    s = physics.state_by_name(p, x)
    assert s["tick"] == 800 * p[physics.P.n_sub]
    assert s["q_A"].size == n and s["V_A"].size == n + 1
    # the sensed distal pressures are the last nodes' pressures
    out = np.zeros(physics.N_CHANNELS)
    physics.sense(p, x, 0.0, 0.0, np.zeros(3), out)
    assert out[physics.C.T_p_true] == pytest.approx(p[physics.P.aer] * (s["p_A"][-1] - s["p_B"][-1]), rel=0.02)
    assert s["p_A"][-1] > p[physics.P.p0] > s["p_B"][-1]  # 2 Nm pushes side A up, B down


@pytest.fixture(scope="module")
def design_ctl():
    plant = identify_twin(hose_lengths_m=(1.5,), model="sampled")[1.5].plant
    return TorqueController.design(plant, 25.0, math.sqrt(0.5))


def test_hand_interaction_over_the_papers_band(design_ctl):
    """Fig. 7: the user holds the handle; the load cell sits between the link and the hand (as
    on the bench), so the hand is seen through the load cell's compliance. Compared with the
    clamped closed loop over the paper's 1-100 Hz: within 10 % up to 15 Hz (the band of the
    previous check); around the resonance (20-50 Hz) the ratio stays within 0.6-1.4, i.e. at
    least half the old rigid hand-on-link model's deviation (notch 0.2 at 32 Hz where the
    clamped loop gives 0.54, peak 0.73 at 41 Hz: ratios 0.37 and 2.1). The paper's "almost
    unaffected" gives no number; what remains is reported. |P_o| < 1 at low frequency for the
    compliant postures and close to 1 for the stiff one (paper sec. V)."""
    from rdht.twin.checks import hand_interaction

    bench = Bench.with_hose(1.5, seed=7)
    res = hand_interaction(bench, design_ctl, {**{k: hand(k) for k in (1, 2, 3)}, "free": free_link()}, duration_s=10.0)
    for r in res.values():
        print(
            f"{r.condition}: |T_p/T_sp| 20-50 Hz peak {r.peak_p:.2f} at {r.peak_p_hz:.1f} Hz, notch "
            f"{r.notch_p:.2f} at {r.notch_p_hz:.1f} Hz; ratio to clamped {r.ratio_min:.2f}..{r.ratio_max:.2f}; "
            f"max deviation 1-100 Hz {r.max_rel_dev_p:.2f}; |P_o| 1-5 Hz {r.low_freq_o:.2f}"
        )
    for k in (1, 2, 3):
        r = res[k]
        f = r.frf_p.freq_hz
        ratio = np.abs(r.frf_p.response) / np.abs(r.clamped_p.response)
        assert np.max(np.abs(ratio[f <= 15.0] - 1.0)) < 0.10, k
        assert r.ratio_min > 0.6 and r.ratio_max < 1.4, k
        assert r.peak_p < 1.0  # no resonance peak comes back
    assert res[1].low_freq_o < 0.95 and res[2].low_freq_o < 0.95 < res[3].low_freq_o <= 1.05
    # the check can fail: a free link (nothing holding the handle) detunes the loop
    assert res["free"].ratio_min < 0.6 or res["free"].ratio_max > 1.4


def test_backdrive_frequency_and_load_dependent_friction(design_ctl):
    """Fig. 8: the error bound grows with the frequency (the link's inertia after the sensor)
    and with the setpoint (the output side's friction grows with the transmitted torque);
    without that load dependence the 0/2/4 Nm bounds coincide (the check can fail)."""
    from rdht.twin.checks import backdrive

    bench = Bench.with_hose(1.5, seed=5)
    b = {(t, f): backdrive(bench, design_ctl, t, f) for t, f in ((0.0, 0.25), (0.0, 1.0), (2.0, 0.25), (4.0, 0.25))}
    for (t, f), r in b.items():
        print(
            f"T_sp {t:g} Nm, {f:g} Hz: open {r.open_bound_nm:.3f}, closed {r.closed_bound_nm:.3f} Nm, "
            f"ratio {r.ratio:.2f}"
        )
    r0 = b[(0.0, 0.25)]
    assert 0.15 < r0.closed_bound_nm < 0.25 and 2.5 < r0.ratio < 3.5  # paper: +/-0.2 Nm, ~3x
    # at 1 Hz the link's inertia J (2 pi f)^2 A comes on top of the output friction
    j = paper_bench(1.5).output.link_inertia_kg_m2
    inertia = j * (2 * math.pi * 1.0) ** 2 * math.radians(20.0)
    assert b[(0.0, 1.0)].closed_bound_nm > r0.closed_bound_nm + 0.5 * inertia
    assert b[(0.0, 0.25)].closed_bound_nm < b[(2.0, 0.25)].closed_bound_nm < b[(4.0, 0.25)].closed_bound_nm
    assert b[(4.0, 0.25)].closed_bound_nm - r0.closed_bound_nm > 0.04  # mu_o * 4 Nm = 0.08 Nm of Coulomb
    flat = paper_bench(1.5)
    flat = replace(flat, transmission=replace(flat.transmission, output_friction_per_nm=0.0))
    fb = Bench(flat, seed=5)
    e0, e4 = backdrive(fb, design_ctl, 0.0, 0.25), backdrive(fb, design_ctl, 4.0, 0.25)
    assert abs(e4.closed_bound_nm - e0.closed_bound_nm) < 0.03


def test_vibration_index_closed_form_and_the_target_sweep(design_ctl):
    from rdht.twin.bench import BenchLog
    from rdht.twin.checks import hold_vibration, vibration_index

    t = np.arange(4000) * 1e-3
    y = 0.3 + 0.01 * np.sin(2 * np.pi * 100.0 * t) + 0.02 * np.sin(2 * np.pi * 5.0 * t)
    v = vibration_index(BenchLog(t, {"T_o": y}), band_hz=(40.0, 250.0), skip_s=0.0)
    assert v.rms == pytest.approx(0.01 / math.sqrt(2), rel=1e-3)  # the 100 Hz line only
    assert v.peak_hz == pytest.approx(100.0) and v.peak_amplitude == pytest.approx(0.01, rel=1e-2)
    with pytest.raises(ValueError, match="band_hz must be"):
        vibration_index(BenchLog(t, {"T_o": y}), band_hz=(50.0, 10.0))
    with pytest.raises(ValueError, match="at least 64 samples"):
        vibration_index(BenchLog(t[:50], {"T_o": y[:50]}))
    plant = identify_twin(hose_lengths_m=(1.5,), model="sampled")[1.5].plant
    bench = Bench.with_hose(1.5, seed=1)
    vib = {wt: hold_vibration(bench, TorqueController.design(plant, wt, math.sqrt(0.5))) for wt in (20.0, 25.0, 30.0)}
    for wt, v in vib.items():
        print(
            f"w_t {wt:g} Hz: load-cell vibration {1e3 * v.rms:.2f} mNm RMS in 40-250 Hz, "
            f"line {1e3 * v.peak_amplitude:.2f} mNm at {v.peak_hz:.0f} Hz"
        )
    # the twin's vibration grows with w_t (derivative gain on sensor noise, exciting the link on
    # the load cell near 95 Hz) but has no onset between 25 and 30 Hz: see the report
    assert vib[20.0].rms < vib[25.0].rms < vib[30.0].rms
    assert 80.0 < vib[30.0].peak_hz < 110.0
