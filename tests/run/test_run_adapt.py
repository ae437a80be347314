"""rdht run --adapt end to end on the twin with a scenario, and its bad input."""

import csv
import json
import subprocess
import sys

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
        "duration_s": 8.0,
        "events": [{"t_s": 3.0, "set": {"extra_delay_ms": 2.0}}],
    }
    d.update(change)
    p = tmp_path / "sc.json"
    p.write_text(json.dumps(d))
    return p


def test_adapt_on_the_twin_follows_a_delay_step_and_reports(ctl_json, tmp_path):
    log, stats = tmp_path / "run.csv", tmp_path / "stats.json"
    args = f"run {ctl_json} --io twin:150 --scenario {_scenario(tmp_path)} --setpoint step:1@0.2 --duration 8"
    args += f" --adapt --adapt-window 1.0 --adapt-dither 0.1 --log {log} --stats-json {stats} --rt-priority 0"
    proc = subprocess.run(
        [sys.executable, "-m", "rdht", *args.split()],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    st = json.loads(stats.read_text())
    ad = st["adaptation"]
    assert {"updates", "rejected", "fallbacks", "final_estimate"} <= set(ad)
    fe = ad["final_estimate"]
    assert fe["delay_includes_link"] is True
    # 3.07 ms of the twin + 2 ms of the step + the runner's one-tick link: ~6.1 ms, to +/- 0.4
    # sample (a 1 s window on a loaded machine)
    assert abs(fe["delay_ms_sampled"] - 6.1) < 0.4
    assert ad["updates"] >= 1 and ad["fallbacks"] == 0
    with open(tmp_path / "run.adapt.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == ad["estimates"] and float(rows[-1]["design_delay_ms_sampled"]) > 5.0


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
