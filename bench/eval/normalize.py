"""Centre-and-scale normalisation of meshes and point sets, as protocols specify it.

:func:`normalization` returns a :class:`~svrbench.bench.core.similarity.CentreScale` (``.center``,
``.scale``, ``.apply``, ``.to_dict``; ``.similarity`` is the same map as a core ``Similarity``)."""

from __future__ import annotations

import numpy as np

from svrbench.bench.core.errors import InputError
from svrbench.bench.core.similarity import CentreScale

CENTERS = ("bbox", "centroid", "surface_mean", "none")
SCALES = ("longest_side", "longest_xy", "diagonal", "unit_sphere", "none")


def surface_mean(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted mean of a triangle surface (3,): the expectation of the mean of uniform surface
    samples (ZeroShape centres its 10k samples at their mean, ``utils/eval_3D.py:96``)."""
    t = np.asarray(vertices, np.float64)[np.asarray(faces, np.int64)]
    a = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
    if not a.sum() > 0:
        raise InputError("normalize", "mesh has zero surface area; cannot take its surface mean")
    return (a[:, None] * t.mean(1)).sum(0) / a.sum()


def normalization(vertices: np.ndarray, center: str = "bbox", scale: str = "longest_side",
                  size: float = 1.0, faces: np.ndarray | None = None, axes: np.ndarray | None = None) -> CentreScale:
    """The similarity that centres ``vertices`` (V,3) and scales them so the measure ``scale``
    (bbox longest side, the longer of the bbox's X and Y sides (ZeroShape's ``normalize_pc``), bbox
    diagonal, or the radius of the bounding sphere about the centre) equals ``size``. ``scale="none"``
    keeps units; ``center="none"`` keeps the origin; ``center="surface_mean"`` needs ``faces``.
    ``axes`` (3,3), rows orthonormal: take the bbox and its X / Y sides along these axes instead of the
    canonical ones (``normalize.frame = "reference_camera"``: the input camera's x right, y down, z
    forward, as ZeroShape measures in the view frame, ``utils/eval_3D.py:94-102,119-123``); the result
    is still a centre and scale in the canonical frame."""
    v = np.asarray(vertices, dtype=np.float64)
    rot = None if axes is None else np.asarray(axes, np.float64).reshape(3, 3)
    if rot is not None and not np.allclose(rot @ rot.T, np.eye(3), atol=1e-9):
        raise InputError("normalize.frame", "the axes are not orthonormal")
    vr = v if rot is None else v @ rot.T
    lo, hi = vr.min(0), vr.max(0)
    if center == "bbox":
        c = 0.5 * (lo + hi) if rot is None else rot.T @ (0.5 * (lo + hi))
    elif center == "centroid":
        c = v.mean(0)
    elif center == "surface_mean":
        if faces is None:
            raise InputError("normalize.center", "surface_mean needs the mesh's faces")
        c = surface_mean(v, faces)
    elif center == "none":
        c = np.zeros(3)
    else:
        raise InputError("normalize.center", f"unknown centre {center!r}; use one of {', '.join(CENTERS)}")
    if scale == "longest_side":
        m = float((hi - lo).max())
    elif scale == "longest_xy":
        m = float((hi - lo)[:2].max())
    elif scale == "diagonal":
        m = float(np.linalg.norm(hi - lo))
    elif scale == "unit_sphere":  # rotation-invariant: the axes do not matter
        m = float(np.linalg.norm(v - c, axis=1).max())
    elif scale == "none":
        return CentreScale(c, 1.0)
    else:
        raise InputError("normalize.scale", f"unknown scale {scale!r}; use one of {', '.join(SCALES)}")
    if not np.isfinite(m) or m <= 0:
        raise InputError("normalize", "mesh has zero extent; cannot normalise")
    return CentreScale(c, size / m)
