"""The volume of a two-depth prediction: the silhouette cone cut, along each ray, to [near, far] (numpy).

A voxel centre ``p`` of the ``grid``³ lattice over ``[-bounds, bounds]³`` (pifu's camera-normalised
view-aligned frame, ``pifu_data``) is inside when

- it projects (``pifu_data.camera_projection``) into the view's full-resolution mask: crop coordinates
  (u, v) map to image pixels ``(cu + u * side / 2, cv + v * side / 2)`` of the square crop
  ``preprocess.crop_box`` cut (the silhouette is the input's, not the 64² crop's), and
- its depth lies within [near, far] sampled bilinearly at (u, v) from the (2,S,S) depth maps (pixel
  centres at ``(j + 0.5) / S * 2 - 1``). Crop pixels outside the crop's mask first take the values of
  their nearest mask pixel, so the interpolation near the contour uses predicted depths only.

The result is a {0, 1} float32 grid indexed (x, y, z) for ``_output.occupancy_mesh``.
"""

from __future__ import annotations

import numpy as np

from .pifu_data import camera_projection
from .preprocess import crop_box


def fill_outside(depth: np.ndarray, crop_mask: np.ndarray) -> np.ndarray:
    """(2,S,S) depths with every pixel outside ``crop_mask`` (S,S) set to its nearest mask pixel's."""
    from scipy.ndimage import distance_transform_edt

    if not crop_mask.any():
        return depth
    _, (ii, jj) = distance_transform_edt(~crop_mask, return_indices=True)
    return depth[:, ii, jj]


def bilinear(maps: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(C,N) samples of (C,S,S) ``maps`` at crop coordinates ``uv`` (N,2) (x = u = column), clamped at
    the border."""
    s = maps.shape[-1]
    x = np.clip((uv[:, 0] + 1) * s / 2 - 0.5, 0, s - 1)
    y = np.clip((uv[:, 1] + 1) * s / 2 - 0.5, 0, s - 1)
    x0, y0 = np.minimum(np.floor(x).astype(np.int64), s - 2), np.minimum(np.floor(y).astype(np.int64), s - 2)
    fx, fy = x - x0, y - y0
    m = maps
    return ((1 - fy) * ((1 - fx) * m[:, y0, x0] + fx * m[:, y0, x0 + 1])
            + fy * ((1 - fx) * m[:, y0 + 1, x0] + fx * m[:, y0 + 1, x0 + 1]))


def carve(depth: np.ndarray, crop_mask: np.ndarray, view: np.ndarray, mask: np.ndarray, fg_ratio: float,
          grid: int, bounds: float) -> np.ndarray:
    """(grid,grid,grid) float32 occupancy (module docstring). ``depth`` (2,S,S) near / far, ``crop_mask``
    (S,S) the network input's mask, ``view`` (4,) ``pifu_data.view_vector``, ``mask`` (H,W) the view's."""
    from .data import grid_points

    pts = grid_points(grid, bounds)
    uv, d = camera_projection(pts, view)
    cu, cv, side = crop_box(mask, fg_ratio)
    h, w = mask.shape
    iu = np.floor(cu + uv[:, 0] * side / 2).astype(np.int64)
    iv = np.floor(cv + uv[:, 1] * side / 2).astype(np.int64)
    inside = (iu >= 0) & (iv >= 0) & (iu < w) & (iv < h)
    idx = np.nonzero(inside)[0]
    idx = idx[mask[iv[idx], iu[idx]]]
    near, far = bilinear(fill_outside(np.asarray(depth, np.float64), crop_mask), uv[idx])
    occ = np.zeros(len(pts), np.float32)
    occ[idx[(d[idx] >= near) & (d[idx] <= far)]] = 1.0
    return occ.reshape(grid, grid, grid)
