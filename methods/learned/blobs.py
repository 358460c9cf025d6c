"""Smooth organic training shapes: a smooth union of 2-6 superquadrics (numpy field, skimage marching cubes).

The CSG generator (``data._composition``, the synthetic set's category builders) makes furniture-like solids
of flat faces and sharp edges; scanned household objects (toys, shoes, appliances, kettles) are rounded. A
blob is the region ``U(p) <= 1`` of the smooth minimum ``U = -log(sum_k exp(-K g_k(p))) / K`` of superquadric
gauges ``g_k(p) = (sum_i |q_i / r_i|^e_k)^(1 / e_k)``, ``q = R_k (p - c_k)`` (component k's frame), with

- exponents ``e_k`` in [2, 6] (2: an ellipsoid; 6: a rounded box), semi-axes log-uniform in [0.12, 0.5] x
  a size drawn per blob (log-uniform in [0.3, 1]; the first component's doubled), a random rotation each;
- the first component at the origin, every later one centred on a random point 0.7-1.0 of the way to the
  surface of an earlier one (so the union is one piece), with ``K`` (``SHARPNESS``) fixing the fillet.

Since ``U >= min_k g_k - log(n) / K``, the blob lies inside the union of the components scaled by
``1 + log(n) / K``; it is sampled on a ``res``³ lattice over their bounding boxes plus two cells (the field
is > 1 on the border, so the surface is closed) and meshed at level 1. Vertices in manifold3d's z-up frame,
faces wound outward (positive signed volume).
"""

from __future__ import annotations

import numpy as np

SHARPNESS = 6.0  # K: larger -> sharper creases where components meet


def _rotation(rng) -> np.ndarray:
    """A uniformly random rotation (3,3) (QR of a Gaussian matrix, sign-fixed)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def components(rng) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, float]]:
    """(centre (3,), rotation (3,3) world -> local, semi-axes (3,), exponent) of 2-6 components."""
    n = int(rng.integers(2, 7))
    size = float(np.exp(rng.uniform(np.log(0.3), np.log(1.0))))
    out = []
    for k in range(n):
        r = size * np.exp(rng.uniform(np.log(0.12), np.log(0.5), 3)) * (2.0 if k == 0 else 1.0)
        R = _rotation(rng)
        e = float(rng.uniform(2.0, 6.0))
        if k == 0:
            c = np.zeros(3)
        else:
            c0, R0, r0, _ = out[int(rng.integers(0, len(out)))]
            u = rng.normal(size=3)
            u /= np.linalg.norm(u)
            c = c0 + R0.T @ (r0 * u * rng.uniform(0.7, 1.0))
        out.append((c, R, r, e))
    return out


def field(points: np.ndarray, comps) -> np.ndarray:
    """Smooth-minimum gauge U (N,) at ``points`` (N,3) (module docstring); inside where U <= 1."""
    g = []
    for c, R, r, e in comps:
        q = np.abs((points - c) @ R.T) / r
        g.append(np.power(np.power(q, e).sum(1), 1.0 / e))
    g = np.stack(g)
    m = g.min(0)
    return m - np.log(np.exp(-SHARPNESS * (g - m)).sum(0)) / SHARPNESS


def blob_mesh(rng, res: int = 48) -> tuple[np.ndarray, np.ndarray, dict]:
    """Vertices (V,3) float64, faces (F,3) int64 (outward), descriptor of one random blob."""
    comps = components(rng)
    v, f = mesh_components(comps, res)
    return v, f, {"components": len(comps), "exponents": [round(e, 3) for *_, e in comps]}


def mesh_components(comps, res: int = 48) -> tuple[np.ndarray, np.ndarray]:
    """The surface U = 1 of ``comps`` (:func:`components`' tuples) on a ``res``³ lattice: vertices (V,3),
    faces (F,3) wound outward."""
    from skimage.measure import marching_cubes

    grow = 1.0 + np.log(len(comps)) / SHARPNESS
    ext = np.array([np.abs(R.T * (r * grow)).sum(1) for _, R, r, _ in comps])  # bbox half-sizes, scaled
    cen = np.array([c for c, _, _, _ in comps])
    lo, hi = (cen - ext).min(0), (cen + ext).max(0)
    step = (hi - lo) / (res - 5)
    lo = lo - 2 * step
    axes = [lo[i] + step[i] * np.arange(res) for i in range(3)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    u = field(pts, comps).reshape(res, res, res)
    v, f, _, _ = marching_cubes(u, level=1.0, spacing=tuple(step))
    v = v.astype(np.float64) + lo
    f = f.astype(np.int64)
    t = v[f]
    if np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() < 0:
        f = f[:, ::-1].copy()
    return v, f
