"""rdht run's own command-line checks: flag errors in one line, the status line, a port in use."""

import re

import pytest

from rdht.cli import main
from rdht.run.runner import OpenLoop, Runner
from rdht.run.setpoints import parse_setpoint
from rdht.twin.live import LiveTwin

_TWIN = ["run", "--open-loop", "--io", "twin", "--setpoint", "step:1"]


@pytest.mark.parametrize(
    "argv, match",
    [
        (["run", "--io", "twin", "--setpoint", "step:1", "--duration", "1"], "give a controller file"),
        (
            ["run", "c.json", "--open-loop", "--io", "twin", "--setpoint", "step:1", "--duration", "1"],
            "--open-loop sends the setpoint as the motor command and takes no controller file",
        ),
        (["run", "--open-loop", "--io", "serial:x", "--setpoint", "step:1", "--duration", "1"], "--io: io 'serial:x'"),
        (_TWIN, "--duration is needed"),
        (
            ["run", "--open-loop", "--io", "twin", "--setpoint", "pulse:1", "--duration", "1"],
            "--setpoint: setpoint 'pulse:1'",
        ),
        (
            [*_TWIN, "--duration", "1", "--watchdog-ms", "0"],
            "--watchdog-ms must be > 0",
        ),
        (
            [*_TWIN, "--duration", "-1"],
            "--duration must be > 0 s",
        ),
        (
            [*_TWIN, "--duration", "1", "--rt-priority", "120"],
            "--rt-priority must lie in 0-99",
        ),
        (
            [*_TWIN, "--duration", "1", "--torque-limit", "0"],
            "--torque-limit must be > 0 Nm",
        ),
        (
            ["run", "--open-loop", "--io", "twin", "--setpoint", "step:30", "--duration", "1"],
            "reaches 30 Nm, beyond the torque limit 19.6 Nm",
        ),
        (
            [*_TWIN, "--duration", "1", "--log", "x.txt"],
            "--log x.txt: the file name must end in .csv",
        ),
        (
            [*_TWIN, "--duration", "1", "--stats-json", "/no/dir/s.json"],
            "--stats-json /no/dir/s.json: directory /no/dir does not exist",
        ),
        (["run", "missing.json", "--io", "twin", "--setpoint", "step:1", "--duration", "1"], "missing.json"),
        (["serve-twin", "--port", "0"], "--port must lie in 1-65535"),
        (["serve-twin", "--port", "5000", "--drop", "1"], r"--drop must be a probability in \[0, 1\)"),
        (["serve-twin", "--port", "5000", "--hose-cm", "-1"], "--hose-cm must be > 0"),
        (["serve-twin", "--port", "5000", "--duration", "0"], "--duration must be > 0 s"),
        (["serve-twin", "--port", "5000", "--progress-every", "-1"], "--progress-every must be >= 0 ticks"),
        (["serve-twin", "--port", "5000", "--rt-priority", "100"], "--rt-priority must lie in 0-99"),
        (
            ["serve-twin", "--port", "5000", "--record-last", "r.txt"],
            "--record-last r.txt: the file name must end in .json",
        ),
    ],
)
def test_cli_flag_errors(argv, match, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("rdht: error: ") and err.count("\n") == 1
    assert re.search(match, err), err
    assert not list(tmp_path.iterdir())  # nothing written


def test_status_line_only_when_asked_or_on_a_terminal(capsys):
    sp = parse_setpoint("step:0.1", 0.3, 1e-3)
    # the line is printed every 250 samples, whatever the clock: the twin without it
    kw = {"rt_priority": 0, "real_time": False}
    Runner(OpenLoop(5.0, 1e-3), sp, LiveTwin(settle_s=0.0), status=True, **kw).run()
    err = capsys.readouterr().err
    assert "\r t " in err and "samples 251" in err
    Runner(OpenLoop(5.0, 1e-3), sp, LiveTwin(settle_s=0.0), **kw).run()  # stderr is not a TTY here
    assert "\r" not in capsys.readouterr().err


def test_cli_port_in_use_is_a_one_line_error(capsys):
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        assert (
            main(["run", "--open-loop", "--io", f"udp:127.0.0.1:{port}", "--setpoint", "step:1", "--duration", "1"])
            == 2
        )
    err = capsys.readouterr().err
    assert err.startswith(f"rdht: error: cannot bind udp:127.0.0.1:{port} (") and err.count("\n") == 1
