"""Latency statistics (rdht.run.stats): percentiles and the histogram's, to its resolution."""

import math

import numpy as np

from rdht.run.stats import Histogram, percentiles


def test_percentiles():
    p = percentiles([1.0, 2.0, math.nan, 3.0, 4.0])
    assert p["p50"] == 2.5 and p["max"] == 4.0
    assert percentiles([math.nan]) is None


def test_histogram_percentiles_match_numpy_to_its_resolution():
    x = np.random.default_rng(1).lognormal(3.0, 0.8, 20000)  # a latency-like tail, us
    x[5] = 25000.0  # beyond the range: last bin, exact max
    h = Histogram(resolution_us=0.1, range_us=20000.0)
    for v in x:
        h.add(float(v))
    p = h.percentiles()
    ref = np.percentile(x, [50, 99, 99.9])
    # one bin (0.1 us) plus the gap between neighbouring order statistics at p99.9
    np.testing.assert_allclose([p["p50"], p["p99"], p["p99.9"]], ref, rtol=0.01, atol=0.1)
    assert p["max"] == 25000.0 and Histogram().percentiles() is None
