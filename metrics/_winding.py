"""Inside/outside tests for (possibly open or non-manifold) triangle meshes.

:func:`winding_number` is the exact generalized winding number (Jacobson et al. 2013), vectorised
in numpy over chunks of (points x faces); :func:`inside` uses cheap ray parity (embree through
trimesh) in three random directions and the winding number only where the rays disagree.
"""

from __future__ import annotations

import numpy as np

_PAIRS = 1 << 18  # point-face pairs per chunk (2 MB per float64 temporary, ~30 live)


def winding_number(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Generalized winding number (P,) of ``points`` (P,3) w.r.t. the mesh: ~1 inside a closed
    outward-wound mesh, ~0 outside, fractional near holes. Van Oosterom-Strackee solid angles,
    computed per coordinate on (points x faces) chunks of at most ``_PAIRS`` pairs."""
    tri = [[np.ascontiguousarray(vertices[faces[:, k], j]) for j in range(3)] for k in range(3)]
    out = np.zeros(len(points), dtype=np.float64)
    fstep = max(1, min(len(faces), _PAIRS))
    pstep = max(1, _PAIRS // fstep)
    for f0 in range(0, len(faces), fstep):
        sl = slice(f0, f0 + fstep)
        for p0 in range(0, len(points), pstep):
            p = points[p0:p0 + pstep]
            (ax, ay, az), (bx, by, bz), (cx, cy, cz) = (
                [t[j][None, sl] - p[:, j:j + 1] for j in range(3)] for t in tri)
            la = np.sqrt(ax * ax + ay * ay + az * az)
            lb = np.sqrt(bx * bx + by * by + bz * bz)
            lc = np.sqrt(cx * cx + cy * cy + cz * cz)
            num = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
            den = (la * lb * lc + (ax * bx + ay * by + az * bz) * lc
                   + (bx * cx + by * cy + bz * cz) * la + (cx * ax + cy * ay + cz * az) * lb)
            out[p0:p0 + pstep] += np.arctan2(num, den).sum(axis=1)
    return out * (2.0 / (4.0 * np.pi))


def _parity(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray, direction: np.ndarray) -> np.ndarray:
    import trimesh

    mesh = trimesh.Trimesh(vertices, faces, process=False)
    dirs = np.broadcast_to(direction, points.shape)
    tri, ray = mesh.ray.intersects_id(points, dirs, multiple_hits=True, max_hits=1000)
    hits = np.bincount(np.asarray(ray, dtype=np.int64), minlength=len(points))
    return (hits % 2) == 1


def inside(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Boolean (P,) inside test; see module docstring. ``rng`` picks the three ray directions."""
    d = rng.normal(size=(3, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    votes = np.stack([_parity(vertices, faces, points, d[k]) for k in range(3)])
    result = votes[0].copy()
    unsure = ~(votes.all(axis=0) | (~votes).all(axis=0))
    if unsure.any():
        result[unsure] = np.abs(winding_number(vertices, faces, points[unsure])) > 0.5
    return result
