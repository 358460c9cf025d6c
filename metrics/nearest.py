"""Exact nearest neighbours in 3-D: the one index every distance in svrbench goes through.

:class:`NearestIndex` wraps open3d's nanoflann KD-tree (``open3d.core.nns``). Its distances and indices
equal scipy's ``cKDTree.query(k=1)`` bit for bit (both take the square root of the same float64 sum of
squared coordinate differences; tests compare them), and it is 2-20x faster on surface samples queried
from off the surface, where a cKDTree visits most of its leaves (a 100k-point prediction 0.1 away from a
thin GT: 4.8 s vs 0.25 s on one core). Equidistant points (duplicates) may be resolved to a different
index than cKDTree's; the distance is the same.
"""

from __future__ import annotations

import numpy as np

from svrbench.bench.core.threads import import_open3d


class NearestIndex:
    """Nearest-neighbour queries against ``points`` (N,3) float64, N >= 1, in their own units."""

    def __init__(self, points: np.ndarray):
        o3d = import_open3d()
        self.points = np.ascontiguousarray(points, dtype=np.float64)
        self._nns = o3d.core.nns.NearestNeighborSearch(o3d.core.Tensor.from_numpy(self.points))
        if not self._nns.knn_index():
            raise RuntimeError("open3d could not build a KD-tree index")

    def __len__(self) -> int:
        return len(self.points)

    def query(self, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(distances (M,) float64, indices (M,) int64) of each query's nearest indexed point."""
        o3d = import_open3d()
        q = np.ascontiguousarray(queries, dtype=np.float64).reshape(-1, 3)
        if len(q) == 0:
            return np.zeros(0), np.zeros(0, dtype=np.int64)
        idx, d2 = self._nns.knn_search(o3d.core.Tensor.from_numpy(q), 1)
        return np.sqrt(d2.numpy()[:, 0]), idx.numpy()[:, 0].astype(np.int64)

    def distances(self, queries: np.ndarray) -> np.ndarray:
        """(M,) nearest-point distances of ``queries`` (M,3)."""
        return self.query(queries)[0]
