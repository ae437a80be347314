"""The scenario closed loop: without events and adaptation it is the bench's closed loop bit
for bit; with adaptation it follows a posture change and stays within the limits."""

import numpy as np
import pytest

from rdht.control.adaptive import AdaptSettings
from rdht.control.controller import TorqueController
from rdht.model.plant import PlantModel
from rdht.twin import Bench, clamped
from rdht.twin import scenarios as S
from rdht.twin.adaptive_sim import ordinary_setpoint, run_scenario, tracking_error_rms

DESIGN = PlantModel(32.77, 0.089, 3.086e-3)  # the twin's own clamped-chirp identification


def test_a_fixed_design_without_events_is_the_bench_closed_loop_bit_for_bit():
    ctl = TorqueController.design(DESIGN, 25.0, 0.7071)
    sc = S.replace(S.PRESETS["steady"], duration_s=3.0)
    sp = ordinary_setpoint(3.0, 1e-3, seed=1)
    a = run_scenario(sc, ctl, sp, seed=5)
    b = Bench(sc.base_params, seed=5).run(clamped(), controller=ctl, setpoint=sp)
    np.testing.assert_array_equal(a.u, b["T_d"])
    np.testing.assert_array_equal(a.tp, b["T_p"])


@pytest.fixture(scope="module")
def posture_runs():
    ctl = TorqueController.design(DESIGN, 25.0, 0.7071)
    sc = S.replace(S.PRESETS["posture"], duration_s=16.0)
    sp = ordinary_setpoint(16.0, 1e-3, seed=7)
    return sc, run_scenario(sc, ctl, sp, seed=2), run_scenario(sc, ctl, sp, seed=2, adapt=AdaptSettings())


def test_the_adaptive_loop_follows_a_posture_change(posture_runs):
    sc, _, adapt = posture_runs
    truth = S.plant_truth(sc.params_at(15.0))
    last = adapt.rows[-1]
    # the targets' tolerances: +/- 3 % in frequency, +/- 0.25 sample in delay
    assert last["freq_hz"] == pytest.approx(truth.freq_hz, rel=0.03)
    assert abs(last["delay_ms_sampled"] * 1e-3 - truth.delay_s) <= 0.25e-3
    assert adapt.summary["updates"] >= 1 and adapt.summary["fallbacks"] == 0
    assert abs(last["design_freq_hz"] / truth.freq_hz - 1.0) < 0.03  # the installed model moved too


def test_the_adaptive_loop_tracks_better_and_within_the_limit(posture_runs):
    sc, fixed, adapt = posture_runs
    delay = S.plant_truth(sc.params_at(15.0)).delay_s
    rf = tracking_error_rms(fixed, 25.0, 0.7071, delay, 12.0)
    ra = tracking_error_rms(adapt, 25.0, 0.7071, delay, 12.0)
    assert ra < 0.5 * rf  # the 50 % target: the fixed design rings at the moved resonance
    assert np.max(np.abs(adapt.u)) <= 19.6 and np.max(np.abs(adapt.tp_true)) < 19.6


def test_the_sensed_torque_is_the_measured_less_the_sensors_noise():
    from rdht._validate import InputError

    ctl = TorqueController.design(DESIGN, 25.0, 0.7071)
    sc = S.replace(S.PRESETS["steady"], duration_s=3.0)
    sp = ordinary_setpoint(3.0, 1e-3, seed=1)
    ideal = run_scenario(sc, ctl, sp, seed=5, noise=False)
    np.testing.assert_array_equal(ideal.tp_sensed, ideal.tp)  # no noise: nothing taken off
    run = run_scenario(sc, ctl, sp, seed=5)
    params = sc.base_params
    per_pa = (run.tp - run.tp_sensed) / (np.sqrt(2.0) * params.sensors.pressure_noise_pa)
    # the two pressure channels' independent noise through the torque's area-radius product:
    # 3000 samples give its RMS to about 1.3 % (one sigma); 5 % is beyond sampling
    assert np.std(per_pa) == pytest.approx(params.transmission.torque_per_pa_m3, rel=0.05)
    rm = tracking_error_rms(run, 25.0, 0.7071, DESIGN.delay_s, 1.0)
    rs = tracking_error_rms(run, 25.0, 0.7071, DESIGN.delay_s, 1.0, "sensed")
    assert rs < rm  # the noise no controller tracks is out
    with pytest.raises(InputError, match="signal must be one of measured, sensed, true"):
        tracking_error_rms(run, 25.0, 0.7071, DESIGN.delay_s, 1.0, "filtered")
