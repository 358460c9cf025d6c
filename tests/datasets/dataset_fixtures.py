"""Helpers for the loader tests: write meshes in a dataset's native frame, rasterise projected
triangles (numpy, pixel centres at +0.5, independent of the project's renderers), compare point sets."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def write_obj(path: Path, vertices: np.ndarray, faces: np.ndarray, mtl: str | None = None) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [f"mtllib {mtl}", "usemtl m"] if mtl else []
    lines += [f"v {a:.9f} {b:.9f} {c:.9f}" for a, b, c in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


def rasterize(uv: np.ndarray, depth: np.ndarray, faces: np.ndarray, width: int, height: int) -> np.ndarray:
    """(H,W) bool coverage of the triangles ``faces`` of projected vertices ``uv`` (pixels, u right, v down)."""
    out = np.zeros((height, width), bool)
    for f in faces:
        if (depth[f] <= 0).any():
            continue
        p = uv[f]
        lo = np.maximum(np.floor(p.min(0)).astype(int), 0)
        hi = np.minimum(np.ceil(p.max(0)).astype(int), [width, height])
        if (hi <= lo).any():
            continue
        xs, ys = np.meshgrid(np.arange(lo[0], hi[0]) + 0.5, np.arange(lo[1], hi[1]) + 0.5)
        (x0, y0), (x1, y1), (x2, y2) = p
        den = (y1 - y2) * (x0 - x2) + (x2 - x1) * (y0 - y2)
        if abs(den) < 1e-12:
            continue
        a = ((y1 - y2) * (xs - x2) + (x2 - x1) * (ys - y2)) / den
        b = ((y2 - y0) * (xs - x2) + (x0 - x2) * (ys - y2)) / den
        inside = (a >= 0) & (b >= 0) & (a + b <= 1)
        out[lo[1]:hi[1], lo[0]:hi[0]] |= inside
    return out


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max(1, (a | b).sum()))


def max_nn_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric Hausdorff distance between two vertex sets."""
    from scipy.spatial import cKDTree

    return float(max(cKDTree(b).query(a)[0].max(), cKDTree(a).query(b)[0].max()))


def save_png(path: Path, array: np.ndarray) -> Path:
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    a = np.asarray(array)
    if a.dtype == bool:
        a = a.astype(np.uint8) * 255
    elif a.dtype != np.uint8:
        a = np.clip(np.rint(a * 255), 0, 255).astype(np.uint8)
    Image.fromarray(a).save(path)
    return path
