"""Truncated nearest-point distances from a voxel grid: the fast path of the coarse alignment score.

:class:`NearestField` indexes points P (N,3) on a grid of spacing ``h`` over P's bounding box grown by
``tau``: the Euclidean distance transform of the occupied voxels gives every voxel the occupied voxel
nearest to it, and each occupied voxel keeps the point of P nearest to its centre. ``distances(q)``
is ``min(|q - p|, tau)`` for that point p of q's voxel. It is the distance to a point of P, so never
below the true nearest-point distance d, and at most ``d + 2·sqrt(3)·h`` (typically within h/2 of it);
the score ranks candidate alignments (the ICP that follows uses exact nearest neighbours).
Building costs one EDT of at most ``MAX_CELLS`` voxels a side; a query is a few array operations.
"""

from __future__ import annotations

import numpy as np

MAX_CELLS = 64  # voxels along the longest side of the grid
MIN_CELLS_PER_TAU = 8  # the grid is never finer than tau / 8


class NearestField:
    """Nearest-point lookups for ``points`` (N,3) float64, truncated at ``tau`` (same units)."""

    def __init__(self, points: np.ndarray, tau: float):
        from scipy import ndimage

        p = np.asarray(points, dtype=np.float64)
        self.tau = float(tau)
        lo, hi = p.min(0) - self.tau, p.max(0) + self.tau
        h = max(float((hi - lo).max()) / MAX_CELLS, self.tau / MIN_CELLS_PER_TAU)
        self.h, self.origin = h, lo
        self.shape = tuple(int(v) for v in np.floor((hi - lo) / h).astype(np.int64) + 1)
        cell = self._cells(p)
        flat = np.ravel_multi_index(cell.T, self.shape)
        centre = lo + (cell + 0.5) * h
        # per occupied voxel, the point nearest to its centre: sort by (voxel, distance to centre)
        order = np.lexsort((np.einsum("ij,ij->i", p - centre, p - centre), flat))
        first = np.ones(len(order), dtype=bool)
        first[1:] = flat[order[1:]] != flat[order[:-1]]
        rep = np.full(int(np.prod(self.shape)), -1, dtype=np.int64)
        rep[flat[order[first]]] = order[first]
        empty = (rep < 0).reshape(self.shape)
        near = ndimage.distance_transform_edt(empty, return_distances=False, return_indices=True)
        self._rep = rep[np.ravel_multi_index(tuple(near.reshape(3, -1)), self.shape)]
        self._points = p

    def _cells(self, q: np.ndarray) -> np.ndarray:
        return np.clip(np.floor((q - self.origin) / self.h).astype(np.int64), 0, np.array(self.shape) - 1)

    def distances(self, q: np.ndarray) -> np.ndarray:
        """(M,) ``min(|q_i - p|, tau)`` for the indexed point p of each query's voxel; queries outside
        the grid (farther than ``tau`` from every point) get ``tau``."""
        q = np.asarray(q, dtype=np.float64).reshape(-1, 3)
        rel = (q - self.origin) / self.h
        inside = np.all((rel >= 0) & (rel < np.array(self.shape)), axis=1)
        cell = np.clip(np.floor(rel).astype(np.int64), 0, np.array(self.shape) - 1)
        flat = (cell[:, 0] * self.shape[1] + cell[:, 1]) * self.shape[2] + cell[:, 2]
        diff = q - self._points[self._rep[flat]]
        d = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        return np.where(inside, np.minimum(d, self.tau), self.tau)
