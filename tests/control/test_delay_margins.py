"""Delay-mismatch margins (rdht.control.analysis): the chunked outward search equals one test of
the whole range, and a long delay needs no huge allocation."""

import pytest

from rdht.control.controller import TorqueController
from rdht.model.plant import PlantModel


@pytest.mark.parametrize("delay_s", [3.25e-3, 0.0, 12e-3])
def test_delay_margins_in_chunks_equal_the_whole_range_test(monkeypatch, delay_s):
    """The chunked outward search finds the same first unstable grid point as one test of the
    whole range did (that one needed 6 GB and minutes for a 1 s delay, a MemoryError at 9 s)."""
    from rdht.control import analysis

    ctl = TorqueController.design(PlantModel(32.02, 0.0831, delay_s), 25.0, 0.7071, dt=1e-3)
    chunked = analysis.delay_mismatch_margins(ctl, search_s=20e-3)
    monkeypatch.setattr(analysis, "_DELAY_CHUNK", 10**9)  # the former single test
    assert analysis.delay_mismatch_margins(ctl, search_s=20e-3) == chunked


def test_delay_margins_of_a_long_delay_are_not_a_memory_error():
    """rdht tune --delay-ms 9000 (the delay line holds 10,000 samples) died in a 121 GiB allocation
    in delay_mismatch_margins, called with search_s = 4 x the delay."""
    from rdht.control import analysis

    ctl = TorqueController.design(PlantModel(32.0, 0.08, 1.0), 25.0, 0.7071, dt=1e-3)
    m = analysis.delay_mismatch_margins(ctl, search_s=4.0)
    # a margin of the order of the delay-free loop's (~10-15 ms at 25 Hz), found well inside the search
    assert 1e-3 < m.plus_s < 0.1 and -0.1 < m.minus_s < -1e-3
