import json
import subprocess
import sys

import pytest
from conftest import tune_argv

from rdht.cli import main
from rdht.model.constants import SPEC_GAINS

TUNE = tune_argv()


def test_tune_json(capsys):
    assert main([*TUNE, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("kp_bar", "ki_bar", "kd_bar", "Tf", "kp", "ki", "kd"):
        assert key in out
    ref = SPEC_GAINS[150]
    assert out["kp_bar"] == pytest.approx(ref["kb_p"], abs=1e-4)
    assert out["ki_bar"] == pytest.approx(ref["kb_i"], rel=1e-3)
    assert out["kd"] == pytest.approx(ref["kd"], abs=1e-5)
    assert out["kp"] == pytest.approx(ref["kp"], abs=1e-4)
    rob = out["robustness"]
    assert rob["delay_margin_plus_ms"] > 0.5 and rob["delay_margin_minus_ms"] <= -0.5
    assert rob["stable_with_freq_error"] == {"-10%": True, "+10%": True}


def test_tune_table(capsys):
    assert main(TUNE) == 0
    out = capsys.readouterr().out
    assert "kb_p" in out and "phase margin" in out


@pytest.mark.parametrize(
    "argv, needle",
    [
        (
            tune_argv("abc", "0.1", "1", "1", "1"),
            "--freq-hz must be a number",
        ),
        (
            tune_argv("-3", "0.1", "1", "1", "1"),
            "freq_hz must be",
        ),
        (
            tune_argv("30", "0.1", "nan", "1", "1"),
            "--delay-ms must be finite",
        ),
        (
            tune_argv("30", "0", "1", "1", "1"),
            "zeta must be",
        ),
        (["tune", "--zeta", "0.1"], "required"),
        (["nosuchcommand"], "invalid choice"),
    ],
)
def test_cli_errors_are_one_line_exit_2(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("rdht: error:") and needle in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_console_script_exit_code():
    proc = subprocess.run([sys.executable, "-m", "rdht.cli", "tune", "--freq-hz", "x"], capture_output=True, text=True)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
