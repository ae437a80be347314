"""The output side's Dahl friction: the clamped static test stays converged at small
break-aways (no numerical ringing), so the break-away can be as small as fig. 7 needs."""

from dataclasses import replace

import numpy as np
import pytest

from rdht.twin import Bench, paper_bench
from rdht.twin.checks import clamped


def _static_run(break_away_rad: float, substeps: int):
    p = paper_bench(1.5)
    p = replace(p, transmission=replace(p.transmission, output_friction_break_away_rad=break_away_rad))
    p = replace(p, substeps=substeps)
    bench = Bench(p, seed=0, noise=False)
    t = np.arange(20000) * bench.dt
    cmd = 15.0 * np.sin(2 * np.pi * t / 20.0)
    return bench.run(clamped(bench.params), commands=cmd)


@pytest.mark.parametrize("break_away_rad", [0.001, 0.003])
def test_static_test_is_converged_at_small_output_break_away(break_away_rad):
    """The static test's slow 15 Nm sine, noise-free, at the default substeps and at four times
    as many: the Dahl update is exact in the displacement, so a break-away far below the
    output's 3 mrad of travel leaves the run converged. The two runs' pressures agree within
    0.01 bar (a quarter of the sensors' 0.04 bar accuracy, far below 'spikes of several bar'),
    their pressure-torque error within 5 mNm (0.025 % of the 20 Nm the accuracy is quoted of),
    and neither has a fast component above 0.01 bar (a 21-sample moving average's residual)."""
    base = paper_bench(1.5).substeps
    coarse, fine = _static_run(break_away_rad, base), _static_run(break_away_rad, 4 * base)
    np.testing.assert_allclose(coarse["p_A"], fine["p_A"], rtol=0, atol=1e3)
    err_c, err_f = coarse["T_p"] - coarse["T_o"], fine["T_p"] - fine["T_o"]
    np.testing.assert_allclose(err_c, err_f, rtol=0, atol=5e-3)
    for log in (coarse, fine):
        y = log["p_A"]
        fast = (y - np.convolve(y, np.ones(21) / 21, mode="same"))[50:-50]
        assert np.max(np.abs(fast)) < 1e3
