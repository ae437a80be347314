"""The suite's numba warm-up (tests/conftest.py): a compilation in a test process waits for the
warm-up's marker, and numba's dispatcher is as before once it exists."""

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
    before = vars(Dispatcher).get("_compile_for_args")

    @njit(cache=False)
    def twice(a):
        return 2.0 * a

    marker = tmp_path / "done"
    gate = conftest._CompileGate(str(marker))
    out, done = [], threading.Event()

    def call():
        out.append(twice(np.arange(3.0)))
        done.set()

    thread = threading.Thread(target=call, daemon=True)
    thread.start()
    # held back (an open gate would have compiled and run it well within the wait: a failure
    # here is a gate that lets the compilation through; a slow machine can only hide one)
    assert not done.wait(0.5)
    marker.touch()
    assert done.wait(60.0)
    thread.join()
    np.testing.assert_array_equal(out[0], [0.0, 2.0, 4.0])
    assert vars(Dispatcher).get("_compile_for_args") is before  # numba's own method again
    gate.wait()  # a second wait returns at once
    assert twice(1.5) == 3.0
