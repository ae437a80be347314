"""One Robustness for every path: the controller's report (analysis.robustness), a structure's
(structures.robustness) and the structures' comparison all compute it on the loop's
polynomials (rdht.control.margins), and agree where they ask the same question."""

from __future__ import annotations

import pytest

from rdht._validate import InputError
from rdht.control import analysis, margins, structures
from rdht.control.controller import TorqueController
from rdht.model.plant import PlantModel

PLANT = PlantModel(32.02, 0.0831, 3.25e-3)


@pytest.fixture(scope="module")
def ctl():
    return TorqueController.design(PLANT, 25.0, 0.7071, structure="filtered_smith", design_only=True)


def test_the_controller_and_the_structure_report_the_same_robustness(ctl):
    search_s = 20e-3
    a = analysis.robustness(ctl, search_s=search_s)
    s = structures.robustness(ctl.pid, ctl.config.error_filter, PLANT, search_s=PLANT.delay_s + search_s)
    assert type(a) is type(s) is margins.Robustness
    # the same scan of the same loop: equal to the last bit
    assert a.delay == s.delay
    assert a.stable_with_freq_error == s.stable_with_freq_error
    assert a.delay_min_s == s.delay_min_s == max(PLANT.delay_s + a.delay.minus_s, 0.0)
    assert a.delay_max_s == s.delay_max_s == PLANT.delay_s + a.delay.plus_s
    assert (a.stable_freq_minus_10, a.stable_freq_plus_10) == a.stable_with_freq_error


def test_the_surviving_delays_are_stable_and_one_step_beyond_is_not(ctl):
    rob = analysis.robustness(ctl, search_s=20e-3, resolution_s=1e-6)
    loop = margins.design_loop(ctl.pid, ctl.config.error_filter, PLANT)
    dt = ctl.dt
    for tau in (rob.delay_min_s, PLANT.delay_s, rob.delay_max_s):
        assert margins.is_stable(loop, margins.with_delay(PLANT, tau), dt)
    if not rob.delay_max_searched:
        # the bisection stops within 1 us of the edge: 2 us beyond it the loop is unstable
        assert not margins.is_stable(loop, margins.with_delay(PLANT, rob.delay_max_s + 2e-6), dt)


def test_an_error_that_was_not_tested_is_refused(ctl):
    rob = analysis.robustness(ctl, freq_errors=(-0.2,), search_s=5e-3)
    with pytest.raises(InputError, match=r"freq_error 0.1 was not tested \(tested: \(-0.2,\)\)"):
        _ = rob.stable_freq_plus_10
    assert rob.stable_with(-0.2) == rob.stable_with_freq_error[0]
