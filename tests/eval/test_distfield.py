"""The coarse alignment score's nearest-point field (bench/eval/_distfield.py) and the GT side shared
across predictions (eval.gtcache.memo): bounds against exact nearest neighbours, truncation, reuse."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from svrbench.bench.eval import gtcache
from svrbench.bench.eval import icp as ops
from svrbench.bench.eval._distfield import NearestField
from svrbench.bench.eval.align import AlignSettings, align
from conftest import make_asym_mesh


def _cloud(n=3000, seed=0):
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(n, 3))
    return p / np.linalg.norm(p, axis=1, keepdims=True) * rng.uniform(0.3, 0.5, (n, 1))


@pytest.mark.parametrize("tau", [0.05, 0.1, 0.3])
def test_field_is_an_upper_bound_within_its_stated_error(tau):
    pts = _cloud()
    f = NearestField(pts, tau)
    q = np.random.default_rng(1).uniform(-0.7, 0.7, (20000, 3))
    exact = np.minimum(cKDTree(pts).query(q)[0], tau)
    d = f.distances(q)
    assert np.all(d >= exact - 1e-12)  # the distance to a point of the set, never below the true one
    assert np.all(d <= exact + 2 * np.sqrt(3) * f.h + 1e-12)
    assert np.mean(np.abs(d - exact)) < f.h  # typically far inside the bound
    assert np.all(d <= tau)


def test_queries_far_away_or_outside_the_grid_are_tau():
    pts = _cloud()
    f = NearestField(pts, 0.1)
    far = np.array([[5.0, 0, 0], [0, -3.0, 0], [0.0, 0.0, 0.61]])
    assert np.all(f.distances(far) == 0.1)


class _CountingIndex:
    """A NearestIndex stand-in over cKDTree that counts the queries it is asked."""

    def __init__(self, pts):
        self.tree, self.asked = cKDTree(pts), 0

    def distances(self, q):
        self.asked += len(q)
        return self.tree.query(q)[0]


@pytest.mark.parametrize("scale", [1.0, 0.7, 1.6])
def test_within_classifies_exactly_as_the_exact_index_and_asks_it_only_near_the_radius(scale):
    pts = _cloud()
    f = NearestField(pts, 0.1 / min(scale, 1.0))
    q = np.concatenate([np.random.default_rng(2).uniform(-0.8, 0.8, (20000, 3)),  # far, near, off the grid
                        pts[:500] + np.random.default_rng(3).normal(scale=0.03, size=(500, 3)), [[9.0, 0, 0]]])
    index = _CountingIndex(pts)
    got = f.within(q, 0.05, index, scale)
    want = cKDTree(pts).query(q)[0] * scale <= 0.05
    assert np.array_equal(got, want)
    assert 0 < index.asked < 0.5 * len(q)  # the field decides most points
    with pytest.raises(ValueError, match="reach"):
        f.within(q, 0.2 * scale, index, scale)


def test_coarse_scores_refuse_a_field_truncated_below_the_score():
    pts = _cloud()
    m = np.stack([ops.yaw_matrix(0.5, 0.0, False, np.zeros(3), np.zeros(3))])
    gf, pf = NearestField(pts, 0.1), NearestField(pts, 0.1)  # pred field needs 0.1 / 0.5 = 0.2
    with pytest.raises(ValueError, match="truncation"):
        ops.coarse_scores(m, pts[:100], pts[:100], pf, gf, 0.1)
    ok = ops.coarse_scores(m, pts[:100], pts[:100], NearestField(pts, 0.2), gf, 0.1)
    assert np.isfinite(ok).all()


def test_the_gt_side_is_built_once_and_changes_nothing(monkeypatch):
    import trimesh

    gt = np.asarray(trimesh.sample.sample_surface(make_asym_mesh(), 6000, seed=0)[0], dtype=np.float64)
    gt = (gt - gt.mean(0)) / np.ptp(gt, 0).max()
    rot = ops.yaw_matrix(1.1, 40.0, False, np.zeros(3), np.zeros(3))
    preds = [ops.transform(np.linalg.inv(rot), gt) + 0.002 * np.random.default_rng(i).normal(size=gt.shape)
             for i in range(2)]
    s = AlignSettings(final_points=4000, medium_points=2000)
    monkeypatch.setenv(gtcache.ENV, "memory")
    gtcache.clear()
    shared = [align(p, gt, s).matrix for p in preds]
    # the GT side and the full GT's index, each built for the first prediction only
    assert gtcache.STATS["memo_misses"] == 2 and gtcache.STATS["memo_hits"] == 2
    gtcache.nn_index(gt)  # the distance metrics' index of these points is that same one
    assert gtcache.STATS["memo_misses"] == 2 and gtcache.STATS["memo_hits"] == 3
    monkeypatch.setenv(gtcache.ENV, "0")
    alone = [align(p, gt, s).matrix for p in preds]
    for a, b in zip(shared, alone):
        assert np.array_equal(a, b)
    assert np.allclose(shared[0], rot, atol=0.02)  # and it recovered the transform


def test_a_field_rebuilt_from_its_state_answers_identically():
    pts = _cloud()
    f = NearestField(pts, 0.1, 48)
    g = NearestField(pts, 0.1, 48, state=f.state())
    q = np.random.default_rng(3).uniform(-0.7, 0.7, (5000, 3))
    assert all(np.array_equal(a, b) for a, b in zip(f.nearest(q), g.nearest(q)))
    with pytest.raises(ValueError, match="does not fit"):
        NearestField(pts[:100], 0.1, 48, state=f.state())  # indices beyond the points: refused


def test_the_gt_side_on_disk_is_reused_by_another_process_and_a_broken_file_is_rebuilt(monkeypatch, tmp_path):
    import trimesh

    gt = np.asarray(trimesh.sample.sample_surface(make_asym_mesh(), 5000, seed=0)[0], dtype=np.float64)
    gt = (gt - gt.mean(0)) / np.ptp(gt, 0).max()
    pred = ops.transform(np.linalg.inv(ops.yaw_matrix(0.9, 100.0, False, np.zeros(3), np.zeros(3))), gt)
    s = AlignSettings(final_points=3000, medium_points=1500)
    monkeypatch.setenv("SVRBENCH_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv(gtcache.ENV, "disk")
    gtcache.clear()
    first = align(pred, gt, s).matrix
    (path,) = (tmp_path / "cache" / "gt_align").glob("*.npz")
    assert gtcache.STATS["arrays_computed"] == 1 and gtcache.STATS["arrays_disk"] == 0
    gtcache.clear()  # a new process: nothing in memory, the file on disk
    assert np.array_equal(align(pred, gt, s).matrix, first)
    assert gtcache.STATS["arrays_disk"] == 1 and gtcache.STATS["arrays_computed"] == 0
    path.write_bytes(path.read_bytes()[:100])  # truncated: a miss, rebuilt and rewritten
    gtcache.clear()
    assert np.array_equal(align(pred, gt, s).matrix, first)
    assert gtcache.STATS["arrays_computed"] == 1 and path.stat().st_size > 100
    monkeypatch.setenv(gtcache.ENV, "0")
    assert np.array_equal(align(pred, gt, s).matrix, first)  # the same as computing it
