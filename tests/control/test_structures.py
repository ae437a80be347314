"""The filtered Smith predictor: design math checked on an independent per-sample simulation
and against the design targets."""

import numpy as np
import pytest
from conftest import ZETA_T, tune_argv
from hypothesis import given
from hypothesis import strategies as st
from numpy.polynomial import polynomial as P
from numpy.testing import assert_allclose

from rdht.control import analysis, structures
from rdht.control.controller import TorqueController
from rdht.control.tuning import DiscretePid, target_model, tune_discrete
from rdht.model.plant import PlantModel

DT = 1e-3
N = 600


def _per_sample(design, filt, true_plant, setpoint, disturbance):
    """The structure's difference equations written out sample by sample (state space, delay
    line, partial-fraction PID, each section of F = F1 F2 a direct-form biquad): independent of
    the polynomial algebra."""
    pid = design.pid
    dm = design.model.discretize(DT)
    dp = true_plant.discretize(DT)
    n = setpoint.size
    x = np.zeros(2)
    x0 = np.zeros(2)
    xd = np.zeros(2)
    i = f = 0.0
    ubuf = np.zeros(n + 50)  # u[k] at ubuf[k + 20]
    pbuf = np.zeros(n + 50)
    sections = structures.ErrorFilter.of(filt).sections
    hist = [([0.0, 0.0], [0.0, 0.0]) for _ in sections]  # (inputs, outputs) of each section
    y_out, u_out = np.zeros(n), np.zeros(n)
    o = 20
    for k in range(n):
        y = dp.c @ x
        y0, yd = dm.c @ x0, dm.c @ xd
        m = y - yd
        fm = m
        for j, (sec, (fin, fout)) in enumerate(zip(sections, hist, strict=True)):
            out = sec.b0 * fm + sec.b1 * fin[0] + sec.b2 * fin[1] - sec.a1 * fout[0] - sec.a2 * fout[1]
            hist[j] = ([fm, fin[0]], [out, fout[0]])
            fm = out
        e = setpoint[k] - (y0 + fm)
        u = pid.c0 * e + i + f
        i += pid.r_i * e
        f = pid.a * f + pid.r_f * e
        ubuf[k + o] = u
        pbuf[k + o] = u + disturbance[k]
        d = dm.delay_samples
        x0 = dm.phi @ x0 + dm.gamma * u
        xd = dm.phi @ xd + dm.gamma_a * ubuf[k + o - d - 1] + dm.gamma_b * ubuf[k + o - d]
        d = dp.delay_samples
        x = dp.phi @ x + dp.gamma_a * pbuf[k + o - d - 1] + dp.gamma_b * pbuf[k + o - d]
        y_out[k], u_out[k] = y, u
    return y_out, u_out


def _settling(y, band=0.02):
    """Time (s) of the last exit from +/- band x peak |y| (2 % of its peak, the settling band)."""
    peak = np.max(np.abs(y))
    out = np.nonzero(np.abs(y) > band * peak)[0]
    return (out[-1] + 1) * DT, peak


@pytest.fixture(scope="module")
def paper150():
    p = PlantModel.from_table1(150)
    return p, structures.design(p, 25.0, ZETA_T, DT)


@pytest.mark.parametrize("mismatch", [None, PlantModel(30.0, 0.1, 4.1e-3)])
def test_polynomials_match_a_per_sample_simulation(paper150, mismatch):
    plant, des = paper150
    true = mismatch or plant
    rng = np.random.default_rng(10)
    r = np.cumsum(rng.standard_normal(N)) * 0.05
    d = np.where(np.arange(N) > 200, 1.0, 0.0)
    y_ref, u_ref = _per_sample(des, des.filter, true, r, d)
    lt = structures.loop_transfer(des.pid, des.filter, plant.discretize(DT), *structures.plant_q(true, DT))
    y = lt.simulate("setpoint", r) + lt.simulate("disturbance", d)
    u = lt.simulate("setpoint_command", r) + lt.simulate("disturbance_command", d)
    # the two computations differ only by rounding, amplified in lfilter's recursion through an
    # unreduced transfer function whose denominator has double roots (the plant pair, F's pair):
    # rounding splits them by ~sqrt(eps), ~1e-6 in the response; a wrong equation is O(1)
    assert_allclose(y, y_ref, atol=1e-5)
    assert_allclose(u, u_ref, atol=1e-5 * max(1.0, float(np.max(np.abs(u_ref)))))


def test_identity_filter_is_the_papers_loop(paper150):
    plant, des = paper150
    ctl = TorqueController.design(plant, 25.0, ZETA_T)
    char = structures.characteristic(
        des.pid, structures.Biquad(), plant.discretize(DT), *structures.plant_q(PlantModel(30.0, 0.1, 5e-3), DT)
    )
    ref = analysis.closed_loop_poles(ctl, PlantModel(30.0, 0.1, 5e-3))
    got = structures.poles_z(char)
    assert_allclose(
        np.sort_complex(got[np.abs(got) > 1e-6]), np.sort_complex(ref[np.abs(ref) > 1e-6]), atol=1e-6
    )  # polynomial roots of degree ~12: 1e-6 is their conditioning
    # and its delay range agrees with the analysis module's own search
    rob = structures.robustness(des.pid, structures.Biquad(), plant)
    dm = analysis.delay_mismatch_margins(ctl, search_s=20e-3, resolution_s=1e-5)
    assert rob.delay_max_s == pytest.approx(plant.delay_s + dm.plus_s, abs=2e-5)


def test_setpoint_response_is_untouched(paper150):
    """y = yd with an exact model: F never acts on a setpoint, so y/r is G_t of (4). Run by the
    kernel (the model error is exactly 0 in the simulation, so the two structures agree to
    rounding); the polynomial loop agrees too, to what its unreduced transfer function
    allows: the plant pair is a double root of its characteristic polynomial and F's pair
    another, which rounding splits by ~1e-8 (a double root's sqrt(eps)), ~1e-6 in the step."""
    plant, des = paper150
    r = np.ones(N)
    ctl_new = TorqueController.design(plant, 25.0, ZETA_T, structure="filtered_smith", torque_limit=1e9)
    ctl_old = TorqueController.design(plant, 25.0, ZETA_T, torque_limit=1e9)
    y_new = analysis.simulate_loop(ctl_new, plant, r).output
    y_old = analysis.simulate_loop(ctl_old, plant, r).output
    assert_allclose(y_new, y_old, atol=1e-12)
    pq = structures.plant_q(plant, DT)
    y_poly = structures.loop_transfer(des.pid, des.filter, plant.discretize(DT), *pq).simulate("setpoint", r)
    assert_allclose(y_poly, y_old, atol=1e-5)
    t = np.arange(N) * DT
    gt = target_model(plant, 25.0, ZETA_T)
    over = analysis.step_metrics(t, y_new).overshoot_percent
    t_fine = np.arange(0, 0.3, 1e-5)
    over_t = analysis.step_metrics(t_fine, gt.step_response(t_fine)).overshoot_percent
    assert abs(over - over_t) <= 1.0  # overshoot within 1 point of G_t's
    assert np.sqrt(np.mean((y_new - gt.step_response(t)) ** 2)) <= 0.003  # the RMS bound of the design target


@pytest.mark.parametrize(
    "hose,target,speedup",
    [
        # the 3x settling target is for the paper's target on the paper's plants
        (150, 25.0, 3.0),
        (200, 25.0, 3.0),
        # the new loop settles at the target's pace, so the gain shrinks with w_t and with a
        # plant that rings less (100 cm: zeta 0.099 at 41 Hz): printed in the assertion message
        (150, 15.0, 2.0),
        (200, 20.0, 2.0),
        (100, 25.0, 2.0),
    ],
)
def test_disturbance_settles_faster_and_well_damped(hose, target, speedup):
    plant = PlantModel.from_table1(hose)
    des = structures.design(plant, target, ZETA_T, DT)
    dm = plant.discretize(DT)
    pq = structures.plant_q(plant, DT)
    d = np.ones(1500)
    lt_new = structures.loop_transfer(des.pid, des.filter, dm, *pq)
    lt_old = structures.loop_transfer(des.pid, structures.Biquad(), dm, *pq)
    ts_new, _ = _settling(lt_new.simulate("disturbance", d))
    ts_old, _ = _settling(lt_old.simulate("disturbance", d))
    assert ts_old >= speedup * ts_new, (ts_old, ts_new)
    # y/d = Nd A^2 S / (A^2 Tchar Fd): the plant's poles (A) leave the disturbance response
    # exactly when the numerator's inner factor is divisible by A^2 ...
    a, _, _ = structures.model_polynomials(dm)
    a2 = P.polymul(a, a)
    for filt, divisible in ((des.filter, True), (structures.Biquad(), False)):
        lt = structures.loop_transfer(des.pid, filt, dm, *pq)
        num, _den = lt.disturbance
        _, rem = P.polydiv(num, a2)
        assert (np.max(np.abs(rem)) < 1e-9 * np.max(np.abs(num))) == divisible
    red, rem = P.polydiv(lt_new.disturbance[1], a2)
    assert np.max(np.abs(rem)) < 1e-9 * np.max(np.abs(lt_new.disturbance[1]))
    # ... and what is left (the target's and F's poles) is at least as damped as the required 0.5:
    # F's pair is exactly 0.5 and double, and the roots of a double pair are found only to
    # ~sqrt(eps) relative (1e-8), a damping off by < 1e-4
    s = np.log(structures.poles_z(red).astype(complex)) / DT
    osc = s[np.abs(s.imag) > 1.0]
    assert np.min(-osc.real / np.abs(osc)) >= 0.5 - 1e-4


def test_delay_and_frequency_robustness(paper150):
    plant, des = paper150
    rob = structures.robustness(des.pid, des.filter, plant)
    # the required +/-0.5 ms of delay error
    assert rob.delay_min_s <= plant.delay_s - 0.5e-3 and rob.delay_max_s >= plant.delay_s + 0.5e-3
    assert rob.stable_freq_minus_10 and rob.stable_freq_plus_10


def test_kept_robustness_is_the_computed_one_and_a_changed_input_is_computed_again(paper150):
    """structures.robustness is memoized on its frozen inputs: the kept result equals the
    computation (every field), any changed input (F, model, search, resolution, target) gives
    its own, and the result cannot be changed by a caller (frozen all the way down)."""
    import dataclasses

    plant, des = paper150
    kept = structures.robustness(des.pid, des.filter, plant, target_freq_hz=25.0)
    assert structures.robustness(des.pid, des.filter, plant, target_freq_hz=25.0) is kept
    computed = structures._robustness.__wrapped__(des.pid, des.filter, plant, None, 1e-6, 25.0)
    assert computed == kept and computed is not kept
    for other in (
        structures.robustness(des.pid, structures.ErrorFilter(), plant, target_freq_hz=25.0),
        structures.robustness(des.pid, des.filter, PlantModel(plant.freq_hz, plant.zeta, 3.0e-3), target_freq_hz=25.0),
        structures.robustness(des.pid, des.filter, plant, search_s=plant.delay_s + 5e-3, target_freq_hz=25.0),
        structures.robustness(des.pid, des.filter, plant, resolution_s=1e-4, target_freq_hz=25.0),
        structures.robustness(des.pid, des.filter, plant),
    ):
        assert other != kept
    with pytest.raises(dataclasses.FrozenInstanceError):
        kept.delay.plus_s = 1.0  # type: ignore[misc]
    assert isinstance(kept.stable_with_freq_error, tuple)


def test_validators_fire():
    p = PlantModel.from_table1(150)
    with pytest.raises(ValueError, match="freq_ratio must be"):
        structures.design_filter(p, tune_discrete(p, 25.0, ZETA_T, DT), freq_ratio=0.0)
    with pytest.raises(ValueError, match="zeta must be"):
        structures.design_filter(p, tune_discrete(p, 25.0, ZETA_T, DT), zeta=-1.0)
    other = tune_discrete(PlantModel(40.0, 0.1, 3e-3), 25.0, ZETA_T, DT)
    with pytest.raises(ValueError, match="does not cancel the model's poles"):
        structures.design_filter(p, other)
    over = PlantModel(30.0, 1.5, 3e-3)
    with pytest.raises(ValueError, match="real sampled poles"):
        structures.design_filter(over, tune_discrete(over, 25.0, ZETA_T, DT))
    with pytest.raises(ValueError, match="no F can make"):  # a PID of zero gain: Q = 0
        structures.design_filter(p, DiscretePid(c0=0.0, r_i=0.0, r_f=0.0, a=0.0, dt_s=DT))
    with pytest.raises(ValueError, match="not stable even with the exact model"):
        structures.robustness(DiscretePid(c0=50.0, r_i=50.0, r_f=0.0, a=0.5, dt_s=DT), structures.Biquad(), p)


@pytest.mark.parametrize("structure", TorqueController.structures)
def test_kernel_runs_the_designed_structure(paper150, structure):
    """The generated kernel (through TorqueController.design) against the polynomial loop."""
    plant, _ = paper150
    ctl = TorqueController.design(plant, 25.0, ZETA_T, structure=structure)
    pid = tune_discrete(plant, 25.0, ZETA_T, DT)
    filt = structures.filter_for(structure, plant, pid)
    assert ctl.config.error_filter == filt
    rng = np.random.default_rng(3)
    r = np.cumsum(rng.standard_normal(N)) * 0.02
    d = np.where(np.arange(N) > 150, 1.0, 0.0)
    true = PlantModel(30.5, 0.09, 3.9e-3)
    got = analysis.simulate_loop(ctl, true, r, input_disturbance=d).output
    lt = structures.loop_transfer(pid, filt, plant.discretize(DT), *structures.plant_q(true, DT))
    ref = lt.simulate("setpoint", r) + lt.simulate("disturbance", d)
    # lfilter through a degree-14 denominator with poles near |z| = 0.98: rounding ~1e-8
    assert_allclose(got, ref, atol=1e-6)


def test_structure_options():
    p = PlantModel.from_table1(150)
    opts = {"freq_ratio": 1.5, "zeta": 0.7}
    a = TorqueController.design(p, 25.0, ZETA_T, structure="filtered_smith", structure_options=opts)
    assert a.config.error_filter == structures.design_filter(p, tune_discrete(p, 25.0, ZETA_T, DT), **opts)
    with pytest.raises(ValueError, match="takes only the options 'freq_ratio' and 'zeta'"):
        TorqueController.design(p, 25.0, ZETA_T, structure="filtered_smith", structure_options={"w": 1.0})
    with pytest.raises(ValueError, match="structure must be one of"):
        structures.filter_for("dob", p, tune_discrete(p, 25.0, ZETA_T, DT))


def test_on_the_twin_the_plant_mode_leaves_the_disturbance_response():
    """The same 1 Nm steps at the drive's command and at the link, on the noise-free twin, both
    structures designed from the twin's own chirp. The twin is not its fitted model, so the
    3x settling target (tested on the model above) is reported by rdht reproduce, not asserted
    here (2.8x at the motor on the distributed-line twin); what the design guarantees is that
    the plant's own mode is gone."""
    from rdht.paper import beyond
    from rdht.twin import Bench, paper_bench

    idn = beyond.identify_twin(Bench(paper_bench(1.5), seed=3), chirp_s=10.0)
    dist = beyond.disturbance_comparison(Bench(paper_bench(1.5), seed=4, noise=False), idn.fit.plant)
    for where in ("motor", "link"):
        old, new = dist[("smith", where)], dist[("filtered_smith", where)]
        assert new["plant_mode_residual_nm"] <= old["plant_mode_residual_nm"] / 3.0, where
        assert new["settling_s"] < old["settling_s"], where
    # the paper's structure rings at the plant's own damping
    assert dist[("smith", "motor")]["ringing_zeta"] < 0.15


@given(
    f=st.floats(15.0, 60.0),
    zeta=st.floats(0.03, 0.3),
    delay_ms=st.floats(0.5, 8.0),
    ratio=st.floats(0.4, 0.95),
    zt=st.floats(0.5, 1.0),
)
def test_interpolation_holds_for_any_plant(f, zeta, delay_ms, ratio, zt):
    """For any lightly damped plant and reachable target: F(p) Q(p) = 1 at the sampled plant
    pole, F(1) = 1, and the disturbance response's numerator vanishes at p."""
    plant = PlantModel(f, zeta, delay_ms * 1e-3)
    try:
        pid = tune_discrete(plant, ratio * f, zt, DT)
    except ValueError:
        return  # a target this sample rate cannot reach: nothing to design
    filt = structures.design_filter(plant, pid)
    dm = plant.discretize(DT)
    p = np.linalg.eigvals(dm.phi)
    p = p[np.argmax(p.imag)]
    fq = structures.filter_transfer(filt, p) * structures.q_transfer(pid, dm, p)
    assert abs(fq - 1.0) < 1e-8
    assert abs(structures.filter_transfer(filt, 1.0) - 1.0) < 1e-10
    num, _ = structures.loop_transfer(pid, filt, dm, *structures.plant_q(plant, DT)).disturbance
    scale = np.sum(np.abs(num) * np.abs(1 / p) ** np.arange(num.size))
    assert abs(P.polyval(1 / p, num)) < 1e-8 * scale


# ---------------------------------------------------------------------------------------------
# rdht tune --structure: the structures side by side, and the robust-maximum warning
# ---------------------------------------------------------------------------------------------

TUNE = tune_argv()


def test_tune_reports_structures_side_by_side(capsys, tmp_path):
    import json

    from rdht.cli import main

    ctl_path = tmp_path / "ctl.json"
    assert main([*TUNE, "--structure", "filtered_smith", "--json", "--save", str(ctl_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["structure"] == "filtered_smith"
    names = [s["structure"] for s in out["structures"]]
    assert names == list(TorqueController.structures)
    smith, filt = out["structures"][0], out["structures"][1]
    # the same numbers as the library, for the same plant (continuous 3.75 ms = 3.25 ms sampled)
    plant = PlantModel(32.02, 0.0831, 3.25e-3)
    pid = tune_discrete(plant, 25.0, 0.7071, DT)
    ref = structures.summarize(plant, pid, "filtered_smith", search_s=20e-3)
    assert filt["delay_max_ms"] == pytest.approx(ref.robustness.delay_max_s * 1e3, abs=1e-9)
    assert filt["input_disturbance_settling_ms"] * 3 <= smith["input_disturbance_settling_ms"]
    # the robustness block is the chosen structure's
    assert out["robustness"]["delay_margin_plus_ms"] == pytest.approx(filt["delay_max_ms"] - 3.25, abs=1e-9)
    assert TorqueController.load(str(ctl_path)).structure == "filtered_smith"
    assert out["robust"] is None  # no FRF given


def test_tune_text_and_bad_structure(capsys):
    from rdht.cli import main

    assert main([*TUNE, "--structure", "filtered_smith"]) == 0
    text = capsys.readouterr().out
    assert "side by side" in text and "* filtered_smith" in text and "F(z) =" in text
    assert main([*TUNE, "--structure", "dob"]) == 2
    assert "invalid choice: 'dob'" in capsys.readouterr().err


@pytest.fixture(scope="module")
def twin_chirp(tmp_path_factory):
    """The 150 cm twin's 8 s chirp (seed 2) as a log file, written once; a test that changes the
    log works on its own copy."""
    from rdht.twin import Bench, paper_bench

    log = tmp_path_factory.mktemp("twin_chirp") / "chirp.csv"
    Bench(paper_bench(1.5), seed=2).chirp(0.0, 100.0, 8.0, 0.5).to_csv(log)
    return log


def test_tune_warns_above_the_robust_maximum(twin_chirp, capsys):
    """With the twin's chirp as --frf: no warning at 20 Hz, a warning at 45 Hz, which the chirp
    does not certify for the filtered structure (its certified maximum is 30-40 Hz)."""
    import json

    from rdht.cli import main

    log = twin_chirp
    base = [
        "tune",
        "--freq-hz",
        "32.76",
        "--zeta",
        "0.089",
        "--delay-ms",
        "3.09",
        "--delay-convention",
        "sampled",
        "--target-zeta",
        "0.7071",
        "--frf",
        str(log),
        "--structure",
        "filtered_smith",
        "--json",
    ]
    assert main([*base, "--target-freq-hz", "20"]) == 0
    cap = capsys.readouterr()
    out = json.loads(cap.out)
    assert out["robust"]["max_target_freq_hz"] > 20.0 and "robust maximum" not in cap.err
    # 100 Hz: above what the chirp certifies for either structure (smith ~47 Hz, filtered_smith ~86 Hz,
    # whose F falls off where the model is wrong)
    assert main([*base, "--target-freq-hz", "100"]) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["robust"]["max_target_freq_hz"] < 100.0
    assert "exceeds the robust maximum" in cap.err and "filtered_smith" in cap.err


def test_tune_takes_the_frf_from_a_version_1_plant_files_source_when_its_sha256_matches(twin_chirp, tmp_path, capsys):
    import json
    import shutil

    from rdht.cli import main
    from rdht.ident.identify import file_sha256
    from rdht.model.plantfile import PlantFile

    log = tmp_path / "chirp.csv"
    shutil.copyfile(twin_chirp, log)  # this test removes its log
    source = {"path": str(log), "input": "T_d", "output": "T_p", "sha256": file_sha256(str(log))}
    d = PlantFile(PlantModel(32.76, 0.089, 3.09e-3), "sampled", DT, source=source).to_dict()
    d["version"] = 1  # as rdht 0.3 wrote it: no stored FRF
    del d["frf"]
    (tmp_path / "plant.json").write_text(json.dumps(d))
    argv = ["tune", "--plant", str(tmp_path / "plant.json"), "--target-zeta", "0.7071", "--structure", "filtered_smith"]
    assert main([*argv, "--target-freq-hz", "100"]) == 0
    cap = capsys.readouterr()
    assert "exceeds the robust maximum" in cap.err and str(log) in cap.err
    assert "robust maximum target for filtered_smith" in cap.out
    log.unlink()  # the source is gone: no certificate, no warning, one line saying why
    assert main([*argv, "--target-freq-hz", "25"]) == 0
    cap = capsys.readouterr()
    assert "robust maximum" not in cap.out
    assert [ln for ln in cap.err.splitlines() if "certification was skipped" in ln] == [
        f"rdht: note: {tmp_path / 'plant.json'}: the robustness certification was skipped: its source log "
        f"{log} is not found (looked in {log})"
    ]


def test_retune_redesigns_the_filter_of_a_pid_dependent_structure():
    """F(z) of filtered_smith is designed from the PID: after retune the controller's every
    coefficient equals a fresh design at the new target (not the old F with new gains)."""
    from rdht.control import equations as eq

    plant = PlantModel(32.02, 0.0831, 3.25e-3)
    ctl = TorqueController.design(plant, 25.0, 0.7071, structure="filtered_smith")
    old = ctl.config.error_filter
    ctl.retune(20.0, 0.9)
    fresh = TorqueController.design(plant, 20.0, 0.9, structure="filtered_smith")
    assert ctl.config.error_filter == fresh.config.error_filter != old
    n = len(eq.PARAMS)
    np.testing.assert_array_equal(ctl.state[:n], fresh.state[:n])
