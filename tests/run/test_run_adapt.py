"""rdht run --adapt end to end on the twin with a scenario, and its bad input."""

import csv
import json

import pytest

from rdht.cli import main
from rdht.control.adaptive import LOG_COLUMNS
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


def test_adapt_on_the_twin_follows_a_delay_step_and_reports(ctl_json, tmp_path):
    # one run checks the estimator process beside the loop end to end: its estimates on the
    # steady plant, the update after the step, the stats and the sidecar log. 2 s on either
    # side of the step: a 1 s window wholly before it and, after it, the two estimates in a row
    # that confirm a move this large, then a 1 s window wholly after the design change
    log, stats = tmp_path / "run.csv", tmp_path / "stats.json"
    args = f"run {ctl_json} --io twin:150 --scenario {_scenario(tmp_path)} --setpoint step:1@0.2 --duration 4"
    args += f" --adapt --adapt-window 1.0 --adapt-dither 0.1 --log {log} --stats-json {stats} --rt-priority 0"
    assert main(args.split()) == 0
    st = json.loads(stats.read_text())
    ad = st["adaptation"]
    assert {"updates", "rejected", "fallbacks", "final_estimate"} <= set(ad)
    fe = ad["final_estimate"]
    assert fe["delay_includes_link"] is True
    with open(tmp_path / "run.adapt.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == ad["estimates"] and set(rows[0]) == set(LOG_COLUMNS)
    assert not [p.name for p in tmp_path.iterdir() if ".tmp" in p.name]  # no temporary file left
    # before the step (the last window ending by 2.0 s: a loaded machine may have the estimator
    # pass over some): the twin's command path (3.07 ms) plus the runner's one-tick link,
    # ~4.1 ms, and its 32.7 Hz, to +/- 0.5 sample and 5 %
    before = [r for r in rows if float(r["t_s"]) <= 2.0][-1]
    assert before["informative"] == "1"
    assert 3.6 < float(before["delay_ms_sampled"]) < 4.6
    assert abs(float(before["freq_hz"]) / 32.7 - 1) < 0.05
    # after it: + 2 ms, ~6.1 ms, to +/- 0.4 sample (1 s windows), and a design that has it
    assert abs(fe["delay_ms_sampled"] - 6.1) < 0.4
    assert ad["updates"] >= 1 and ad["fallbacks"] == 0
    assert float(rows[-1]["design_delay_ms_sampled"]) > 5.0
    # the estimator process's own use of the machine while the loop ran, its estimates within it
    use = ad["estimator_process"]
    assert 0.0 <= use["kernel_s"] <= use["cpu_s"] and ad["cpu_s"] <= use["cpu_s"] + 0.05  # rusage ticks
    assert use["loop_s"] == pytest.approx(st["counts"]["samples"] * 1e-3)
    assert use["core_fraction"] == pytest.approx(use["cpu_s"] / use["loop_s"])
    # with the heap kept (glibc), an estimate reuses the pages of the one before: a few page
    # faults per estimate, where a heap that is not kept faults in a thousand or more each time
    assert ad["estimator_heap"] in ("kept", "unchanged")
    if ad["estimator_heap"] == "kept":
        assert use["minor_faults"] < 200 * ad["estimates"], use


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
