"""Point sets a protocol compares, by sampling mode: ``surface``, ``vertices`` or ``visible-depth``.

- ``surface``: area-weighted samples on the triangles (``metrics.sample_surface``; ``method`` uniform
  or poisson), unit face normals.
- ``vertices``: the mesh's own vertices (EscherNet's final Chamfer, ``metrics/eval_3D_GSO.py:226``), so the
  value depends on tessellation; normals are area-weighted vertex normals.
- ``visible-depth``: depth maps rendered at a rig's cameras (``bench.render.raster``, OSMesa, pixel
  centres), every covered pixel back-projected to a point (SyncDreamer ``eval_mesh.py:59-78``); only surfaces
  seen from some camera count; normals are the rendered face normals, oriented toward the camera.

Any mode can be voxel-downsampled (``voxel`` > 0) as open3d's ``VoxelDownSample`` does it: a grid of that
pitch anchored at the set's min bound minus half a voxel, one point per occupied voxel at the mean of its
points (normals averaged, renormalised). Points are float64 in the frame of the vertices given.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from svrbench.bench.core.errors import InputError

MODES = ("surface", "vertices", "visible-depth")


@dataclass(frozen=True)
class PointSet:
    """``points`` (N,3) and unit ``normals`` (N,3), float64; ``mode`` the sampling mode used."""

    points: np.ndarray
    normals: np.ndarray
    mode: str

    def __len__(self) -> int:
        return len(self.points)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (V,3): the sum of the incident faces' cross products, normalised
    (zero for a vertex no face uses)."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    c = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, f[:, k], c)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)


def depth_points(depth: np.ndarray, camera) -> np.ndarray:
    """World points (K,3) of the finite pixels of a z-depth map (H,W) rendered at ``camera``
    (pixel (u, v) centred at (u + 0.5, v + 0.5), depth along the camera's forward axis)."""
    v, u = np.nonzero(np.isfinite(depth))
    z = depth[v, u].astype(np.float64)
    f = camera.focal_px
    cam = np.stack([(u + 0.5 - camera.width / 2) / f * z, (v + 0.5 - camera.height / 2) / f * z, z], 1)
    c2w = camera.c2w_opencv()
    return cam @ c2w[:3, :3].T + c2w[:3, 3]


def visible_depth(vertices: np.ndarray, faces: np.ndarray, cameras) -> PointSet:
    """Back-projected depth pixels of the mesh at every camera, concatenated (see the module docstring)."""
    from svrbench.bench.render.raster import RasterScene

    scene = RasterScene.from_arrays(vertices, faces)
    pts, nrm = [], []
    for cam in cameras:
        out = scene.render(cam, outputs=("depth", "normal"))
        pts.append(depth_points(out.depth, cam))
        nrm.append(out.normal[np.isfinite(out.depth)].astype(np.float64))
    points = np.concatenate(pts) if pts else np.zeros((0, 3))
    if len(points) == 0:
        raise InputError("visible-depth", "the mesh covers no pixel of any camera")
    return PointSet(points, np.concatenate(nrm), "visible-depth")


def voxel_downsample(ps: PointSet, voxel: float) -> PointSet:
    """One point per occupied voxel of pitch ``voxel``: the mean of its points (open3d's rule)."""
    lo = ps.points.min(0) - 0.5 * voxel
    idx = np.floor((ps.points - lo) / voxel).astype(np.int64)
    _, inv, counts = np.unique(idx, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    pts = np.zeros((len(counts), 3))
    nrm = np.zeros((len(counts), 3))
    np.add.at(pts, inv, ps.points)
    np.add.at(nrm, inv, ps.normals)
    pts /= counts[:, None]
    norm = np.linalg.norm(nrm, axis=1, keepdims=True)
    return PointSet(pts, np.divide(nrm, norm, out=np.zeros_like(nrm), where=norm > 0), ps.mode)


def point_set(vertices: np.ndarray, faces: np.ndarray, sampling, seed: int, cameras=None) -> PointSet:
    """The points of one mesh under a protocol's ``sampling`` (mode, n, method, voxel); ``cameras``
    for ``visible-depth`` (the rig's, in the frame of ``vertices``)."""
    from svrbench import metrics as M

    mode = getattr(sampling, "mode", "surface")
    if mode == "surface":
        s = M.sample_surface(vertices, faces, sampling.n, seed=seed, method=sampling.method)
        ps = PointSet(s.points, s.normals, "surface")
    elif mode == "vertices":
        used = np.unique(np.asarray(faces, np.int64))
        ps = PointSet(np.asarray(vertices, np.float64)[used], vertex_normals(vertices, faces)[used], "vertices")
    elif mode == "visible-depth":
        if not cameras:
            raise InputError("sampling.rig", "visible-depth needs a rig of cameras")
        ps = visible_depth(vertices, faces, cameras)
    else:
        raise InputError("sampling.mode", f"unknown mode {mode!r}; use one of {', '.join(MODES)}")
    voxel = float(getattr(sampling, "voxel", 0.0) or 0.0)
    return voxel_downsample(ps, voxel) if voxel > 0 else ps
