"""Training data of the two-depth silhouette model: the same procedural views as ``pifu_data``, with the
near and far surface depth of every pixel of the network's crop.

Shape ``i`` is drawn exactly as :func:`pifu_data.make_sample` draws it (same shape, albedo, camera and
light, hence the same 64² network input). The mesh is placed in pifu's camera-normalised view-aligned
frame (:func:`pifu_data.to_model_frame`: the camera at azimuth 0, elevation e, distance ``CAM_DIST``
from the origin, looking at it); the ray through the centre of crop pixel (row i, column j) is cast
against it twice (open3d): from the camera (the first hit) and from beyond the object back toward the
camera (the last hit). Depths are along the view axis relative to the origin, in model units, as
``pifu_data.camera_projection`` measures them (negative: in front of the origin); the ray leaves the
camera at depth ``-CAM_DIST``.

Arrays (cached under ``<cache>/learned/depth-<config hash>/``, ``data.npz`` and ``meta.json``): x
(N,S,S,4) u8 (the network input), view (N,4) f32 (``pifu_data.view_vector``), depth (N,2,S,S) f16
(near, far; 0 where no ray hit), hit (N,S,S) bool (the ray hit the mesh), elevation (N,) f32.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass

import numpy as np

from . import data as D
from .pifu_data import CAM_DIST, base_view, row_set, to_model_frame, view_vector
from svrbench.bench.core.paths import cache_root
from svrbench.bench.core.threads import import_open3d

DEPTH_VERSION = "1"


@dataclass(frozen=True)
class DepthDataConfig:
    base: D.DataConfig = D.DataConfig(n_shapes=3200)

    def to_dict(self) -> dict:
        return {"base": self.base.to_dict()}

    def hash(self) -> str:
        s = json.dumps({"version": DEPTH_VERSION, **self.to_dict()}, sort_keys=True)
        return hashlib.sha256(s.encode()).hexdigest()[:16]


def crop_rays(view: np.ndarray, size: int, dist: float = CAM_DIST) -> tuple[np.ndarray, np.ndarray]:
    """Origin (3,) and directions (size², 3), row-major over the crop's pixel centres, of the model
    frame's camera (``view``: ``pifu_data.view_vector``). A direction's view-axis component is 1, so a
    point ``origin + t * d`` lies at depth ``t - dist``."""
    e = math.radians(float(view[0]))
    s, c = math.sin(e), math.cos(e)
    right, down, fwd = np.array([1.0, 0, 0]), np.array([0, -c, s]), np.array([0, -s, -c])
    t = (np.arange(size) + 0.5) / size * 2 - 1  # crop coordinates of pixel centres, -1 = left / top edge
    uu, vv = np.meshgrid(t, t)  # (row, column)
    a, b = (uu.ravel() - view[2]) / view[1], (vv.ravel() - view[3]) / view[1]
    d = a[:, None] * right + b[:, None] * down + fwd
    return -dist * fwd, d


def near_far(vm: np.ndarray, f: np.ndarray, view: np.ndarray, size: int, dist: float = CAM_DIST):
    """(depth (2,size,size) near / far, hit (size,size) bool) of the model-frame mesh (vm, f)."""
    o3d = import_open3d()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(vm.astype(np.float32)), o3d.core.Tensor(f.astype(np.uint32)))
    origin, d = crop_rays(view, size, dist)
    far_t = 2.0 * dist + 2.0 * float(np.abs(vm).max())  # beyond the object along every ray
    o_front = np.broadcast_to(origin, d.shape)
    o_back = origin + far_t * d
    rays = np.concatenate([np.concatenate([o_front, d], 1), np.concatenate([o_back, -d], 1)]).astype(np.float32)
    t_hit = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().astype(np.float64)
    n = len(d)
    t_near, t_back = t_hit[:n], t_hit[n:]
    hit = np.isfinite(t_near) & np.isfinite(t_back)
    near = np.where(hit, t_near - dist, 0.0)
    far = np.where(hit, far_t - t_back - dist, 0.0)
    return np.stack([near, far]).reshape(2, size, size), hit.reshape(size, size)


def make_sample(cfg: DepthDataConfig, index: int) -> dict:
    """One sample: the ``pifu_data.make_sample`` view of shape ``index`` and its crop's near / far depths."""
    b = cfg.base
    v, f, desc, cam, mask, x = base_view(b, index)
    view = view_vector(cam, mask, b.fg_ratio)
    depth, hit = near_far(to_model_frame(v, cam), f, view, b.input_size)
    return {"x": np.round(x * 255).astype(np.uint8), "view": view, "depth": depth.astype(np.float16), "hit": hit,
            "elevation": float(cam.elevation), "desc": desc}


def ensure_data(cfg: DepthDataConfig, cache_dir=None, progress=None) -> tuple[dict, dict]:
    """(arrays, meta) of the cached set (module docstring), generated first when absent."""
    return D.cached_set(cache_root(cache_dir) / "learned" / f"depth-{cfg.hash()}",
                        lambda: row_set(cfg, make_sample, ("x", "view", "depth", "hit"), DEPTH_VERSION, progress))
