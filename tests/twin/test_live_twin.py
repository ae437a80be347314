"""The per-sample twin (rdht.twin.live) is the batch bench, tick by tick."""

import numpy as np
import pytest

from rdht.ident.excitation import chirp
from rdht.twin.bench import Bench, clamped
from rdht.twin.live import LiveTwin
from rdht.twin.params import paper_bench


def test_live_twin_is_the_bench_tick_by_tick():
    # same physics, same seeded sensor errors and noise stream: equal to the last bit
    u = chirp(0, 100, 0.6, 0.5).value
    ref = Bench(paper_bench(1.5), seed=4).run(clamped(), commands=u)
    twin = LiveTwin(paper_bench(1.5), seed=4)
    y = np.array([twin.tick(c) for c in u])
    np.testing.assert_array_equal(y[:, 0], ref["T_p"])
    np.testing.assert_array_equal(y[:, 1], ref["T_o"])
    with pytest.raises(ValueError, match="settle_s must be a finite number >= 0"):
        LiveTwin(settle_s=-1.0)
