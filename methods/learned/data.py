"""The training split of the procedural generator: shapes, rendered inputs and occupancy targets.

Shapes (``n_shapes``; a fraction ``blob_fraction`` (default 0) smooth unions of superquadrics
(``blobs``), and of the others a fraction ``category_fraction`` from the synthetic set's category builders
``datasets/synthetic/_shapes.py`` with their randomised part dimensions, the rest random unions of 2-5
primitives -- boxes, cylinders, cones, spheres, tori -- attached to each other's bounding boxes),
each with a random albedo (one colour, or two mixed along a random direction) and one view:

- camera: elevation uniform in ``elevation_deg`` (-10..45), azimuth uniform in [0, 360), the
  synthetic set's fov (49.1°), radius fitted by :func:`svrbench.bench.core.camera.fit_camera` (the rule
  ``bench/render/reference.py`` uses for the synthetic set), ``image_size``² (128);
- image: the rasteriser's albedo (``bench/render/raster.py``) times a random Lambert shading
  (ambient 0.35-0.6, light near the camera) on white, stored as RGBA uint8 (alpha = mask), and the
  network input made from it by :func:`preprocess.crop_to_input` (``input_size``², ``fg_ratio``);
- target: occupancy of ``grid``³ voxel centres over ``[-bounds, bounds]³`` in the **view-aligned
  frame**: world +Y kept, rotated about +Y so the camera sits at azimuth 0 (+Z, as One-2-3-45 writes
  its meshes), centred on that frame's bbox centre and scaled so its longest bbox side is 1; array
  index ``[i, j, k]`` = (x, y, z). Plus the camera elevation (degrees).

Disjoint from the benchmark by construction -- every draw comes from
``SeedSequence([seed, TRAIN_TAG, index])``, a stream that ``bench.render.reference.stable_seed`` (entropy
``[seed, sha256(key)]``) never produces -- and by test (``benchmark_signatures`` vs
``train_signatures``). Cached under ``<cache>/learned/train-<config hash>/`` (``data.npz`` +
``meta.json`` with the data hash); the same config gives the same arrays on the same machine.
"""

from __future__ import annotations

import colorsys
import hashlib
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .blobs import blob_mesh
from .preprocess import crop_to_input
from svrbench.bench.core.camera import fit_camera
from svrbench.bench.core.frames import to_canonical
from svrbench.bench.core.jsonio import atomic_path
from svrbench.bench.core.paths import cache_root
from svrbench.bench.core.threads import import_open3d
from svrbench.bench.render.raster import RasterScene
from svrbench.bench.render.reference import stable_seed
from svrbench.datasets.synthetic import _shapes as S
from svrbench.datasets.synthetic import object_specs
from svrbench.datasets.synthetic._shapes import CATEGORIES

TRAIN_TAG = int.from_bytes(hashlib.sha256(b"svrbench.methods.learned/train-split").digest()[:8], "little")
DATA_VERSION = "1"


@dataclass(frozen=True)
class DataConfig:
    """What the training set is; its hash names the cache folder."""

    n_shapes: int = 3000
    seed: int = 0
    category_fraction: float = 0.6
    image_size: int = 128
    input_size: int = 64
    fg_ratio: float = 0.85
    grid: int = 32
    bounds: float = 0.55
    fov_deg: float = 49.1
    elevation_deg: tuple[float, float] = (-10.0, 45.0)
    blob_fraction: float = 0.0

    def to_dict(self) -> dict:
        """The config as JSON; ``blob_fraction`` only when set, so sets made before it keep their hash."""
        d = asdict(self)
        d["elevation_deg"] = list(self.elevation_deg)
        if not self.blob_fraction:
            del d["blob_fraction"]
        return d

    def hash(self) -> str:
        s = json.dumps({"version": DATA_VERSION, **self.to_dict()}, sort_keys=True)
        return hashlib.sha256(s.encode()).hexdigest()[:16]


def shape_rng(seed: int, index: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), TRAIN_TAG, int(index)]))


# --- shapes ------------------------------------------------------------------------------------
def _composition(rng) -> tuple[object, dict]:
    """A union of 2-5 random primitives in manifold3d's z-up frame, each attached to the bbox of
    what is already there (sides or top, overlapping a little so the union is one solid)."""
    import manifold3d as m3

    scale = float(np.exp(rng.uniform(np.log(0.1), np.log(2.0))))

    def prim(cx, cy, z0):
        kind = int(rng.integers(0, 5))
        a, b, c = (float(x) for x in rng.uniform(0.15, 1.0, 3) * scale)
        if kind == 0:
            p = S.box(0, 0, 0, a, b, c)
        elif kind == 1:
            p = S.cyl(0, 0, 0, a / 2, c, seg=32)
        elif kind == 2:
            p = S.cyl(0, 0, 0, a / 2, c, r2=a / 2 * float(rng.uniform(0.0, 0.6)), seg=32)
        elif kind == 3:
            p = m3.Manifold.sphere(a / 2, 32).translate((0, 0, a / 2))
        else:
            p = S.ring(0, 0, 0, a / 2, a / 2 * float(rng.uniform(0.15, 0.35)), seg=32).translate((0, 0, a / 6))
        if rng.random() < 0.3:  # lie it on its side
            p = p.rotate((90.0, 0.0, 0.0))
        p = p.rotate((0.0, 0.0, float(rng.uniform(0, 90))))
        bb = p.bounding_box()
        return p.translate((cx - (bb[0] + bb[3]) / 2, cy - (bb[1] + bb[4]) / 2, z0 - bb[2])), kind

    parts, kinds = [], []
    p, k = prim(0.0, 0.0, 0.0)
    parts.append(p)
    kinds.append(k)
    for _ in range(int(rng.integers(1, 5))):
        lo = np.min([q.bounding_box()[:3] for q in parts], 0)
        hi = np.max([q.bounding_box()[3:] for q in parts], 0)
        side = int(rng.integers(0, 5))  # 0..3: +-x, +-y side; 4: on top
        u, w = rng.uniform(0.2, 0.8, 2)
        if side == 4:
            q, k = prim(lo[0] + u * (hi[0] - lo[0]), lo[1] + w * (hi[1] - lo[1]), hi[2] - 0.02 * scale)
        else:
            q, k = prim(0.0, 0.0, lo[2] + w * 0.5 * (hi[2] - lo[2]))
            qb = q.bounding_box()
            half = np.array([(qb[3] - qb[0]) / 2, (qb[4] - qb[1]) / 2])
            ax, sgn = side // 2, 1 if side % 2 == 0 else -1
            pos = [lo[0] + u * (hi[0] - lo[0]), lo[1] + u * (hi[1] - lo[1])]
            pos[ax] = (hi[ax] if sgn > 0 else lo[ax]) + sgn * half[ax] * 0.6  # 40% overlap
            q = q.translate((pos[0], pos[1], 0.0))
        parts.append(q)
        kinds.append(k)
    return S.union(parts), {"scale": round(scale, 4), "primitives": kinds}


def build_shape(seed: int, index: int, category_fraction: float = 0.6, blob_fraction: float = 0.0):
    """Canonical (+Y up, resting on y=0, centred in x/z) vertices (V,3), faces (F,3), descriptor, and
    the shape's rng (positioned after the shape draws, for the material and camera). With
    ``blob_fraction`` 0 no draw is spent on the blob choice, so such sets are those made before it."""
    rng = shape_rng(seed, index)
    if blob_fraction and rng.random() < blob_fraction:
        v, f, extra = blob_mesh(rng)
        v, f, sha = _canonical_arrays(v, f)
        return v, f, {"kind": "blob", "category": "blob", "style": -1, **extra, "geometry_sha256": sha}, rng
    return _build(rng, list(CATEGORIES), category_fraction)


def _build(rng, cats, category_fraction: float = 0.6):
    if rng.random() < category_fraction:
        cat = cats[int(rng.integers(0, len(cats)))]
        builder, n_styles, _ = CATEGORIES[cat]
        style = int(rng.integers(0, n_styles))
        solid, dims = builder(rng, style)
        desc = {"kind": "category", "category": cat, "style": style,
                "dims": {k: float(v) for k, v in dims.items()}}
    else:
        solid, extra = _composition(rng)
        desc = {"kind": "composition", "category": "composition", "style": -1, **extra}
    v, f, desc["geometry_sha256"] = _canonical(solid)
    return v, f, desc, rng


def _canonical(solid) -> tuple[np.ndarray, np.ndarray, str]:
    """Canonical vertices (resting on y=0, centred in x/z), faces and a geometry hash of a manifold."""
    mesh = solid.to_mesh()
    return _canonical_arrays(np.asarray(mesh.vert_properties, np.float64)[:, :3], np.asarray(mesh.tri_verts, np.int64))


def _canonical_arrays(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray, str]:
    """The same for z-up arrays (V,3), (F,3)."""
    v, f = to_canonical(v, f, "z-up")
    lo, hi = v.min(0), v.max(0)
    v = v - np.array([(lo[0] + hi[0]) / 2, lo[1], (lo[2] + hi[2]) / 2])
    return v, f, hashlib.sha256(np.round(v, 6).tobytes() + f.tobytes()).hexdigest()[:16]


def _albedo(rng, v: np.ndarray) -> np.ndarray:
    """Per-vertex sRGB colours (V,3): one random colour or two mixed along a random direction."""
    def col():
        return np.array(colorsys.hsv_to_rgb(rng.random(), rng.uniform(0, 0.9), rng.uniform(0.25, 0.95)))

    c0 = col()
    if rng.random() < 0.5:
        return np.tile(c0, (len(v), 1))
    d = rng.normal(size=3)
    t = (v - v.mean(0)) @ (d / np.linalg.norm(d))
    t = (t - t.min()) / max(float(np.ptp(t)), 1e-9)
    sharp = rng.random() < 0.5
    w = (t > rng.uniform(0.3, 0.7)).astype(float) if sharp else t
    return c0 * (1 - w[:, None]) + col() * w[:, None]


def view_frame(v: np.ndarray, azimuth: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Vertices in the view-aligned normalised frame, and (centre (3,), longest side) of the rotated
    bbox: ``v_n = (R_y(-azimuth) v - centre) / side``."""
    a = math.radians(azimuth)
    R = np.array([[math.cos(a), 0.0, -math.sin(a)], [0.0, 1.0, 0.0], [math.sin(a), 0.0, math.cos(a)]])  # R_y(-a)
    r = v @ R.T
    lo, hi = r.min(0), r.max(0)
    c, s = 0.5 * (lo + hi), float((hi - lo).max())
    return (r - c) / s, c, s


def grid_points(n: int, bounds: float) -> np.ndarray:
    """Voxel centres (n³,3), index order (x, y, z) with z fastest, over [-bounds, bounds]³."""
    t = (np.arange(n) + 0.5) / n * 2 * bounds - bounds
    return np.stack(np.meshgrid(t, t, t, indexing="ij"), -1).reshape(-1, 3)


def occupancy(vn: np.ndarray, f: np.ndarray, n: int, bounds: float, sub: int = 2) -> np.ndarray:
    """(n,n,n) uint8: how many of the ``sub``³ regularly spaced points of each voxel lie inside the
    closed mesh (open3d ray casting); count / sub³ is the soft target (thin parts keep some mass)."""
    o3d = import_open3d()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(vn.astype(np.float32)), o3d.core.Tensor(f.astype(np.uint32)))
    t = (np.arange(n * sub) + 0.5) / (n * sub) * 2 * bounds - bounds
    pts = np.stack(np.meshgrid(t, t, t, indexing="ij"), -1).reshape(-1, 3).astype(np.float32)
    occ = scene.compute_occupancy(o3d.core.Tensor(pts)).numpy().reshape(n, sub, n, sub, n, sub)
    return occ.sum((1, 3, 5)).astype(np.uint8)


def render_input(v, f, colors, camera, rng) -> np.ndarray:
    """RGBA uint8 (H,W,4): albedo x Lambert shading on white, alpha = mask."""
    scene = RasterScene.from_arrays(v, f, colors=colors)
    out = scene.render(camera, ("rgb", "normal", "mask"))
    c2w = camera.c2w_opengl()
    light = c2w[:3, 2] + rng.uniform(-0.8, 0.8) * c2w[:3, 0] + rng.uniform(-0.2, 0.9) * c2w[:3, 1]
    light /= np.linalg.norm(light)
    amb = rng.uniform(0.35, 0.6)
    shade = amb + (1 - amb) * np.clip(out.normal @ light, 0.0, 1.0)
    rgb = np.where(out.mask[..., None], out.rgb * shade[..., None], 1.0)
    rgba = np.concatenate([rgb, out.mask[..., None].astype(np.float32)], -1)
    return np.round(np.clip(rgba, 0, 1) * 255).astype(np.uint8)


def make_sample(cfg: DataConfig, index: int) -> dict:
    """One training sample (see the module docstring)."""
    v, f, desc, rng = build_shape(cfg.seed, index, cfg.category_fraction, cfg.blob_fraction)
    colors = _albedo(rng, v)
    el = float(rng.uniform(*cfg.elevation_deg))
    az = float(rng.uniform(0.0, 360.0))
    cam = fit_camera(v, el, az, cfg.fov_deg, cfg.image_size, cfg.image_size)
    rgba = render_input(v, f, colors, cam, rng)
    rgb, m = crop_to_input(rgba[..., :3] / 255.0, rgba[..., 3] > 127, cfg.input_size, cfg.fg_ratio)
    x = np.concatenate([rgb, m[..., None].astype(np.float32)], -1)
    vn, _, side = view_frame(v, az)
    occ = occupancy(vn, f, cfg.grid, cfg.bounds)
    return {"rgba": rgba, "x": np.round(x * 255).astype(np.uint8), "occ": occ, "elevation": el, "azimuth": az,
            "radius_over_side": cam.radius / side, "desc": desc}


# --- the cached set ----------------------------------------------------------------------------
def data_dir(cfg: DataConfig, cache_dir=None) -> Path:
    return cache_root(cache_dir) / "learned" / f"train-{cfg.hash()}"


def data_hash(arrays: dict) -> str:
    h = hashlib.sha256()
    for k in ("x", "occ", "elevation"):
        h.update(k.encode())
        h.update(np.ascontiguousarray(arrays[k]).tobytes())
    return h.hexdigest()


def generate(cfg: DataConfig, progress=None) -> tuple[dict, list[dict]]:
    """All samples as stacked arrays (rgba (N,H,W,4) u8, x (N,S,S,4) u8, occ (N,n³) u8 inside-counts of 2³ sub-points,
    elevation/azimuth/radius_over_side (N,) f32) and the per-shape descriptors."""
    rows, descs = [], []
    for i in range(cfg.n_shapes):
        s = make_sample(cfg, i)
        rows.append(s)
        descs.append(s["desc"])
        if progress is not None:
            progress(i + 1, cfg.n_shapes)
    arrays = {"rgba": np.stack([r["rgba"] for r in rows]), "x": np.stack([r["x"] for r in rows]),
              "occ": np.stack([r["occ"].reshape(-1) for r in rows]),
              **{k: np.array([r[k] for r in rows], np.float32) for k in ("elevation", "azimuth", "radius_over_side")}}
    return arrays, descs


def cached_set(out: Path, build) -> tuple[dict, dict]:
    """(arrays, meta) of the set cached in ``out`` (``data.npz``, then ``meta.json``, written last: it marks the
    set complete); ``build() -> (arrays, meta)`` makes it first when absent. Every training set uses this."""
    if (out / "meta.json").exists():
        with np.load(out / "data.npz") as z:
            arrays = {k: z[k] for k in z.files}
        return arrays, json.loads((out / "meta.json").read_text())
    arrays, meta = build()
    with atomic_path(out / "data.npz") as tmp:
        np.savez(tmp, **arrays)
    (out / "meta.json").write_text(json.dumps(meta) + "\n")
    return arrays, meta


def ensure_data(cfg: DataConfig, cache_dir=None, progress=None) -> tuple[dict, dict]:
    """(arrays, meta) of the cached set, generating it first when absent. ``meta`` holds the config,
    the data hash and the shape descriptors."""
    def build():
        arrays, descs = generate(cfg, progress)
        return arrays, {"config": cfg.to_dict(), "config_hash": cfg.hash(), "version": DATA_VERSION,
                        "data_hash": data_hash(arrays), "shapes": descs}

    return cached_set(data_dir(cfg, cache_dir), build)


def occ_fraction(occ: np.ndarray, n: int) -> np.ndarray:
    """(N, n³) u8 inside-counts -> (N, n, n, n) float32 occupied fraction in [0, 1]."""
    return (occ.reshape(-1, n, n, n).astype(np.float32) / 8.0)


# --- disjointness from the benchmark -----------------------------------------------------------
def benchmark_signatures(seed: int = 0) -> list[dict]:
    """(category, style, dims, geometry hash) of every benchmark object (the synthetic set at ``seed``),
    drawn the way ``datasets/synthetic.build_object`` draws them, hashed the way training shapes are."""
    out = []
    for _, cat, style in object_specs():
        solid, dims = CATEGORIES[cat][0](stable_seed(f"{cat}/{style}", seed), style)
        out.append({"category": cat, "style": style, "dims": {k: float(x) for k, x in dims.items()},
                    "geometry_sha256": _canonical(solid)[2]})
    return out


def same_shape(a: dict, b: dict, rel: float = 1e-6) -> bool:
    """Same category, style and part dimensions (to ``rel``: 1e-6 = the same draw, up to rounding).
    Near neighbours are expected in a continuous distribution (e.g. one of the 3,200 training shapes, a
    mug, is within 0.07% of benchmark mug_00's two dimensions) and are not the same shape."""
    if a.get("category") != b.get("category") or a.get("style") != b.get("style"):
        return False
    da, db = a.get("dims", {}), b.get("dims", {})
    return set(da) == set(db) and all(abs(da[k] - db[k]) <= rel * max(abs(db[k]), 1e-9) for k in da)
