"""Nearest-point lookups from a voxel grid: the correspondences and scores of the alignment search.

:class:`NearestField` indexes points P (N,3) on a grid of spacing ``h`` over P's bounding box grown by
``tau``: the Euclidean distance transform of the occupied voxels gives every voxel the occupied voxel
nearest to it, and each occupied voxel keeps the point of P nearest to its centre. ``nearest(q)`` is that
point of q's voxel (its index and its exact distance to q). It is a point of P, so its distance is never
below the true nearest-point distance d, and at most ``d + 2·sqrt(3)·h`` (typically within h/2 of it). A
query outside the grid is farther than ``tau`` from every point of P, and so is its answer (clamped to the
grid's border voxel), so ``distance <= tau`` holds exactly when the answer's own distance does.
Building costs one EDT of about ``cells`` voxels a side; a query is a few array operations (no tree walk),
so a batch of K candidate transforms x N points costs K·N lookups at ~0.1 µs each.
"""

from __future__ import annotations

import numpy as np

MAX_CELLS = 64  # default voxels along the longest side of the grid
MIN_CELLS_PER_TAU = 8  # the grid is never finer than tau / 8


class NearestField:
    """Nearest-point lookups for ``points`` (N,3) float64, valid to distance ``tau`` (same units), on a
    grid of about ``cells`` voxels along its longest side (never finer than ``tau / 8``); ``normals`` (N,3)
    (optional) travel with the points, for point-to-plane residuals."""

    def __init__(self, points: np.ndarray, tau: float, cells: int = MAX_CELLS, normals: np.ndarray | None = None,
                 state: dict | None = None):
        """``state``: the :meth:`state` of a field built earlier from the same points, tau and cells (a cache
        entry); nothing is rebuilt."""
        p = np.ascontiguousarray(points, dtype=np.float64)
        self.tau = float(tau)
        given = state is not None
        if not given:
            state = grid_state(p, self.tau, cells)
        self.h, self.origin = float(state["h"]), np.asarray(state["origin"], dtype=np.float64)
        self.shape = tuple(int(v) for v in state["shape"])
        self._rep = np.asarray(state["rep"], dtype=np.int32)
        if given and (self._rep.shape != (int(np.prod(self.shape)),)
                      or not 0 <= self._rep.min() <= self._rep.max() < len(p)):
            raise ValueError("NearestField: a state that does not fit the points")
        self.points = p
        self.normals = None if normals is None else np.ascontiguousarray(normals, dtype=np.float64)
        self._inv_h = 1.0 / self.h
        self._shift = self.origin * self._inv_h
        self._top = np.array(self.shape, dtype=np.float64) - 1.0
        self._strides = np.array([self.shape[1] * self.shape[2], self.shape[2], 1], dtype=np.float64)

    def state(self) -> dict[str, np.ndarray]:
        """The grid as arrays (``h``, ``origin``, ``shape``, ``rep``): with the same points and tau, the
        ``state`` argument that rebuilds this field without the distance transform."""
        return {"h": np.float64(self.h), "origin": self.origin, "shape": np.array(self.shape, dtype=np.int64),
                "rep": self._rep}

    def nearest(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(distances (...,), indices (...,) into :attr:`points`) of the field's point for each query
        ``q`` (..., 3); a distance above ``tau`` means no point of the set lies within ``tau``."""
        q = np.asarray(q, dtype=np.float64)
        rel = q * self._inv_h
        rel -= self._shift
        np.floor(rel, out=rel)
        np.maximum(rel, 0.0, out=rel)
        np.minimum(rel, self._top, out=rel)
        j = self._rep[(rel @ self._strides).astype(np.intp)]
        diff = self.points[j]
        np.subtract(q, diff, out=diff)
        return np.sqrt(np.einsum("...i,...i->...", diff, diff)), j

    @property
    def slack(self) -> float:
        """The most a field distance can exceed the true nearest-point distance for a query inside the grid
        (``2·sqrt(3)·h``, with a relative margin for rounding); outside the grid the true distance exceeds
        ``tau``."""
        return 2.0 * np.sqrt(3.0) * self.h * (1.0 + 1e-9)

    def within(self, q: np.ndarray, radius: float, index, scale: float = 1.0) -> np.ndarray:
        """(M,) bool: ``index.distances(q) * scale <= radius`` for queries ``q`` (M,3) (``index``: a
        :class:`~svrbench.metrics.nearest.NearestIndex` of :attr:`points`; ``scale``: a similarity's, taking the
        distances to another frame), with the index asked only where the field cannot decide: a field distance
        within ``radius`` is a point of the set that near, one beyond ``radius + slack`` (or a query off the
        grid) means none is. ``radius / scale`` must not exceed ``tau``."""
        q = np.asarray(q, dtype=np.float64).reshape(-1, 3)
        if radius > self.tau * scale * (1 + 1e-12):
            raise ValueError("NearestField.within: radius beyond the field's reach")
        d = self.nearest(q)[0] * scale
        inside = d <= radius
        open_ = ~inside & (d <= radius + self.slack * scale)
        if open_.any():
            inside[open_] = index.distances(q[open_]) * scale <= radius
        return inside

    def distances(self, q: np.ndarray) -> np.ndarray:
        """(M,) ``min(|q_i - p|, tau)`` for the field's point p of each query (M,3)."""
        return np.minimum(self.nearest(np.asarray(q, dtype=np.float64).reshape(-1, 3))[0], self.tau)


def grid_state(p: np.ndarray, tau: float, cells: int = MAX_CELLS) -> dict:
    """The grid of a :class:`NearestField` of ``p`` (N,3) float64 (its :meth:`~NearestField.state`): per voxel,
    the index of the point nearest to the centre of the occupied voxel nearest to it."""
    from scipy import ndimage

    lo, hi = p.min(0) - tau, p.max(0) + tau
    h = max(float((hi - lo).max()) / cells, tau / MIN_CELLS_PER_TAU)
    shape = tuple(int(v) for v in np.floor((hi - lo) / h).astype(np.int64) + 1)
    cell = np.clip(np.floor((p - lo) / h).astype(np.int64), 0, np.array(shape) - 1)
    flat = np.ravel_multi_index(cell.T, shape)
    centre = lo + (cell + 0.5) * h
    # per occupied voxel, the point nearest to its centre: sort by (voxel, distance to centre)
    order = np.lexsort((np.einsum("ij,ij->i", p - centre, p - centre), flat))
    first = np.ones(len(order), dtype=bool)
    first[1:] = flat[order[1:]] != flat[order[:-1]]
    rep = np.full(int(np.prod(shape)), -1, dtype=np.int64)
    rep[flat[order[first]]] = order[first]
    empty = (rep < 0).reshape(shape)
    near = ndimage.distance_transform_edt(empty, return_distances=False, return_indices=True)
    rep = rep[np.ravel_multi_index(tuple(near.reshape(3, -1)), shape)].astype(np.int32)
    return {"h": np.float64(h), "origin": lo, "shape": np.array(shape, dtype=np.int64), "rep": rep}
