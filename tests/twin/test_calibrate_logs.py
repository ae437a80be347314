"""rdht twin calibrate: the twin's parameters fitted back from logs the twin made with hidden
values, the undetermined ones named and left at their prior, non-convergence writing nothing."""

import contextlib
import io
import json

import numpy as np
import pytest

from rdht.cli import main
from rdht.twin import Bench, paper_bench, twinfile
from rdht.twin import fitlogs as F

HIDDEN = {
    "transmission.input_coulomb_friction_nm": 0.2,
    "transmission.input_side_stiffness_n_m": 4.0e5,
    "transmission.hose_friction_factor": 14.0,
}


@pytest.fixture(scope="module")
def hidden_logs():
    # two chirps (without the biased one) and 3 s per test: every parameter the full set
    # determines is still determined, each hidden value comes back within ~1 % (the bounds
    # below are 6 % and 3 %); each replay of the fit costs the logs' summed length
    truth = F.with_values(paper_bench(1.5), HIDDEN)
    return truth, F.run_tests(truth, seed=4, duration_s=3.0, chirps=F.CHIRP_CASES[:2], noise=False)


def _first(logs, kind):
    return next(lg for lg in logs if lg.kind == kind)


@pytest.fixture(scope="module")
def written(tmp_path_factory, hidden_logs):
    """The hidden logs as a bench writes them, calibrated once through the command line (the
    costly part of this file): the twin file it wrote and what it printed."""
    folder = tmp_path_factory.mktemp("calibrate")
    args = []
    for lg in hidden_logs[1]:
        path = folder / f"{lg.path.replace(' ', '_')}.csv"
        F.write_test_log(lg, path)
        args.append(f"{lg.kind}:{path}" if lg.kind != "chirp" else str(path))
    out = folder / "twin.json"
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        code = main(["twin", "calibrate", *args, "--out", str(out)])
    return code, out, text.getvalue()


def test_noise_free_logs_give_the_hidden_values_back(hidden_logs, written):
    truth, _ = hidden_logs
    _, out, _ = written
    record = json.loads(out.read_text())["calibration"]
    estimates = {k: (e["value"], e["standard_error"]) for k, e in record["estimates"].items()}
    for name, value in HIDDEN.items():
        # noise-free logs of the same model: only the fit's tolerances (0.1 % steps) and the
        # valley of the lags (current loop, losses, delay trade off): 6 % bounds what it leaves
        assert estimates[name][0] == pytest.approx(value, rel=0.06), name
    # the static stiffness (the sum of the series compliances) is sharper than each compliance
    k_fit = twinfile.load(out).transmission.static_stiffness_nm_per_rad
    assert k_fit == pytest.approx(truth.transmission.static_stiffness_nm_per_rad, rel=0.005)
    # every fitted value has a finite standard error; the rest are named with a note
    assert all(np.isfinite(se) and se >= 0 for _, se in estimates.values())
    assert set(F.NOT_SEPARABLE) <= set(record["undetermined"])
    # noise-free logs: no sensor noise to estimate from second differences beyond quantisation
    assert estimates["sensors.pressure_noise_pa"][0] < 100.0


def test_a_parameter_no_log_informs_stays_at_its_prior(hidden_logs):
    chirps = [lg for lg in hidden_logs[1] if lg.kind == "chirp"][:1]
    cal = F.calibrate(chirps, paper_bench(1.5), max_steps=30)
    name = "transmission.output_viscous_friction_nm_s_rad"
    assert name in cal.undetermined and "needs a backdrive log" in cal.undetermined[name]
    assert F.get(cal.params, name) == F.get(paper_bench(1.5), name)
    for n in F.NOISE:
        assert n in cal.undetermined and F.get(cal.params, n) == F.get(paper_bench(1.5), n)


def test_calibrate_command_writes_a_twin_file_the_bench_reads(written):
    code, out, text = written
    assert code == 0
    assert "not determined" in text and "wrote" in text
    d = json.loads(out.read_text())
    assert d["format"] == "rdht-twin" and set(d["calibration"]["estimates"]) >= set(HIDDEN)
    bench = Bench.from_file(out)
    assert bench.params.transmission.hose_friction_factor == pytest.approx(14.0, rel=0.03)
    # the file holds exactly the parameters the calibration returned
    assert twinfile.load(out) == bench.params


def test_non_convergence_says_so_and_writes_nothing(tmp_path, hidden_logs, capsys):
    lg = _first(hidden_logs[1], "chirp")
    path = tmp_path / "c.csv"
    F.write_test_log(lg, path)
    out = tmp_path / "twin.json"
    assert main(["twin", "calibrate", str(path), "--out", str(out), "--max-steps", "2"]) == 2
    err = capsys.readouterr().err
    assert "did not converge in 2 steps" in err and "nothing was written" in err and err.count("\n") == 1
    assert not out.exists()


def test_bad_logs_are_refused_in_one_sentence(tmp_path, hidden_logs, capsys):
    lg = _first(hidden_logs[1], "backdrive")  # it has T_d and T_o, no theta_m
    path = tmp_path / "b.csv"
    F.write_test_log(lg, path)
    assert main(["twin", "calibrate", f"static:{path}", "--out", str(tmp_path / "t.json")]) == 2
    assert "no column 'theta_m'" in capsys.readouterr().err
    slow = F.TestLog("chirp", "slow", dict(lg.columns), 2e-3)
    with pytest.raises(F.CalibrationError, match="sampled every 0.002 s, the twin every 0.001 s"):
        F.calibrate([slow])
    with pytest.raises(F.CalibrationError, match="at least one log"):
        F.calibrate([])
    chirp = _first(hidden_logs[1], "chirp")
    with pytest.raises(F.CalibrationError, match="a static log's command must be slow"):
        F.calibrate([F.TestLog("static", "mislabelled", dict(chirp.columns, theta_m=chirp.columns["T_p"]), 1e-3)])
    still = dict(lg.columns, theta_o=np.zeros(lg.n))
    with pytest.raises(F.CalibrationError, match="a backdrive log's link must move"):
        F.calibrate([F.TestLog("backdrive", "still", still, 1e-3)])
    static = _first(hidden_logs[1], "static")
    with pytest.raises(F.CalibrationError, match="a chirp log's command must sweep"):
        F.calibrate([F.TestLog("chirp", "slow", dict(static.columns), 1e-3)])
    assert F.parse_log_argument("static:a.csv") == ("static", "a.csv")
    assert F.parse_log_argument("a.csv") == ("chirp", "a.csv")
    assert F.parse_log_argument("C:/x.csv") == ("chirp", "C:/x.csv")


def _fit_at(x, cost):
    """A stand-in for scipy's OptimizeResult: the scaled parameters and the cost (half the sum of squares)."""
    return type("Fit", (), {"x": np.array(x, dtype=float), "cost": cost})()


def test_two_fits_of_the_same_misfit_far_apart_name_the_parameters_the_logs_do_not_single_out():
    """The second start's fit (from the chirps' own fit) against the one from the prior: at the
    same misfit (within 9 residual variances of the sum of squares), a parameter more than 3
    standard errors apart is reported, with the other fit's value; a parameter the two agree on,
    or a worse fit (a false minimum, however far), flags nothing."""
    x0, se, s2 = np.array([2.0, 10.0]), np.array([0.1, 0.1]), 1.0
    best = _fit_at([1.0, 1.0], cost=100.0)
    # 4 SE apart on the first parameter (0.4 of a value 2.0), 0.5 SE on the second
    same = _fit_at([1.2, 1.005], cost=100.0 + 4.4)  # sums of squares 8.8 apart: the same misfit
    assert F._split_by_fits([best, same], best, s2, x0, se) == {0: pytest.approx(2.4)}
    worse = _fit_at([1.2, 1.5], cost=100.0 + 4.6)  # 9.2 apart: the other fit is a false minimum
    assert F._split_by_fits([best, worse], best, s2, x0, se) == {}
    assert F._split_by_fits([best], best, s2, x0, se) == {}  # one start only (chirps alone)
    close = _fit_at([1.1, 1.0], cost=100.0)  # 2 SE apart: within the 3 SE
    assert F._split_by_fits([best, close], best, s2, x0, se) == {}
