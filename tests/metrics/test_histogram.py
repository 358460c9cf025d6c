"""Distance histograms (issue 9, item 9): F-scores at any grid edge equal the direct computation."""

import json

import numpy as np
import pytest

from svrbench.metrics import fscore
from svrbench.metrics.chamfer import NNResult
from svrbench.metrics.histogram import edges, fscore_at, summarize


def _nn(dp, dg):
    z = np.zeros(1, np.int64)
    return NNResult(np.asarray(dp, float), np.asarray(dg, float), z, z)


@pytest.mark.parametrize("op,on", [("<=", "distance"), ("<", "distance"), ("<=", "squared"), ("<", "squared")])
def test_fscore_from_histogram_at_an_edge_equals_direct(op, on):
    rng = np.random.default_rng(0)
    dp = rng.lognormal(np.log(0.02), 1.0, 20000)
    dg = rng.lognormal(np.log(0.03), 1.2, 15000)
    ties = [0.01, 0.05, 0.1] if on == "distance" else [0.002, 0.0025]
    dp[:300] = np.repeat(ties, 100) if on == "distance" else np.sqrt(np.repeat(ties, 150))  # exactly on edges
    summary = summarize(dp, dg, op, on)
    thresholds = [0.005, 0.01, 0.015, 0.02, 0.05, 0.1, 0.2, 0.5] if on == "distance" else [0.0005, 0.002, 0.0025]
    direct = fscore(_nn(dp, dg), thresholds, op=op, on=on)
    for t in thresholds:
        cp = fscore_at(summary, t)
        assert cp.exact and cp.threshold == t
        assert (cp.precision, cp.recall, cp.fscore) == (direct[t].precision, direct[t].recall, direct[t].fscore)


def test_off_edge_threshold_uses_the_edge_below_and_says_so():
    dp = dg = np.array([0.0123, 0.0126, 0.5])
    s = summarize(dp, dg)
    cp = fscore_at(s, 0.0125)  # not an edge: 0.012 is used, where nothing is within
    assert not cp.exact and cp.threshold == 0.012 and cp.fscore == 0.0
    assert fscore_at(s, 0.013).fscore == pytest.approx(200 / 3)  # 0.013 is an edge
    assert fscore_at(s, 1e-9).fscore == 0.0 and fscore_at(s, 1e6).fscore == 100.0


def test_summary_is_a_few_kilobytes_and_the_grid_is_decimal():
    rng = np.random.default_rng(1)
    s = summarize(rng.random(100_000) * 0.3, rng.random(100_000) * 0.3)
    assert len(json.dumps(s)) < 8000
    e = edges()
    assert len(e) == 720 and e[0] == 1e-6 and 0.05 in e and 0.015 in e and 0.3 in e and all(np.diff(e) > 0)
