"""NearestIndex (open3d's nanoflann) against scipy's cKDTree, the reference it replaced: bit-equal."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from svrbench.metrics import NearestIndex, nn_distances


def _sphere(n, r, seed):
    x = np.random.default_rng(seed).normal(size=(n, 3))
    return r * x / np.linalg.norm(x, axis=1, keepdims=True)


@pytest.mark.parametrize("queries", [
    lambda: np.random.default_rng(1).uniform(-1, 1, (5000, 3)),  # inside and outside the sphere
    lambda: _sphere(5000, 3.0, 2),  # far from every indexed point: the cKDTree's slow case
    lambda: _sphere(5000, 1.0, 3) + 1e-7,  # almost on the points
])
def test_distances_and_indices_equal_ckdtree(queries):
    pts = _sphere(4000, 1.0, 0)
    q = queries()
    d, i = NearestIndex(pts).query(q)
    d_ref, i_ref = cKDTree(pts).query(q, k=1)
    assert d.dtype == np.float64 and i.dtype == np.int64
    assert np.array_equal(d, d_ref)
    assert np.array_equal(i, i_ref)


def test_duplicates_give_the_same_distance_and_point():
    pts = np.repeat(np.random.default_rng(4).uniform(size=(50, 3)), 3, axis=0)
    q = np.random.default_rng(5).uniform(size=(300, 3))
    d, i = NearestIndex(pts).query(q)
    d_ref, i_ref = cKDTree(pts).query(q, k=1)
    assert np.array_equal(d, d_ref)
    assert np.array_equal(pts[i], pts[i_ref])  # a tie may pick another copy of the same point


def test_empty_query_and_single_point():
    idx = NearestIndex(np.array([[1.0, 2.0, 3.0]]))
    d, i = idx.query(np.zeros((0, 3)))
    assert d.shape == (0,) and i.shape == (0,)
    assert idx.distances(np.zeros((1, 3)))[0] == pytest.approx(np.sqrt(14.0), rel=1e-15)


def test_nn_distances_both_directions_equal_ckdtree():
    a, b = _sphere(3000, 1.0, 6), _sphere(2000, 1.3, 7) + [0.2, 0, 0]
    nn = nn_distances(a, b)
    assert np.array_equal(nn.d_pred_to_gt, cKDTree(b).query(a)[0])
    assert np.array_equal(nn.d_gt_to_pred, cKDTree(a).query(b)[0])
    assert np.array_equal(nn.idx_gt_to_pred, cKDTree(a).query(b)[1])
