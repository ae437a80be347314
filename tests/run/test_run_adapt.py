"""rdht run --adapt's bad input (the run end to end, on the twin with a scenario:
tests/run/test_real_time_runs.py)."""

import json

import pytest

from rdht.cli import main
from rdht.control.controller import TorqueController
from rdht.model.plant import PlantModel

PLANT = PlantModel(32.77, 0.089, 3.086e-3)  # the twin's own identification (sampled)


@pytest.fixture
def ctl_json(tmp_path):
    p = tmp_path / "ctl.json"
    TorqueController.design(PLANT, 25.0, 0.7071).save(p)
    return p


def _scenario(tmp_path, **change):
    d = {
        "format": "rdht-scenario",
        "version": 1,
        "name": "test-delay-step",
        "hose_cm": 150,
        "duration_s": 4.0,
        "events": [{"t_s": 2.0, "set": {"extra_delay_ms": 2.0}}],
    }
    d.update(change)
    p = tmp_path / "sc.json"
    p.write_text(json.dumps(d))
    return p


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--adapt-window", "2"], "apply with --adapt only"),
        (["--adapt", "--adapt-window", "0.1"], "--adapt-window must lie in"),
        (["--adapt", "--adapt-dither", "9"], "--adapt-dither must lie in"),
        (["--scenario", "earthquake"], "neither a preset"),
    ],
)
def test_bad_adapt_input_is_one_sentence(ctl_json, extra, match, capsys):
    argv = ["run", str(ctl_json), "--io", "twin:150", "--setpoint", "step:1", "--duration", "1", *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert match in err and err.count("\n") == 1


def test_adapt_with_open_loop_or_udp_scenario_is_refused(ctl_json, capsys):
    assert main(["run", "--open-loop", "--io", "twin", "--setpoint", "step:1", "--duration", "1", "--adapt"]) == 2
    assert "--adapt needs a controller file" in capsys.readouterr().err
    argv = ["run", str(ctl_json), "--io", "udp:127.0.0.1:0", "--setpoint", "step:1", "--duration", "1"]
    assert main([*argv, "--scenario", "posture"]) == 2
    assert "--scenario applies to --io twin" in capsys.readouterr().err


def test_adapt_on_a_controller_without_a_target_says_what_is_missing(tmp_path, capsys):
    from rdht.control.tuning import tune_discrete

    p = tmp_path / "bare.json"
    TorqueController(tune_discrete(PLANT, 25.0, 0.7071, 1e-3), model=PLANT).save(p)
    assert main(["run", str(p), "--io", "twin", "--setpoint", "step:1", "--duration", "1", "--adapt"]) == 2
    assert "needs the design target" in capsys.readouterr().err


def test_a_bad_scenario_file_is_refused_in_one_sentence(ctl_json, tmp_path, capsys):
    bad = _scenario(tmp_path, events=[{"t_s": 3.0, "set": {"extra_delay_ms": float("nan")}}])
    argv = ["run", str(ctl_json), "--io", "twin", "--setpoint", "step:1", "--duration", "1", "--scenario", str(bad)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "must be finite" in err and str(bad) in err and err.count("\n") == 1
