"""Normal-map metrics: GT and prediction normal maps rendered at the same cameras, compared per pixel.

Inputs per view: unit normals (H,W,3) in one world frame and coverage masks (H,W) bool. Per view:

- angular error (degrees) = arccos(n_gt . n_pred), on the pixels both cover;
- ``normal_psnr``: PSNR (dB, data range 1) of the encoded images (n + 1) / 2 over every pixel, an uncovered
  pixel encoding the zero vector (0.5 grey), so coverage errors count; inf for identical maps;
- sharp pixels: GT-covered pixels whose normal turns by more than ``sharp_deg`` to a 4-neighbour that the
  GT also covers (creases, edges of a box: Dora's "sharp normal error" idea, on the GT's own map).

:func:`pool` aggregates views: ``normal_angle`` = mean error over all intersection pixels of all views
(pixel-weighted), ``normal_acc`` {threshold: % of those pixels with error <= threshold}, ``normal_psnr``
= mean over views of the per-view PSNR, an identical view's inf capped at ``PSNR_CAP_DB`` (inf if every
view is identical); the same angle and accuracy
restricted to sharp pixels under ``sharp:``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from svrbench.metrics.image import cap_psnr


def angular_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Degrees between unit vectors ``a`` and ``b`` (..., 3), float64 (clipped dot product)."""
    d = np.einsum("...i,...i->...", np.asarray(a, np.float64), np.asarray(b, np.float64))
    return np.degrees(np.arccos(np.clip(d, -1.0, 1.0)))


def sharp_mask(normals: np.ndarray, mask: np.ndarray, sharp_deg: float) -> np.ndarray:
    """(H,W) bool: covered pixels with a covered 4-neighbour whose normal differs by more than ``sharp_deg``."""
    n = np.asarray(normals, np.float64)
    m = np.asarray(mask, bool)
    out = np.zeros_like(m)
    for axis in (0, 1):
        a = [slice(None)] * 2
        b = [slice(None)] * 2
        a[axis], b[axis] = slice(None, -1), slice(1, None)
        a, b = tuple(a), tuple(b)
        both = m[a] & m[b]
        big = both & (angular_error(n[a], n[b]) > sharp_deg)
        out[a] |= big
        out[b] |= big
    return out


def normal_psnr(gt_n, gt_mask, pred_n, pred_mask) -> float:
    """PSNR (dB) of the encoded normal images (see the module docstring); inf when equal."""
    g = np.where(np.asarray(gt_mask, bool)[..., None], (np.asarray(gt_n, np.float64) + 1) / 2, 0.5)
    p = np.where(np.asarray(pred_mask, bool)[..., None], (np.asarray(pred_n, np.float64) + 1) / 2, 0.5)
    mse = float(np.mean((g - p) ** 2))
    return float("inf") if mse == 0 else float(10 * np.log10(1.0 / mse))


@dataclass(frozen=True)
class ViewErrors:
    """One view: angular errors (degrees) on the intersection pixels, the subset on sharp pixels, its PSNR,
    and pixel counts (GT covered, prediction covered, both)."""

    errors: np.ndarray
    sharp_errors: np.ndarray
    psnr: float
    n_gt: int
    n_pred: int
    n_both: int
    n_sharp: int


def view_errors(gt_n, gt_mask, pred_n, pred_mask, sharp_deg: float = 30.0) -> ViewErrors:
    """Errors of one view (normals (H,W,3), masks (H,W) bool); ``sharp_deg`` 0: no sharp pixels."""
    gm, pm = np.asarray(gt_mask, bool), np.asarray(pred_mask, bool)
    both = gm & pm
    err = angular_error(np.asarray(gt_n)[both], np.asarray(pred_n)[both])
    sharp = sharp_mask(gt_n, gm, sharp_deg) if sharp_deg > 0 else np.zeros_like(gm)
    sharp_err = angular_error(np.asarray(gt_n)[sharp & pm], np.asarray(pred_n)[sharp & pm])
    return ViewErrors(err, sharp_err, normal_psnr(gt_n, gm, pred_n, pm), int(gm.sum()), int(pm.sum()),
                      int(both.sum()), int(sharp.sum()))


def pool(views: list[ViewErrors], thresholds) -> dict:
    """``{"normal_angle", "normal_acc": {thr: %}, "normal_psnr", "sharp:normal_angle", "sharp:normal_acc"}``
    over ``views`` (None where no pixel qualifies)."""
    out = {}
    for prefix, errs in (("", [v.errors for v in views]), ("sharp:", [v.sharp_errors for v in views])):
        e = np.concatenate(errs) if errs else np.zeros(0)
        out[prefix + "normal_angle"] = float(e.mean()) if len(e) else None
        out[prefix + "normal_acc"] = {repr(float(t)): float(100.0 * np.mean(e <= t)) for t in thresholds} if len(e) else None
    ps = [v.psnr for v in views]
    out["normal_psnr"] = (float("inf") if all(np.isinf(ps)) else float(np.mean(cap_psnr(ps)))) if ps else None
    return out
