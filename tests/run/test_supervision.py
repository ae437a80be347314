"""rdht run supervises its loop: commands at the torque limit are counted and, in closed loop,
stop the run when they last (so an unstable design cannot end "completed"); the device's first
measurement is waited for a bounded time; the open-loop limit has the controllers' bound."""

import json
import math
import re
import socket
from pathlib import Path

import numpy as np
import pytest
from fake_law import FakeLaw

from rdht import TorqueController
from rdht.cli import main
from rdht.ident.io import read_log
from rdht.model.plant import PlantModel
from rdht.run.runner import (
    EXIT_COMPLETED,
    EXIT_NO_DEVICE,
    EXIT_SATURATION,
    MAX_TORQUE_NM,
    OpenLoop,
    Runner,
    UdpLink,
    parse_device,
)
from rdht.run.setpoints import parse_setpoint
from rdht.twin.live import LiveTwin


def saturation_trips(command, limit, max_samples):
    """Index of the sample at which the supervision rule stops the run (None: never): the
    samples at +/- limit add up until the command has stayed within it for max_samples."""
    at = np.abs(np.asarray(command)) >= limit
    total = within = 0
    for i, a in enumerate(at):
        if a:
            total, within = total + 1, 0
            if total >= max_samples:
                return i
        elif total:
            within += 1
            if within >= max_samples:
                total = within = 0
    return None


# -- an unstable design --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def unstable_run(tmp_path_factory):
    """An 80 Hz target on the 32 Hz plant (the design cancels the plant poles and asks the motor
    to drive faster than the resonance): unstable on the twin, whose onset for the paper's
    structure is 55 Hz."""
    tmp = tmp_path_factory.mktemp("sat")
    ctl = tmp / "ctl80.json"
    TorqueController.design(PlantModel.from_table1(150), 80.0, 0.7071).save(ctl)
    log, stats = tmp / "run.csv", tmp / "stats.json"
    argv = ["run", str(ctl), "--io", "twin", "--setpoint", "step:1@0.2", "--duration", "3"]
    argv += ["--log", str(log), "--stats-json", str(stats), "--rt-priority", "0"]
    return main(argv), json.loads(stats.read_text()), read_log(log, ["command", "fault"])


def test_an_unstable_design_does_not_complete(unstable_run, capsys):
    rc, stats, _ = unstable_run
    assert rc == EXIT_SATURATION
    stop = stats["stop"]
    assert stop["reason"] == "saturation" and stop["exit_code"] == EXIT_SATURATION
    assert stop["saturation_ms"] == stats["max_saturation_ms"] == 50.0  # the documented default
    assert stats["counts"]["samples"] < 3000  # stopped early
    assert stats["final_command"]["command_nm"] == 0.0  # the safe stop


def test_the_saturation_stop_follows_its_rule_on_the_log(unstable_run):
    _, stats, log = unstable_run
    u = log["command"]
    limit = stats["torque_limit_nm"]
    # the rule, applied independently to the logged commands, trips at the log's last row
    assert saturation_trips(u, limit, 50) == u.size - 1
    assert stats["counts"]["saturated"] == int(np.sum(np.abs(u) >= limit))
    assert stats["saturated_fraction"] == pytest.approx(stats["counts"]["saturated"] / u.size, rel=1e-12)


class _Pattern(FakeLaw):
    """A law that sends a scripted list of commands (then 0)."""

    def __init__(self, commands):
        self.commands, self.k = list(commands), 0

    def step(self, setpoint, measurement):
        self.k += 1
        return self.commands[self.k - 1] if self.k <= len(self.commands) else 0.0


@pytest.mark.parametrize(
    "pattern, trips",
    [
        ([2.0] * 49, None),  # one sample short
        ([2.0] * 50, 49),
        ([-2.0, 2.0] * 25, 49),  # bang-bang between both limits
        ([2.0] * 30 + [1.0] * 49 + [-2.0] * 20, 98),  # too short a break: the count goes on
        ([2.0] * 30 + [1.0] * 50 + [-2.0] * 49, None),  # a break as long: the count starts again
        ([5.0] * 80, None),  # beyond the limit: replaced by the safe output (guarded), not saturated
    ],
)
def test_saturation_rule(pattern, trips):
    sp = parse_setpoint("step:0", 0.2, 1e-3)
    # the rule counts samples, not time: the twin without the clock (see tests/run/test_runner.py)
    twin = LiveTwin(settle_s=0.0)
    stats = Runner(_Pattern(pattern), sp, twin, rt_priority=0, status=False, real_time=False).run()
    # the rule on the commands sent (one beyond the limit is replaced by the safe output, 0)
    assert saturation_trips([x if abs(x) <= 2.0 else 0.0 for x in pattern], 2.0, 50) == trips
    if trips is None:
        assert stats["stop"]["reason"] == "completed" and stats["counts"]["samples"] == 200
    else:
        assert stats["stop"]["reason"] == "saturation" and stats["stop"]["exit_code"] == EXIT_SATURATION
        assert stats["counts"]["samples"] == trips + 1


def test_open_loop_counts_saturation_but_is_not_stopped_by_it(tmp_path):
    # the setpoint is the command: held at the limit on purpose, it is counted, and runs out
    sp = parse_setpoint("step:2", 0.2, 1e-3)
    twin = LiveTwin(settle_s=0.0)  # counts of samples: without the clock
    stats = Runner(OpenLoop(2.0, 1e-3), sp, twin, rt_priority=0, status=False, real_time=False).run()
    assert stats["stop"]["exit_code"] == EXIT_COMPLETED
    assert stats["counts"]["saturated"] == 200 and stats["max_saturation_ms"] is None


# -- the open-loop limit -------------------------------------------------------------------------
def test_the_open_loop_limit_has_the_controllers_bound(capsys):
    with pytest.raises(ValueError, match=r"torque_limit must be <= 1e\+09 Nm, got 1e\+300"):
        OpenLoop(1e300, 1e-3)
    assert MAX_TORQUE_NM == 1e9
    with pytest.raises(ValueError, match=r"torque_limit must be <= 1e\+09 Nm"):
        TorqueController.design(PlantModel.from_table1(150), 25.0, 0.7071, torque_limit=1e300)
    argv = ["run", "--open-loop", "--io", "twin", "--setpoint", "step:1e299", "--torque-limit", "1e300"]
    assert main([*argv, "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert err == "rdht: error: --torque-limit must be > 0 Nm and <= 1e+09 Nm, got 1e+300\n"


# -- waiting for the device ----------------------------------------------------------------------
def test_nothing_listening_ends_at_the_connect_timeout(tmp_path, capsys):
    stats_path = tmp_path / "stats.json"
    argv = ["run", "--open-loop", "--io", "udp:127.0.0.1:0", "--setpoint", "step:1", "--duration", "1"]
    # nothing will come: the run waits out the timeout whatever its length, a short one here
    argv += ["--connect-timeout", "0.1", "--rt-priority", "0", "--stats-json", str(stats_path)]
    assert main(argv) == EXIT_NO_DEVICE
    stats = json.loads(stats_path.read_text())
    assert stats["stop"]["reason"] == "connect_timeout" and stats["connect_timeout_s"] == 0.1
    assert stats["counts"]["samples"] == 0 and stats["final_command"] is None
    assert "stop: connect_timeout (exit 6): no measurement from the device within 0.1 s" in capsys.readouterr().out


def test_the_connect_timeout_default_is_documented():
    from rdht.cli import build_parser

    run = build_parser()._subparsers._group_actions[0].choices["run"]
    defaults = {a.dest: a.default for a in run._actions}
    helps = {a.dest: a.help for a in run._actions}
    assert defaults["connect_timeout"] == 10.0 and "(default 10)" in helps["connect_timeout"]
    assert defaults["max_saturation_ms"] == 50.0 and "(default 50)" in helps["max_saturation_ms"]
    import inspect

    params = inspect.signature(Runner).parameters
    assert params["connect_timeout_s"].default == defaults["connect_timeout"]
    assert params["max_saturation_s"].default * 1e3 == defaults["max_saturation_ms"]
    # and the README's rdht run section says the same
    readme = " ".join((Path(__file__).parents[2] / "README.md").read_text().split())
    assert f"`--connect-timeout` seconds (default {defaults['connect_timeout']:g})" in readme
    assert f"`--max-saturation-ms` (default {defaults['max_saturation_ms']:g})" in readme
    from rdht.run.protocol import COMMAND_WINDOW_S

    assert f"`--command-window-ms`, default {COMMAND_WINDOW_S * 1e3:g})" in readme


def test_a_given_device_is_resolved_to_the_address_datagrams_come_from():
    link = UdpLink("127.0.0.1", 0, device=("localhost", 5000))
    try:
        assert link.device == ("127.0.0.1", 5000)
    finally:
        link.close()


@pytest.mark.parametrize(
    "text, match",
    [
        ("5000", "the form is HOST:PORT"),
        ("h:x", "PORT must be an integer"),
        ("h:0", "PORT must lie in 1-65535"),
        ("h:70000", "PORT must lie in 1-65535"),
    ],
)
def test_parse_device_errors(text, match):
    with pytest.raises(ValueError, match=match):
        parse_device(text)


def test_parse_device():
    assert parse_device("127.0.0.1:5000") == ("127.0.0.1", 5000)
    assert parse_device("[::1]:5000") == ("::1", 5000)


def test_runner_validates_its_supervision_parameters():
    sp = parse_setpoint("step:1", 0.01, 1e-3)
    for kw, name in [("connect_timeout_s", "connect_timeout_s"), ("max_saturation_s", "max_saturation_s")]:
        for bad in (0.0, -1.0, math.inf, math.nan):
            with pytest.raises(ValueError, match=f"{name} must be a finite number > 0"):
                Runner(OpenLoop(5.0, 1e-3), sp, LiveTwin(settle_s=0.0), rt_priority=0, **{kw: bad})


# -- the CLI's own checks of the new flags -------------------------------------------------------
_OL = ["run", "--open-loop", "--setpoint", "step:1", "--duration", "1"]


@pytest.mark.parametrize(
    "argv, match",
    [
        ([*_OL, "--io", "twin", "--device", "127.0.0.1:5000"], "--device applies to --io udp:HOST:PORT only"),
        ([*_OL, "--io", "udp:127.0.0.1:0", "--device", "5000"], "--device: device '5000': the form is HOST:PORT"),
        ([*_OL, "--io", "udp:127.0.0.1:0", "--connect-timeout", "0"], "--connect-timeout must be > 0 s"),
        ([*_OL, "--io", "twin", "--max-saturation-ms", "-1"], "--max-saturation-ms must be > 0"),
        (
            [*_OL, "--io", "twin", "--log", "x.csv", "--stats-json", "x.csv.units.json"],
            "--stats-json x.csv.units.json is also --log's units sidecar",
        ),
        (["serve-twin", "--port", "5000", "--command-window-ms", "0"], "--command-window-ms must be > 0"),
    ],
)
def test_cli_flag_errors(argv, match, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("rdht: error: ") and err.count("\n") == 1
    assert re.search(re.escape(match), err), err
    assert not list(tmp_path.iterdir())  # nothing written


def test_a_device_that_does_not_resolve_is_a_one_line_error(capsys):
    argv = [*_OL, "--io", "udp:127.0.0.1:0", "--device", "no-such-host.invalid:5000"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("rdht: error: device no-such-host.invalid:5000: host") and err.count("\n") == 1


def test_the_loopback_socket_is_free_again_after_a_refused_run(capsys):
    # a run refused after binding (its setpoint beyond the limit) closes its socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    argv = ["run", "--open-loop", "--io", f"udp:127.0.0.1:{port}", "--setpoint", "step:30", "--duration", "1"]
    assert main(argv) == 2
    assert "beyond the torque limit" in capsys.readouterr().err
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", port))  # would raise EADDRINUSE if the runner had kept it
