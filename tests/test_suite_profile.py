"""benchmarks/suite_profile.py's reading of py-spy's raw samples (the profile itself runs the
whole suite, so it is a benchmark, not a test)."""

import importlib.util
import pathlib

import pytest

_PATH = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "suite_profile.py"
_SPEC = importlib.util.spec_from_file_location("suite_profile", _PATH)
SP = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(SP)

CTL = 'process 10:"python -m pytest"'
WORKER = 'process 11:"/venv/bin/python -u -c import sys;exec(eval(sys.stdin.readline()))"'
WARM = 'process 12:"/venv/bin/python -c \nimport numpy as np\nfrom rdht.control import analysis\nanalysis.simulate_loop(ctl, plant, np.ones(50))\n"'
RAW = "\n".join(
    [
        f"{CTL};main (pytest/__main__.py:9) 3",
        # a worker's test calling compiled code for the first time, then importing, then running
        f"{CTL};{WORKER};serve (execnet/gateway_base.py:1806);test_a (test_twin.py:12);run (rdht/twin/physics.py:825);"
        "_compile_for_args (numba/core/dispatcher.py:400) 8",
        f"{CTL};{WORKER};serve (execnet/gateway_base.py:1806);test_a (test_twin.py:12);_find_and_load (<frozen importlib._bootstrap>:1176) 2",
        f"{CTL};{WORKER};serve (execnet/gateway_base.py:1806);test_b (test_plots_save.py:30);draw (matplotlib/figure.py:3100) 4",
        f"{CTL};{WORKER};serve (execnet/gateway_base.py:1806);test_b (test_plots_save.py:30);fit (rdht/ident/fit.py:50) 6",
        # another thread of the same worker (no execnet loop below it): still the worker
        f"{CTL};{WORKER};handle (rdht/studio/server.py:135) 5",
        # the warm-up, whose command line holds newlines, and a console script a test started
        f"{CTL};{WARM};<module> (<string>:5);compile (numba/core/compiler.py:700) 20",
        f'{CTL};{WORKER};process 13:"/venv/bin/python -m rdht serve-twin --port 5";<module> (rdht/__main__.py:7) 7',
    ]
)


def test_records_split_at_process_heads_not_at_newlines_in_a_command():
    recs = SP.records(RAW)
    assert [n for _, n in recs] == [3, 8, 2, 4, 6, 5, 20, 7]
    assert any("simulate_loop" in f for f in recs[6][0])


def test_samples_are_summed_by_category_process_and_test_module():
    s = SP.summarise(SP.records(RAW), rate_hz=2.0)  # 2 samples per second: seconds = samples / 2
    assert s["total_s"] == pytest.approx(55 / 2)
    assert s["category_s"] == pytest.approx(
        {"numba (compiling, loading)": 14.0, "running": 10.5, "importing": 1.0, "matplotlib": 2.0}
    )
    procs = s["process_s"]
    assert procs["xdist worker"] == (pytest.approx(25 / 2), 1)  # its server thread included
    assert procs["numba warm-up"] == (pytest.approx(10.0), 1)
    assert procs["rdht serve-twin"] == (pytest.approx(3.5), 1)
    assert procs["pytest (controller)"] == (pytest.approx(1.5), 1)
    assert s["test_s"]["test_twin.py"] == (
        pytest.approx(5.0),
        pytest.approx({"numba (compiling, loading)": 4.0, "importing": 1.0}),
    )
    assert s["test_s"]["test_plots_save.py"][0] == pytest.approx(5.0)
    assert set(s["test_s"]) == {"test_twin.py", "test_plots_save.py"}  # the warm-up and the script: no module
