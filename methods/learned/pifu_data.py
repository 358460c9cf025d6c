"""Training data of the pixel-aligned model: the same procedural views as ``data``, with query points.

Shape ``i`` is drawn exactly as :func:`data.make_sample` draws it (same shape, albedo, camera and
light, hence the same 64² network input), then, instead of a fixed grid, ``n_points`` query points
are labelled inside / outside the closed mesh (open3d ray casting) in the **camera-normalised
view-aligned frame**: ``p = view_aligned_turn(azimuth)^T (p_world - camera.target) * D / camera.radius``
with ``D = CAM_DIST`` (1.45, the training median of radius / longest side), i.e. world +Y kept, the
input camera at azimuth 0 (on +Z), at distance ``D`` from the origin, looking at it. The network's
camera is then exact: :func:`view_vector` holds what it needs to project a point into the 64² crop.
The adapter places this frame back with ``radius_over_side = D`` (``onnx_method.OnnxMethod.place``).

Points (per shape, PIFu-style): ``near_fraction`` are surface samples (area-weighted) plus Gaussian
noise of sigma ``sigmas`` (model units, half each), the rest uniform in ``[-bounds, bounds]³``.
Cached under ``<cache>/learned/pifu-<config hash>/`` (``data.npz``: x (N,S,S,4) u8, view (N,4) f32,
points (N,P,3) f16, inside (N,P) bool, elevation (N,) f32; ``meta.json``).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass

import numpy as np

from . import data as D
from .preprocess import crop_box, crop_to_input
from svrbench.bench.core.camera import fit_camera
from svrbench.bench.core.frames import view_aligned_turn
from svrbench.bench.core.paths import cache_root
from svrbench.bench.core.threads import import_open3d

PIFU_VERSION = "1"
CAM_DIST = 1.45  # camera distance in model units (radius / longest side, training median 1.4506)


@dataclass(frozen=True)
class PifuDataConfig:
    base: D.DataConfig = D.DataConfig(n_shapes=3200)
    n_points: int = 6144
    near_fraction: float = 0.75
    sigmas: tuple[float, float] = (0.015, 0.06)
    bounds: float = 0.65

    def to_dict(self) -> dict:
        d = asdict(self)
        d["base"] = self.base.to_dict()
        d["sigmas"] = list(self.sigmas)
        return d

    def hash(self) -> str:
        s = json.dumps({"version": PIFU_VERSION, **self.to_dict()}, sort_keys=True)
        return hashlib.sha256(s.encode()).hexdigest()[:16]


def view_vector(camera, mask: np.ndarray, fg_ratio: float) -> np.ndarray:
    """(4,) float32 ``[elevation_deg, k, o_u, o_v]``: a point at camera-frame (x, y, z) (OpenCV: x right,
    y down, z forward) lands at crop coordinates ``(k x / z + o_u, k y / z + o_v)`` in [-1, 1] over the
    square crop of ``mask`` (H,W) that :func:`preprocess.crop_to_input` cuts (-1 = its left / top edge).
    ``k`` = focal length / half the crop side (pixels), ``o`` = (principal point - crop centre) / half side."""
    cu, cv, side = crop_box(np.asarray(mask, bool), fg_ratio)
    half = side / 2.0
    h, w = np.asarray(mask).shape
    return np.array([camera.elevation, camera.focal_px / half, (w / 2.0 - cu) / half, (h / 2.0 - cv) / half],
                    np.float32)


def to_model_frame(points_world: np.ndarray, camera) -> np.ndarray:
    """World points (N,3) -> the camera-normalised view-aligned frame (module docstring)."""
    R = view_aligned_turn(camera.azimuth)  # model -> world rotation
    return (np.asarray(points_world, np.float64) - np.asarray(camera.target)) @ R * (CAM_DIST / camera.radius)


def surface_samples(v: np.ndarray, f: np.ndarray, n: int, rng) -> np.ndarray:
    """``n`` points (n,3) uniform by area on the triangles ``f`` of ``v``."""
    tri = v[f]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    idx = rng.choice(len(f), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    a, b, c = 1 - s, s * (1 - r2), s * r2
    t = tri[idx]
    return a[:, None] * t[:, 0] + b[:, None] * t[:, 1] + c[:, None] * t[:, 2]


def query_points(vm: np.ndarray, f: np.ndarray, cfg: PifuDataConfig, rng) -> tuple[np.ndarray, np.ndarray]:
    """Points (P,3) and inside labels (P,) bool for the model-frame mesh (vm, f)."""
    n_near = int(round(cfg.n_points * cfg.near_fraction))
    near = surface_samples(vm, f, n_near, rng)
    sig = np.where(np.arange(n_near) < n_near // 2, cfg.sigmas[0], cfg.sigmas[1])
    near = near + rng.normal(size=near.shape) * sig[:, None]
    uni = rng.uniform(-cfg.bounds, cfg.bounds, (cfg.n_points - n_near, 3))
    pts = np.concatenate([near, uni]).astype(np.float32)
    o3d = import_open3d()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(vm.astype(np.float32)), o3d.core.Tensor(f.astype(np.uint32)))
    inside = scene.compute_occupancy(o3d.core.Tensor(pts)).numpy() > 0.5
    return pts, inside


def base_view(b: D.DataConfig, index: int) -> tuple:
    """(vertices, faces, descriptor, camera, image mask (H,W), network input (S,S,4) float in [0,1]) of shape
    ``index`` drawn exactly as ``data.make_sample`` draws it (shape, albedo, camera, light)."""
    v, f, desc, rng = D.build_shape(b.seed, index, b.category_fraction, b.blob_fraction)
    colors = D._albedo(rng, v)
    el = float(rng.uniform(*b.elevation_deg))
    az = float(rng.uniform(0.0, 360.0))
    cam = D.fit_camera(v, el, az, b.fov_deg, b.image_size, b.image_size)
    rgba = D.render_input(v, f, colors, cam, rng)
    mask = rgba[..., 3] > 127
    rgb, m = crop_to_input(rgba[..., :3] / 255.0, mask, b.input_size, b.fg_ratio)
    return v, f, desc, cam, mask, np.concatenate([rgb, m[..., None].astype(np.float32)], -1)


def make_sample(cfg: PifuDataConfig, index: int) -> dict:
    """One sample: the ``data.make_sample`` view of shape ``index`` and its labelled query points."""
    b = cfg.base
    v, f, desc, cam, mask, x = base_view(b, index)
    el = float(cam.elevation)
    prng = np.random.default_rng(np.random.SeedSequence([int(b.seed), D.TRAIN_TAG, int(index), 1]))
    pts, inside = query_points(to_model_frame(v, cam), f, cfg, prng)
    return {"x": np.round(x * 255).astype(np.uint8), "view": view_vector(cam, mask, b.fg_ratio),
            "points": pts.astype(np.float16), "inside": inside, "elevation": el, "desc": desc}


def row_set(cfg, make_sample, keys: tuple[str, ...], version: str, progress=None) -> tuple[dict, dict]:
    """(arrays, meta) of ``make_sample(cfg, i)`` for every shape of ``cfg.base``: ``keys`` stacked (their bytes hashed
    into ``meta["data_hash"]``) and the elevations (N,) f32; ``meta`` also holds the config, its hash, ``version``
    and the shape descriptors."""
    rows = []
    for i in range(cfg.base.n_shapes):
        rows.append(make_sample(cfg, i))
        if progress is not None:
            progress(i + 1, cfg.base.n_shapes)
    arrays = {k: np.stack([r[k] for r in rows]) for k in keys}
    arrays["elevation"] = np.array([r["elevation"] for r in rows], np.float32)
    h = hashlib.sha256()
    for k in keys:
        h.update(k.encode())
        h.update(np.ascontiguousarray(arrays[k]).tobytes())
    return arrays, {"config": cfg.to_dict(), "config_hash": cfg.hash(), "version": version,
                    "data_hash": h.hexdigest(), "shapes": [r["desc"] for r in rows]}


def ensure_data(cfg: PifuDataConfig, cache_dir=None, progress=None) -> tuple[dict, dict]:
    """(arrays, meta) of the cached set (module docstring), generated first when absent."""
    return D.cached_set(cache_root(cache_dir) / "learned" / f"pifu-{cfg.hash()}",
                        lambda: row_set(cfg, make_sample, ("x", "view", "points", "inside"), PIFU_VERSION, progress))


def camera_projection(points: np.ndarray, view: np.ndarray, dist: float = CAM_DIST) -> tuple[np.ndarray, np.ndarray]:
    """Numpy reference of the network's projection: model-frame points (N,3), view vector (4,) ->
    crop coordinates (N,2) in [-1, 1] and depth (N,) along the view axis relative to the origin."""
    e = math.radians(float(view[0]))
    s, c = math.sin(e), math.cos(e)
    p = np.asarray(points, np.float64)
    xc = p[:, 0]
    yc = -(c * p[:, 1] - s * p[:, 2])
    depth = -(s * p[:, 1] + c * p[:, 2])
    zc = dist + depth
    uv = np.stack([view[1] * xc / zc + view[2], view[1] * yc / zc + view[3]], -1)
    return uv, depth
