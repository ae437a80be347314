"""Twin scenarios: presets move the plant as documented, segments carry the state exactly,
scenario files are validated."""

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from rdht._validate import InputError
from rdht.twin import physics
from rdht.twin import scenarios as S
from rdht.twin.live import LiveTwin


def _drive(twin, n, seed=1):
    u = 0.5 * np.sin(0.05 * np.arange(n)) + 0.1 * np.random.default_rng(seed).standard_normal(n)
    return np.array([twin.tick(float(x))[0] for x in u])


def test_a_scenario_without_events_is_the_live_twin_bit_for_bit():
    sc = replace(S.PRESETS["steady"], duration_s=3.0)
    a, b = S.ScenarioTwin(sc, seed=4), LiveTwin(sc.base_params, seed=4)
    np.testing.assert_array_equal(_drive(a, 2000), _drive(b, 2000))


def test_a_step_at_the_start_continues_as_the_live_twin_of_the_new_parameters():
    # the twin settles (1 s at zero command) under the base parameters, then runs under the
    # new ones; the imperfect cogging compensation leaves a settled offset that depends on the
    # stiffness, so the two differ at first by that offset and then only by its decaying
    # transient (the first mode, zeta ~0.1 at ~27 Hz: e^-8 after 0.5 s)
    sc = S.Scenario("s", 3.0, (S.Event(0.0, {"output_stiffness_scale": 0.6, "link_inertia_scale": 2.0}),))
    a = S.ScenarioTwin(sc, seed=2, noise=False)
    b = LiveTwin(sc.params_at(0.0), seed=2, noise=False)
    u = 0.5 * np.sin(0.05 * np.arange(2000))
    ta, tb = [], []
    for x in u:
        a.tick(float(x))
        b.tick(float(x))
        ta.append(a.channels["T_p_true"])
        tb.append(b.channels["T_p_true"])
    diff = np.abs(np.array(ta) - tb)
    assert diff[:10].max() < 2e-3  # the settled offset: ~1e-3 Nm of cogging residue
    assert diff[500:].max() < 1e-5 * np.abs(tb).max()


def _first_motion(scenario, k_pulse):
    """Ticks from a 1 Nm one-tick pulse at ``k_pulse`` to the first change of the true T_p
    (against the same twin without the pulse; noise-free, so the difference is the pulse's)."""
    a, b = S.ScenarioTwin(scenario, noise=False), S.ScenarioTwin(scenario, noise=False)
    for k in range(k_pulse + 100):
        a.tick(1.0 if k == k_pulse else 0.0)
        b.tick(0.0)
        if k > k_pulse and abs(a.channels["T_p_true"] - b.channels["T_p_true"]) > 1e-9:
            return k - k_pulse
    raise AssertionError("no response to the pulse")


def test_the_delay_step_delays_the_response_by_two_samples():
    sc = S.Scenario("d", 2.0, (S.Event(0.5, {"extra_delay_ms": 2.0}),))
    assert _first_motion(sc, 900) - _first_motion(sc, 100) == 2


@pytest.mark.parametrize(
    ("name", "lo", "hi"),
    [
        # the warm-up preset: the frequency falls about 15 % (13-17 %)
        ("warmup", 0.83, 0.87),
        # posture: a clear change (> 8 %) that a fixed design at 25 Hz notices
        ("posture", 0.80, 0.92),
    ],
)
def test_presets_move_the_plant_frequency_as_documented(name, lo, hi):
    sc = S.PRESETS[name]
    f0 = S.plant_truth(sc.params_at(0.0)).freq_hz
    f1 = S.plant_truth(sc.params_at(sc.duration_s)).freq_hz
    assert lo <= f1 / f0 <= hi


def test_the_delay_step_preset_adds_two_milliseconds_to_the_identified_delay():
    sc = S.PRESETS["delay-step"]
    d0 = S.plant_truth(sc.params_at(0.0)).delay_s
    d1 = S.plant_truth(sc.params_at(sc.duration_s)).delay_s
    assert d1 - d0 == pytest.approx(2e-3, abs=0.05e-3)  # the fit resolves delay to ~0.01 ms


def test_a_ramp_is_a_staircase_that_reaches_its_target():
    sc = S.PRESETS["warmup"]
    segs = sc.segments(1e-3)
    assert segs[0][0] == 0
    assert [k for k, _ in segs] == sorted(k for k, _ in segs)
    last = segs[-1][1]
    base = sc.base_params
    assert last.transmission.effective_bulk_modulus_pa == pytest.approx(
        0.28 * base.transmission.effective_bulk_modulus_pa
    )
    assert sc.values_at(15.0)["viscosity_scale"] == pytest.approx(1.0 + 0.5 * (0.55 - 1.0))


def test_a_scenario_file_round_trips(tmp_path):
    sc = S.PRESETS["posture"]
    p = tmp_path / "s.json"
    p.write_text(json.dumps(sc.to_dict()))
    back = S.load(p)
    assert back == sc
    assert S.resolve(str(p)) == sc


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda d: d.update(colour="red"), "unknown key"),
        (lambda d: d["events"][0]["set"].update(hose_colour=1), "unknown key 'hose_colour'"),
        (lambda d: d["events"][0]["set"].update(output_stiffness_scale=math.nan), "must be finite"),
        (lambda d: d["events"][0]["set"].update(output_stiffness_scale=50.0), r"must lie in \[0.25, 4\]"),
        (lambda d: d["events"][0]["set"].update(extra_delay_ms=-1.0), "extra_delay_ms must lie in"),
        (lambda d: d["events"][0].update(t_s=99.0), "t_s must lie in"),
        (lambda d: d["events"][0].update(ramp_s=25.0), "end within the run"),
        (lambda d: d.update(hose_cm=1.0), "hose_cm must lie in"),
        (lambda d: d.update(version=7), '"version" must be 1'),
        (lambda d: d.update(duration_s="long"), "duration_s must be a number"),
        (lambda d: d.update(duration_s=10**400), "duration_s is an integer beyond the range of a float"),
    ],
)
def test_a_bad_scenario_file_is_refused_in_one_sentence(tmp_path, edit, match):
    d = S.PRESETS["posture"].to_dict()
    edit(d)
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(d, allow_nan=True))
    with pytest.raises(InputError, match=match) as info:
        S.load(p)
    assert str(p) in str(info.value) and "\n" not in str(info.value)


def test_events_out_of_order_are_refused():
    with pytest.raises(InputError, match="before the previous event ends"):
        S.Scenario("x", 10.0, (S.Event(5.0, {"viscosity_scale": 2.0}, 3.0), S.Event(6.0, {"viscosity_scale": 1.0})))


def test_an_unknown_scenario_name_is_refused():
    with pytest.raises(InputError, match="neither a preset"):
        S.resolve("earthquake")


def test_every_key_changes_the_packed_physics():
    base = S.PRESETS["steady"].base_params
    p0 = physics.pack(base, math.inf, 0.0, 0.0)
    for k, ((_lo, hi), _) in S.KEYS.items():
        v = {k: hi if k != "extra_delay_ms" else 2.0}
        assert not np.array_equal(physics.pack(S.apply_values(base, v), math.inf, 0.0, 0.0), p0), k


def test_an_open_loop_run_without_events_is_the_bench_bit_for_bit():
    from rdht.ident.excitation import chirp
    from rdht.twin import Bench, clamped

    ex = chirp(0.0, 100.0, 3.0, 0.5, fs_hz=1000.0)
    sc = replace(S.PRESETS["steady"], duration_s=3.0)
    a = S.run_open_loop(sc, ex.value, seed=3)
    b = Bench(sc.base_params, seed=3).run(clamped(), commands=ex.value)
    for ch in ("T_p", "T_o", "p_A", "theta_m", "T_p_true"):
        np.testing.assert_array_equal(a[ch], b[ch])


def test_a_chirp_after_the_posture_change_identifies_the_new_plant():
    # the chirp starts after the step (tick 10 000), so the identified plant is the new one;
    # the noisy 12 s chirp and the twin's friction leave ~1 % between it and the linear truth
    from rdht.ident.excitation import chirp
    from rdht.ident.fit import fit_sopdt
    from rdht.ident.frf import estimate_frf

    sc = S.PRESETS["posture"]
    ex = chirp(0.0, 100.0, 12.0, 0.5, fs_hz=1000.0)
    cmd = np.concatenate([np.zeros(10_500), ex.value])
    log = S.run_open_loop(sc, cmd, seed=1)
    k0 = 10_500
    frf = estimate_frf(log["T_d"][k0:], log["T_p"][k0:], fs_hz=1000.0, warn=False)
    fit = fit_sopdt(frf, (1.0, 80.0), model="sampled")
    truth = S.plant_truth(sc.params_at(15.0))
    assert fit.plant.freq_hz == pytest.approx(truth.freq_hz, rel=0.02)
    assert fit.plant.delay_s == pytest.approx(truth.delay_s, abs=0.1e-3)


def test_rdht_bench_chirp_runs_on_a_scenario(tmp_path, capsys):
    from rdht.cli import main

    out = tmp_path / "log.csv"
    argv = ["bench", "chirp", "--duration", "2", "--out", str(out), "--seed", "1"]
    assert main([*argv, "--scenario", "delay-step"]) == 0
    with_sc = np.genfromtxt(out, delimiter=",", names=True)
    assert main(argv) == 0
    without = np.genfromtxt(out, delimiter=",", names=True)
    # the preset changes nothing before 10 s: a 2 s chirp is the plain bench's, bit for bit
    np.testing.assert_array_equal(with_sc["T_p"], without["T_p"])
    capsys.readouterr()
    assert main([*argv, "--scenario", "earthquake"]) == 2
    err = capsys.readouterr().err
    assert "neither a preset" in err and err.count("\n") == 1
