"""A stopped run keeps its log and statistics: a second signal while they are written is
noted and changes nothing (here in process and deterministically; with real processes and real
signals in tests/run/test_udp_device.py); outputs that would overwrite one another are
refused; a failed log write leaves no partial file."""

import json
import os
import signal

import pytest
from fake_law import FakeLaw

from rdht.cli import main
from rdht.ident.io import read_log
from rdht.run import log as runlog
from rdht.run.log import RunLog
from rdht.run.runner import EXIT_SIGINT, OpenLoop, Runner
from rdht.run.setpoints import parse_setpoint
from rdht.twin.live import LiveTwin


# -- in process, deterministically ---------------------------------------------------------------
@pytest.mark.parametrize("signum, name", [(signal.SIGINT, "sigint"), (signal.SIGTERM, "sigterm")])
def test_signals_while_finishing_are_noted_and_ignored(tmp_path, monkeypatch, signum, name):
    log, stats_path = tmp_path / "run.csv", tmp_path / "stats.json"
    runner = Runner(
        OpenLoop(5.0, 1e-3),
        parse_setpoint("step:1", 0.05, 1e-3),
        LiveTwin(settle_s=0.0),
        log_path=log,
        stats_path=stats_path,
        rt_priority=0,
        status=False,
    )
    close = runner.log.close

    def close_with_a_signal():
        os.kill(os.getpid(), signum)  # delivered to the handler before the write goes on
        return close()

    monkeypatch.setattr(runner.log, "close", close_with_a_signal)
    before = signal.getsignal(signum)
    stats = runner.run()
    assert signal.getsignal(signum) is before  # handlers restored after the files
    assert stats["stop"]["reason"] == "completed" and stats["stop"]["signals_while_finishing"] == [name]
    assert json.loads(stats_path.read_text())["stop"]["signals_while_finishing"] == [name]
    assert read_log(log, ["seq"])["seq"].size == 50


def test_a_signal_in_the_loop_then_one_while_finishing_keep_the_first(tmp_path, monkeypatch):
    class _Kill(FakeLaw):
        closed_loop, torque_limit = False, 5.0

        def __init__(self):
            self.k = 0

        def step(self, setpoint, measurement):
            self.k += 1
            if self.k == 10:
                os.kill(os.getpid(), signal.SIGINT)
            return setpoint

    runner = Runner(
        _Kill(), parse_setpoint("step:1", 1.0, 1e-3), LiveTwin(settle_s=0.0), log_path=tmp_path / "r.csv", rt_priority=0
    )
    close = runner.log.close
    monkeypatch.setattr(runner.log, "close", lambda: (os.kill(os.getpid(), signal.SIGTERM), close())[1])
    stats = runner.run()
    assert (stats["stop"]["reason"], stats["stop"]["exit_code"]) == ("sigint", EXIT_SIGINT)
    assert stats["stop"]["signals_while_finishing"] == ["sigterm"]


# -- outputs -------------------------------------------------------------------------------------
def test_a_failed_log_write_leaves_no_file(tmp_path, monkeypatch):
    path = tmp_path / "log.csv"
    log = RunLog(path)
    log.row(0.0, 0, 1.0, 0.5, 0.0, 0.2, 0, 10.0)

    def broken(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(runlog.np, "savetxt", broken)
    with pytest.raises(OSError, match="No space left"):
        log.close()
    assert list(tmp_path.iterdir()) == []  # no CSV, no sidecar, no temporary file


def test_the_sidecar_is_written_with_the_log(tmp_path):
    path = tmp_path / "log.csv"
    log = RunLog(path)
    log.row(0.0, 0, 1.0, 0.5, 0.0, 0.2, 0, 10.0)
    assert log.close() == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log.csv", "log.csv.units.json"]
    assert json.loads((tmp_path / "log.csv.units.json").read_text())["file"] == "log.csv"


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--log", "x.csv", "--stats-json", "x.csv.units.json"], "--stats-json x.csv.units.json is also --log's units"),
        (["--log", "sub/../x.csv", "--stats-json", "x.csv.units.json"], "is also --log's units sidecar"),
    ],
)
def test_colliding_outputs_are_refused(tmp_path, monkeypatch, capsys, extra, match):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub").mkdir()
    argv = ["run", "--open-loop", "--io", "twin", "--setpoint", "step:1", "--duration", "1", *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert match in err and err.count("\n") == 1
    assert [p.name for p in tmp_path.iterdir()] == ["sub"]


def test_the_stats_file_is_written_by_the_run_under_its_handlers(tmp_path):
    # the statistics are the runner's to write (then the CLI only prints): nothing is left
    # for a signal after the handlers are gone
    stats_path = tmp_path / "s.json"
    Runner(
        OpenLoop(5.0, 1e-3),
        parse_setpoint("step:1", 0.02, 1e-3),
        LiveTwin(settle_s=0.0),
        stats_path=stats_path,
        rt_priority=0,
    ).run()
    assert json.loads(stats_path.read_text())["counts"]["samples"] == 20
