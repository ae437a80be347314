"""A signal that lands inside a C library's callback (ctypes, numba's compiler) raises there, and
the callback's caller swallows the exception: the run must still end as interrupted, with its one
line, and leave the old results whole."""

import ctypes
import os
import signal

import pytest

from rdht import _files
from rdht.paper import reproduce

CALLBACK = ctypes.CFUNCTYPE(None)


def _signal_inside_a_callback(signum):
    """Send ``signum`` to this process from inside a ctypes callback and return normally: the
    handler's exception is raised in the callback, where ctypes swallows it."""

    def body():
        os.kill(os.getpid(), signum)
        for _ in range(1000):  # the handler runs at the next bytecode boundaries, in here
            pass

    CALLBACK(body)()


@pytest.mark.parametrize("name", ["SIGINT", "SIGTERM"])
def test_a_swallowed_signal_is_raised_at_the_next_checkpoint_without_noise(name, capsys):
    signum = getattr(signal, name)
    restore = _files.end_signals_raise(("SIGINT", "SIGTERM", "SIGHUP"))
    try:
        _signal_inside_a_callback(signum)  # returns: the exception did not get out
        with pytest.raises(_files.Interrupted) as caught:
            _files.raise_if_interrupted()
        assert caught.value.signum == signum
    finally:
        restore()
    assert capsys.readouterr().err == ""  # the swallowed exception was not printed
    _files.raise_if_interrupted()  # restored: nothing is remembered any more
    assert signal.getsignal(signal.SIGTERM) is not None


def test_without_a_signal_the_checkpoint_does_nothing():
    restore = _files.end_signals_raise(("SIGTERM",))
    try:
        _files.raise_if_interrupted()
    finally:
        restore()


def test_reproduce_keeps_the_old_results_when_the_signal_was_swallowed(tmp_path, monkeypatch):
    out = tmp_path / "res"
    out.mkdir()
    (out / "metrics.json").write_text("from the old run")

    def experiments_that_swallow_it(cfg, progress):
        _signal_inside_a_callback(signal.SIGINT)
        return object()  # the checkpoint after the experiments must stop the run here

    monkeypatch.setattr(reproduce, "run_experiments", experiments_that_swallow_it)
    with pytest.raises(_files.Interrupted) as caught:
        reproduce.run(str(out), quick=True, progress=False)
    assert caught.value.signum == signal.SIGINT
    assert sorted(os.listdir(tmp_path)) == ["res"]  # the scratch folder is gone
    assert {p.name: p.read_text() for p in out.iterdir()} == {"metrics.json": "from the old run"}
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
