"""Private helpers of :mod:`svrbench.bench.eval.align`: similarity matrices, nearest-point scores, guarded ICP.

All point arrays are (N,3) float64 in the canonical frame (+Y up). A similarity is a 4x4 matrix
``T`` with ``x' = T @ [x, 1]``, i.e. ``x' = s R x + t`` (R orthogonal, det -1 for a mirror).
open3d is imported on first use (``bench.core.threads.import_open3d``).
"""

from __future__ import annotations

import numpy as np

from svrbench.bench.core.similarity import MIRROR_X, Similarity
from svrbench.bench.core.threads import import_open3d


def similarity(scale: float, yaw_deg: float, mirror: bool, src_centre: np.ndarray, dst_centre: np.ndarray) -> np.ndarray:
    """4x4 ``s * Ry(yaw) * [Mx] * x + t`` with t chosen so ``src_centre`` lands on ``dst_centre``."""
    return Similarity.yaw(yaw_deg, scale, mirror).anchored(src_centre, dst_centre).matrix


def decompose(matrix: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, bool, float]:
    """(scale, rotation (3,3) orthogonal, translation (3,), mirror, yaw_deg in [0, 360)) of a similarity.

    ``rotation`` keeps the reflection (det -1 when ``mirror``); ``yaw_deg`` is the angle about +Y of
    the proper part ``rotation @ Mx`` (or ``rotation``), read from where it sends +Z.
    """
    sim = Similarity.from_matrix(matrix)
    rot = sim.rotation  # nearest orthogonal matrix (ICP with scaling is already orthogonal up to round-off)
    mirror = sim.is_reflection
    proper = rot @ MIRROR_X if mirror else rot
    yaw = float(np.rad2deg(np.arctan2(proper[0, 2], proper[2, 2]))) % 360.0
    if yaw >= 360.0 - 1e-9:
        yaw = 0.0
    return sim.scale, rot, sim.translation.copy(), mirror, yaw


def transform(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ matrix[:3, :3].T + matrix[:3, 3]


def subsample(points: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """At most ``n`` points drawn without replacement (all of them, in order, when ``n`` <= 0 or >= N)."""
    if n <= 0 or len(points) <= n:
        return points
    return points[np.sort(rng.choice(len(points), size=n, replace=False))]


def coarse_scores(matrices: np.ndarray, pred_q: np.ndarray, gt_q: np.ndarray, pred_field, gt_field,
                  tau: float, chunk: int = 64) -> np.ndarray:
    """Truncated two-way mean NN distance (lower is better) of each candidate similarity (K,4,4).

    pred→GT: transformed ``pred_q`` looked up in ``gt_field``. GT→pred: ``gt_q`` taken into the pred
    frame by the inverse similarity and looked up in ``pred_field``; distances there are multiplied by
    the candidate's scale (a similarity scales all distances by s). Each distance is clipped at ``tau``.
    The fields are :class:`~svrbench.bench.eval._distfield.NearestField` (anything with ``tau`` and
    ``distances(q)``); ``pred_field.tau`` must reach ``tau / s`` for every candidate's scale s.
    """
    out = np.empty(len(matrices))
    for lo in range(0, len(matrices), chunk):
        mats = matrices[lo:lo + chunk]
        lin, t = mats[:, :3, :3], mats[:, :3, 3]
        scale = np.abs(np.linalg.det(lin)) ** (1.0 / 3.0)
        if gt_field.tau < tau * (1 - 1e-9) or pred_field.tau * scale.min() < tau * (1 - 1e-9):
            raise ValueError("coarse_scores: a field's truncation is below the score's")
        fwd = pred_q @ lin.transpose(0, 2, 1) + t[:, None, :]  # (K,N,3); matmul: ~5x einsum's speed here
        d_f = np.minimum(gt_field.distances(fwd.reshape(-1, 3)), tau).reshape(len(mats), -1)
        inv = np.linalg.inv(lin)
        back = (gt_q[None, :, :] - t[:, None, :]) @ inv.transpose(0, 2, 1)
        d_b = np.minimum(pred_field.distances(back.reshape(-1, 3)).reshape(len(mats), -1) * scale[:, None], tau)
        out[lo:lo + chunk] = 0.5 * (d_f.mean(1) + d_b.mean(1))
    return out


def inlier_fractions(matrix: np.ndarray, pred: np.ndarray, gt: np.ndarray, pred_tree, gt_tree,
                     threshold: float) -> tuple[float, float]:
    """(precision, recall): fractions of transformed ``pred`` within ``threshold`` (<=) of ``gt``, and back.

    ``pred_tree`` must index ``pred`` and ``gt_tree`` must index ``gt`` (untransformed).
    """
    d_f = gt_tree.distances(transform(matrix, pred))
    scale = abs(float(np.linalg.det(matrix[:3, :3]))) ** (1.0 / 3.0)
    inv = np.linalg.inv(matrix)
    d_b = pred_tree.distances(transform(inv, gt)) * scale
    return float(np.mean(d_f <= threshold)), float(np.mean(d_b <= threshold))


def criterion_value(criterion: str, precision: float, recall: float) -> float:
    """Selection score, higher is better: ``"inliers"`` = precision; ``"fscore"`` = 2PR/(P+R)."""
    if criterion == "inliers":
        return precision
    return 0.0 if precision + recall == 0 else 2.0 * precision * recall / (precision + recall)


ICP_MAX_RESCALE = 1.5


def _pcd(points: np.ndarray):
    o3d = import_open3d()
    pcd = o3d.geometry.PointCloud()
    pcd.points = o3d.utility.Vector3dVector(np.ascontiguousarray(points, dtype=np.float64))
    return pcd


def icp(src: np.ndarray, dst, init: np.ndarray, threshold: float, max_iter: int, with_scaling: bool,
        tolerance: float = 1e-6) -> np.ndarray:
    """Point-to-point ICP (open3d) of ``src`` onto ``dst`` from ``init``; returns a 4x4 similarity.

    Stops after ``max_iter`` iterations or when the relative change of both the inlier fraction and the
    inlier RMSE falls below ``tolerance`` (open3d's default is 1e-6).
    ``dst`` may be an (M,3) array or an open3d PointCloud built once by the caller. Guards against
    degenerate sets and runaway scale: a non-finite or singular result, or one whose scale is off by
    more than ``ICP_MAX_RESCALE`` from ``init``'s, returns ``init`` unchanged. (ICP with scaling can
    shrink the source into one part of the target, where every source point is an inlier; the
    starts come from a scale grid, so ICP only needs to refine the scale, not find it.)
    """
    o3d = import_open3d()
    reg = o3d.pipelines.registration
    target = dst if not isinstance(dst, np.ndarray) else _pcd(dst)
    try:
        res = reg.registration_icp(
            _pcd(src), target, float(threshold), np.asarray(init, dtype=np.float64),
            reg.TransformationEstimationPointToPoint(bool(with_scaling)),
            reg.ICPConvergenceCriteria(relative_fitness=float(tolerance), relative_rmse=float(tolerance),
                                       max_iteration=int(max_iter)))
        out = np.asarray(res.transformation, dtype=np.float64).copy()
    except RuntimeError:
        return init.copy()
    if not np.all(np.isfinite(out)) or not np.allclose(out[3], [0, 0, 0, 1]):
        return init.copy()
    s0 = abs(np.linalg.det(init[:3, :3])) ** (1.0 / 3.0)
    s1 = abs(np.linalg.det(out[:3, :3])) ** (1.0 / 3.0)
    if not (np.isfinite(s1) and s0 / ICP_MAX_RESCALE <= s1 <= s0 * ICP_MAX_RESCALE):
        return init.copy()
    return out


def euler_rotation(azimuth_deg: float, elevation_deg: float, roll_deg: float) -> np.ndarray:
    """(3,3) ``Ry(azimuth) @ Rx(elevation) @ Rz(roll)`` (canonical +Y up); the grid over azimuth in
    [0, 360), elevation in [-90, 90], roll in [0, 360) covers SO(3)."""
    a, e, r = np.deg2rad([azimuth_deg, elevation_deg, roll_deg])
    ry = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    rx = np.array([[1, 0, 0], [0, np.cos(e), -np.sin(e)], [0, np.sin(e), np.cos(e)]])
    rz = np.array([[np.cos(r), -np.sin(r), 0], [np.sin(r), np.cos(r), 0], [0, 0, 1]])
    return ry @ rx @ rz


def so3_grid(steps: tuple[int, int, int]) -> np.ndarray:
    """(K,3,3) rotations on an azimuth x elevation x roll grid of ``steps`` = (n_az, n_el, n_roll), with
    duplicates (the poles, where azimuth and roll coincide) removed."""
    na, ne, nr = steps
    els = np.linspace(-90.0, 90.0, ne) if ne > 1 else np.array([0.0])
    rots = [euler_rotation(a, e, r) for a in np.arange(na) * 360.0 / na for e in els for r in np.arange(nr) * 360.0 / nr]
    out = []
    for R in rots:
        if not any(np.abs(R - Q).max() < 1e-6 for Q in out[-nr * 2:] if abs(R[1, 2]) > 0.999):
            out.append(R)
    return np.stack(out)


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Geodesic angle between two rotations, degrees."""
    return float(np.rad2deg(np.arccos(np.clip((np.trace(a.T @ b) - 1) / 2, -1.0, 1.0))))
