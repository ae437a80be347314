"""rdht run --adapt's control law: the 1 ms path records and installs what the estimator posts
(the estimator process beside the loop, end to end: tests/run/test_run_adapt.py)."""

import numpy as np
import pytest

from rdht._validate import InputError
from rdht.control import adaptive as A
from rdht.control import equations as eq
from rdht.control.controller import TorqueController
from rdht.model.plant import PlantModel
from rdht.run import adaptation as RA

PLANT = PlantModel(32.77, 0.089, 3.086e-3)


@pytest.fixture
def ctl_path(tmp_path):
    p = tmp_path / "ctl.json"
    TorqueController.design(PLANT, 25.0, 0.7071).save(p)
    return str(p)


def test_the_fast_path_adds_the_dither_and_records_what_it_did(ctl_path):
    law = RA.AdaptiveLaw(ctl_path, RA.check_adapt_args(2.0, 0.1))
    law.attach()
    ref = A.AdaptiveController(TorqueController.load(ctl_path), PLANT.delay_s + 0.02)
    d = A.dither(0.1, 1e-3)
    rng = np.random.default_rng(0)
    sp, y = rng.standard_normal(1500), rng.standard_normal(1500)
    try:
        u = [law.step(float(a), float(b)) for a, b in zip(sp, y, strict=True)]
        expect = [ref.step(float(a + d[k % d.size]), float(b)) for k, (a, b) in enumerate(zip(sp, y, strict=True))]
        assert u == expect
        n = law.n_ring
        buf = law._buf
        np.testing.assert_array_equal(buf[:1500], sp + np.resize(d, 1500))
        np.testing.assert_array_equal(buf[n : n + 1500], u)
        np.testing.assert_array_equal(buf[2 * n : 2 * n + 1500], y)
    finally:
        law.stop()


def test_a_posted_design_is_installed_between_two_samples_as_install_does(ctl_path):
    law = RA.AdaptiveLaw(ctl_path, RA.check_adapt_args(2.0, 0.0))
    law.attach()
    ref = A.AdaptiveController(TorqueController.load(ctl_path), PLANT.delay_s + 0.02)
    rng = np.random.default_rng(1)
    a, b = rng.standard_normal((200, 2)), rng.standard_normal((300, 2))
    try:
        assert [law.step(float(x), float(z)) for x, z in a] == [ref.step(float(x), float(z)) for x, z in a]
        new = PlantModel(28.0, 0.07, 5.0e-3, 1.05)
        coeffs, _ = ref.design_coefficients(new, 25.0)
        ref.install(new, 25.0)
        # what the estimator process does: the coefficients into the mailbox, then the sequence
        n = law.n_ring
        law._buf[3 * n + 1 + RA._NSTATUS :] = [coeffs[p] for p in eq.PARAMS]
        law._status()[RA._SEQ] += 1.0
        assert [law.step(float(x), float(z)) for x, z in b] == [ref.step(float(x), float(z)) for x, z in b]
        assert law._status()[RA._ACK] == law._status()[RA._SEQ]
        assert law.controller.coefficients == ref.coefficients
    finally:
        law.stop()


@pytest.mark.parametrize(
    ("window", "dither", "match"),
    [
        (0.1, 0.0, r"--adapt-window must lie in \[0.48, 60\] s"),
        (float("nan"), 0.0, "--adapt-window must be a positive number"),
        (2.0, 5.0, r"--adapt-dither must lie in \[0, 2\] Nm RMS"),
        (2.0, -0.1, "--adapt-dither must lie in"),
    ],
)
def test_bad_adapt_flags_are_one_sentence(window, dither, match):
    with pytest.raises(InputError, match=match):
        RA.check_adapt_args(window, dither)


def test_a_controller_without_a_target_is_refused_with_what_is_missing(tmp_path):
    from rdht.control.tuning import tune_discrete

    p = tmp_path / "bare.json"
    TorqueController(tune_discrete(PLANT, 25.0, 0.7071, 1e-3), model=PLANT).save(p)
    with pytest.raises(InputError, match="adaptation needs the design target"):
        RA.AdaptiveLaw(str(p), RA.check_adapt_args(2.0, 0.0))


def test_adapt_log_path():
    assert RA.adapt_log_path("runs/a.csv") == "runs/a.adapt.csv"
