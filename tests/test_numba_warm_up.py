"""The suite's numba warm-up (tests/conftest.py): a compilation, or a process start, in a test
process waits for the warm-up's marker, and numba's dispatcher and subprocess are as before once
it exists."""

import subprocess
import sys
import threading

import conftest
import numpy as np
from numba import njit
from numba.core.dispatcher import Dispatcher


@njit(cache=False)
def _first_call(x):
    return x + 1.0


def test_a_compilation_waits_for_the_warm_up_and_then_numba_is_as_before(tmp_path):
    # a call through numba first: past any gate of this session's own warm-up, so that the one
    # made here is the only one
    assert _first_call(1.0) == 2.0
    before = vars(Dispatcher).get("_compile_for_args"), vars(subprocess.Popen)["__init__"]

    @njit(cache=False)
    def twice(a):
        return 2.0 * a

    marker = tmp_path / "done"
    gate = conftest._CompileGate(str(marker))
    out, done = {}, [threading.Event(), threading.Event()]

    def call():
        out["compiled"] = twice(np.arange(3.0))
        done[0].set()

    def start():
        out["process"] = subprocess.run([sys.executable, "-c", "print(6 * 7)"], capture_output=True, text=True).stdout
        done[1].set()

    threads = [threading.Thread(target=call, daemon=True), threading.Thread(target=start, daemon=True)]
    for thread in threads:
        thread.start()
    # held back (an open gate would have compiled and run it well within the wait, and started
    # the process: a failure here is a gate that lets one through; a slow machine can only hide it)
    try:
        assert not done[0].wait(0.5) and not done[1].is_set()
    finally:  # the gate is this process's: a failed check must not leave it shut
        marker.touch()
    assert done[0].wait(60.0) and done[1].wait(60.0)
    for thread in threads:
        thread.join()
    np.testing.assert_array_equal(out["compiled"], [0.0, 2.0, 4.0])
    assert out["process"] == "42\n"
    # numba's and subprocess's own methods again
    assert (vars(Dispatcher).get("_compile_for_args"), vars(subprocess.Popen)["__init__"]) == before
    gate.wait()  # a second wait returns at once
    assert twice(1.5) == 3.0
