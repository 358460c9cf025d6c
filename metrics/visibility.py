"""Visible vs hidden surface: which GT samples the input camera sees, and the distance metrics on each part.

A GT sample ``p`` (with unit normal ``n``) is *visible* from a camera when it projects inside the image, lies
in front of the camera, and its depth along the camera's forward axis is at most the GT's own depth map at
its pixel plus a slack: ``z(p) <= D[v, u] + tolerance + footprint(z) * min(tan(theta), MAX_SLOPE)``, where
``footprint(z) = z / focal_px`` is one pixel's width at that depth and ``theta`` the angle between ``n``
and the ray to the camera. The slope term covers the depth change within one pixel on a surface seen at a
grazing angle (the depth map is sampled at pixel centres, the samples anywhere in the pixel); ``tolerance``
covers the rest (units of the points). Every other sample is *hidden*, including those outside the image.

Prediction points are assigned to the part of their nearest GT sample. On each part P (GT samples G_P,
prediction points Q_P): accuracy = mean over Q_P of the distance to the GT (all samples), completeness =
mean over G_P of the distance to the prediction (all points), CD-L1 = 1/2 (acc + comp), F@tau from
precision over Q_P and recall over G_P (percent; ``<=`` or ``<``, on d or d^2 as the protocol says). A part
with no prediction point has accuracy null and precision 0 (so F is 0 when its recall is 0 too, else 0
by the 2PR/(P+R) rule with P = 0); a part with no GT sample has every value null. Pure functions over arrays; cameras from :mod:`svrbench.bench.core.camera`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_SLOPE = 10.0  # cap of tan(theta) in the grazing-angle slack (theta ~ 84 deg)


def visible_mask(points: np.ndarray, normals: np.ndarray | None, depth: np.ndarray, camera,
                 tolerance: float) -> np.ndarray:
    """(N,) bool: which ``points`` (N,3, the frame of ``camera``) the depth map ``depth`` (H,W, z along the
    camera's forward axis, inf where empty; rendered at ``camera``) shows; see the module docstring.
    ``normals`` (N,3) unit or None (no slope slack)."""
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    uv, z = camera.project(pts)
    h, w = depth.shape
    with np.errstate(invalid="ignore"):
        inside = (z > 0) & np.isfinite(uv).all(1) & (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    out = np.zeros(len(pts), bool)
    idx = np.nonzero(inside)[0]
    if len(idx) == 0:
        return out
    u = np.minimum(uv[idx, 0].astype(np.int64), w - 1)
    v = np.minimum(uv[idx, 1].astype(np.int64), h - 1)
    d = np.asarray(depth, np.float64)[v, u]
    slack = np.full(len(idx), float(tolerance))
    if normals is not None:
        ray = camera.position - pts[idx]
        ray /= np.maximum(np.linalg.norm(ray, axis=1, keepdims=True), 1e-300)
        cos = np.clip(np.abs(np.einsum("ij,ij->i", np.asarray(normals, np.float64)[idx], ray)), 1e-12, 1.0)
        tan = np.minimum(np.sqrt(np.maximum(1.0 - cos * cos, 0.0)) / cos, MAX_SLOPE)
        slack += z[idx] / camera.focal_px * tan
    out[idx] = np.isfinite(d) & (z[idx] <= d + slack)
    return out


@dataclass(frozen=True)
class PartScores:
    """One part's values: ``n_gt`` / ``n_pred`` samples on it, ``accuracy`` (None without prediction points),
    ``completeness``, ``chamfer_l1``, ``fscore`` {threshold: percent}."""

    n_gt: int
    n_pred: int
    accuracy: float | None
    completeness: float | None
    chamfer_l1: float | None
    fscore: dict


def _passes(d: np.ndarray, tau: float, op: str, on: str) -> np.ndarray:
    x, t = (d * d, tau) if on == "squared" else (d, tau)
    return x < t if op == "<" else x <= t


def part_scores(d_pred_to_gt: np.ndarray, nearest_gt: np.ndarray, d_gt_to_pred: np.ndarray, gt_in_part: np.ndarray,
                thresholds, op: str = "<=", on: str = "distance") -> PartScores:
    """Scores of the GT part ``gt_in_part`` ((M,) bool over the GT samples). ``d_pred_to_gt`` (N,) and
    ``nearest_gt`` (N,) int: each prediction point's distance to and index of its nearest GT sample;
    ``d_gt_to_pred`` (M,): each GT sample's distance to the prediction."""
    gt_in_part = np.asarray(gt_in_part, bool)
    q = gt_in_part[np.asarray(nearest_gt, np.int64)]
    dq, dg = np.asarray(d_pred_to_gt, np.float64)[q], np.asarray(d_gt_to_pred, np.float64)[gt_in_part]
    acc = float(dq.mean()) if len(dq) else None
    comp = float(dg.mean()) if len(dg) else None
    cd = 0.5 * (acc + comp) if acc is not None and comp is not None else None
    fs = {}
    for t in thresholds:
        p = float(_passes(dq, t, op, on).mean()) if len(dq) else 0.0
        r = float(_passes(dg, t, op, on).mean()) if len(dg) else 0.0
        fs[repr(float(t))] = None if not len(dg) else (100.0 * (2 * p * r / (p + r)) if p + r > 0 else 0.0)
    return PartScores(int(gt_in_part.sum()), int(q.sum()), acc, comp, cd, fs)
