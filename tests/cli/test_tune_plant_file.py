"""rdht tune from a plant.json: the saved ctl.json, the sampled delay convention, warnings and one-line errors."""

import json
import math

import pytest
from conftest import plant_file as _plantfile
from conftest import tune_argv

from rdht.cli import main
from rdht.control.controller import TorqueController


def test_tune_plant_file_and_save(tmp_path, capsys):
    pf = _plantfile("continuous")  # 3.25 ms continuous = 2.75 ms sampled at 1 ms
    pf.save(tmp_path / "plant.json")
    args = ["tune", "--target-freq-hz", "25", "--target-zeta", "0.7071"]
    assert main([*args, "--plant", str(tmp_path / "plant.json"), "--save", str(tmp_path / "a.json"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["plant"]["delay_ms_sampled"] == pytest.approx(2.75, rel=1e-12)
    assert out["plant"]["delay_ms_continuous"] == pytest.approx(3.25, rel=1e-12)
    assert "r_i e[k]" in out["discrete"]["equations"]
    a = TorqueController.load(tmp_path / "a.json")
    # the flag form with the same plant in the same convention gives the same file content
    assert (
        main(
            [
                *args,
                "--freq-hz",
                "32.02",
                "--zeta",
                "0.0831",
                "--delay-ms",
                "3.25",
                "--delay-convention",
                "continuous",
                "--save",
                str(tmp_path / "b.json"),
            ]
        )
        == 0
    )
    b = TorqueController.load(tmp_path / "b.json")
    assert a.coefficients == b.coefficients
    assert math.isclose(a.model.delay_s, 2.75e-3, rel_tol=1e-12)
    text = capsys.readouterr().out
    assert "c0  =" in text and "integrator gain per sample" in text and "pole of the filtered part" in text


def test_tune_delay_convention_sampled(capsys):
    assert main([*tune_argv(delay_ms="3.25"), "--delay-convention", "sampled", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["plant"]["delay_ms_sampled"] == pytest.approx(3.25, rel=1e-12)
    assert out["discrete"]["delay_samples_sampled"] == pytest.approx(3.25, rel=1e-9)


def test_tune_warns_on_a_target_above_the_plant(capsys):
    assert main(tune_argv(target_freq_hz="40")) == 0
    err = capsys.readouterr().err
    assert err.startswith("rdht: warning: the target frequency 40 Hz is at or above") and err.count("\n") == 1


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--delay-ms", "1e6"], "the delay line holds at most 10000 samples"),
        (["--delay-ms", "3.75", "--dt-ms", "1e-12"], "--dt-ms must lie in [0.001, 1000] ms"),
        (["--delay-ms", "3.75", "--target-zeta", "1e300"], "target_zeta must lie in [0.1, 10]"),
        (["--delay-ms", "3.75", "--target-zeta", "1e-9"], "target_zeta must lie in [0.1, 10]"),
        (["--delay-ms", "-1"], "--delay-ms must be >= 0"),
        (["--delay-ms", "3.75", "--plant", "x.json"], "not both"),
        (["--delay-convention", "sampled", "--plant", "x.json"], "not both"),
        (["--delay-ms", "3.75", "--save", "/nonexistent/dir/c.json"], "does not exist"),
    ],
)
def test_tune_errors(extra, needle, capsys, tmp_path):
    argv = ["tune", "--target-freq-hz", "25", "--target-zeta", "0.7071"]
    if "--plant" not in extra:
        argv += ["--freq-hz", "32.02", "--zeta", "0.0831"]
    # later flags win in argparse, so a repeated --target-zeta overrides the default above
    assert main(argv + extra) == 2
    err = capsys.readouterr().err
    assert err.startswith("rdht: error:") and needle in err and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []
