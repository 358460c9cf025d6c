"""A mitsuba 3 scene per mesh, built once and rendered from any number of cameras.

Frames: the mesh is read with trimesh (node transforms applied, bench.core.meshio.read_scene) and converted
into the canonical frame (+Y up, +Z front) by bench/core/frames.py; cameras come only from bench/core/camera.py.
Per view only the sensor's ``to_world`` is updated (through ``mi.traverse``), so the scene, its textures
and, under ``llvm_ad_rgb``, the compiled kernels are reused. :meth:`RenderScene.render_views` renders many
cameras in few mitsuba calls (a ``batch`` sensor: one film, the views side by side), each call at most
``BATCH_SAMPLES`` samples, chunk k seeded ``seed + k``: the pixels depend only on the cameras, spp and seed,
so a GT and a prediction of identical geometry render identically (bench/perf/render.py ``--batch``: within
render noise of the one-call-a-view images, PSNR between the two = PSNR between two seeds).

Outputs (:class:`RenderOutput`), all (H,W[,3]) float32, row 0 = top, column 0 = left:
- ``rgb_linear``: linear radiance under the fixed lighting (lighting.py), emitters hidden (background 0),
  NaN/inf samples replaced by 0 (counted in ``nan_count``), clamped to [0, ``RADIANCE_CLAMP``]; it is
  *premultiplied* by pixel coverage (an edge pixel half covered holds half the surface's radiance);
- ``rgb_srgb``: the *straight* (un-premultiplied) sRGB colour ``srgb(min(rgb_linear / alpha, 1))``, 0 where
  alpha = 0, *not* composited: with ``alpha`` it is a straight-alpha RGBA image, as PNG stores it; composite
  with ``bench.core.color.composite`` (linear light; the same pixels as ``composite_premultiplied``);
- ``alpha``: pixel coverage in [0,1] (box filter over the pixel footprint);
- ``mask``: (H,W) bool pixel-centre mask, the rasteriser's convention (bench/render/raster.py): a separate,
  noise-free pass of one ray through each pixel centre (``grid`` sampler, 1 spp, no shading);
- ``depth``: OpenCV z-depth (along the camera's viewing axis, world units; the depth camera.project
  returns), the mean over the pixel's hit samples; 0 where alpha = 0;
- ``normal``: world-space (canonical frame) unit shading normal, mean over hit samples; 0 where alpha = 0.
Integrators: ``path`` (max_depth 6) for principled materials; ``path`` max_depth 3 (direct light + one
bounce) when every part is diffuse-only; depth/normal come from an ``aov`` integrator around it; a pass
without ``rgb`` uses a cheap inner integrator (no BSDF sampling) only to get alpha. Film: box filter.
Sampler: ``independent`` (default); ``multijitter`` (jittered strata, spp a perfect square) estimates
coverage alpha with far less noise at the same spp; ``grid`` (mitsuba ``stratified`` without jitter,
spp a perfect square) puts the samples on a regular grid, so at 1 spp the one ray per pixel goes
through the pixel centre and alpha is exactly the rasteriser's pixel-centre mask (bench/render/raster.py).
Limits: image sides 1..``MAX_IMAGE_SIDE`` (2048) px; spp 1..65536; the camera must lie outside the
scene's bounding box (else InputError).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from svrbench.bench.core.camera import Camera
from svrbench.bench.core.errors import InputError
from svrbench.bench.core.frames import frame_matrix
from svrbench.bench.core.meshio import read_scene, triangle_areas, validate_arrays, vertex_normal_sums
from svrbench.bench.core.similarity import Similarity
from svrbench.bench.core.color import straight_from_premultiplied

from svrbench.bench.render import lighting as _lighting
from svrbench.bench.render import materials as _materials
from svrbench.bench.render.variant import set_variant

OUTPUTS = ("rgb", "alpha", "mask", "depth", "normal")
DEFAULT_SPP = 32  # from bench/perf/render.py (b): ~36.5-37 dB vs 1024 spp at 256^2, ~0.1-0.13 s/frame
MAX_IMAGE_SIDE = 2048
MAX_SPP = 65536
RADIANCE_CLAMP = 64.0
BATCH_SAMPLES = 1 << 22  # samples per mitsuba call in render_views (a 256^2 view at 64 spp); bench/perf/render.py
_SAMPLER_DICTS = {"independent": {"type": "independent"}, "multijitter": {"type": "multijitter"},
                  "grid": {"type": "stratified", "jitter": False}}
SAMPLERS = tuple(_SAMPLER_DICTS)


_DISPATCH_GUARDS: dict = {}


def _keep_two_shape_instances(mi) -> None:
    """Keep one unreferenced 1-triangle mesh alive per JIT variant (it is in no scene, so no image changes).

    Dr.Jit devirtualises a call whose class has a single registered instance, and then evaluates
    ``Shape::compute_surface_interaction`` for every SIMD lane, including the lanes whose rays missed;
    with two or more instances it dispatches per instance and skips packets with no hit. For a scene
    of one mesh this makes a 256^2, 16-spp frame ~1.6x faster (bench/perf/render.py, part (c)), with
    a bit-identical image (tests/test_render.py)."""
    v = mi.variant()
    if not v.startswith("scalar") and v not in _DISPATCH_GUARDS:
        _DISPATCH_GUARDS[v] = mi.Mesh("svrbench-dispatch-guard", 3, 1)


@dataclass(frozen=True)
class RenderOutput:
    """One view. Arrays are None for outputs not asked for. ``variant`` is the mitsuba variant used."""

    rgb_linear: np.ndarray | None
    rgb_srgb: np.ndarray | None
    alpha: np.ndarray | None
    depth: np.ndarray | None
    normal: np.ndarray | None
    variant: str
    nan_count: int
    spp: int
    integrator: str
    mask: np.ndarray | None = None


@dataclass(frozen=True)
class Part:
    """One geometry: canonical-frame float32 arrays, optional UVs (mitsuba convention v down) and material."""

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    uv: np.ndarray | None
    material: _materials.Material
    colors: np.ndarray | None = None


def _vertex_normals(v: np.ndarray, f: np.ndarray, given: np.ndarray | None) -> np.ndarray:
    """Given normals where finite and non-zero, else area-weighted face normals; +Y where none exists."""
    acc = vertex_normal_sums(v, f)
    n = acc
    if given is not None and given.shape == v.shape:
        ok = np.isfinite(given).all(1) & (np.linalg.norm(given, axis=1) > 1e-6)
        n = np.where(ok[:, None], given, acc)
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    bad = ~(np.isfinite(ln[:, 0]) & (ln[:, 0] > 1e-20))
    n = np.where(bad[:, None], np.array([0.0, 1.0, 0.0]), n / np.where(bad[:, None], 1.0, ln))
    return n


def read_parts(path: str | Path, frame: str = "y-up") -> tuple[list[Part], list[str]]:
    """Read ``path`` into canonical-frame parts with materials; notes list what was changed or dropped."""
    path = Path(path)
    fm = frame_matrix(frame)
    parts, notes = [], []
    for sp in read_scene(path, frame):
        g, t, name, v, f = sp.geometry, sp.transform, sp.name, sp.vertices, sp.faces
        validate_arrays(v, f, path)
        given = None
        if "vertex_normals" in g._cache or getattr(g, "_vertex_normals", None) is not None:
            nm = np.linalg.inv(t[:3, :3]).T
            given = np.asarray(g.vertex_normals, dtype=np.float64) @ nm.T @ fm.T
        area = triangle_areas(v, f)
        keep = area > 1e-14 * float(np.ptp(v, axis=0).max()) ** 2
        if not keep.all():
            notes.append(f"{name}: {int((~keep).sum())} zero-area faces not rendered")
        f = f[keep]
        if len(f) == 0:
            continue
        visual = getattr(g, "visual", None)
        uv = getattr(visual, "uv", None)
        uv = None if uv is None or len(uv) != len(v) else np.asarray(uv, dtype=np.float64)
        mat, colors = _materials.from_visual(visual, uv is not None)
        if mat.color_attribute == "face_color" and colors is not None:
            colors = colors[keep]
        notes += [f"{name}: {n}" for n in mat.notes]
        uv_m = None
        if uv is not None and mat.textured:  # no texture lookups (and no UV buffer) without textures
            uv_m = np.stack([uv[:, 0], 1.0 - uv[:, 1]], 1)  # trimesh v up -> mitsuba v down
        parts.append(Part(v, f, _vertex_normals(v, f, given), uv_m, mat, colors))
    if not parts:
        raise InputError(path, "contains no triangles with positive area")
    return parts, notes


def transformed_parts(parts: list[Part], sim: Similarity) -> list[Part]:
    """``parts`` moved by ``sim``: vertices mapped, normals by the inverse transpose (renormalised),
    winding flipped when ``sim`` mirrors."""
    return [replace(p, vertices=sim.apply_points(p.vertices), faces=sim.apply_faces(p.faces),
                    normals=sim.apply_normals(p.normals)) for p in parts]


class RenderScene:
    """A mesh's mitsuba scene plus cached sensors and integrators. Build with :meth:`from_file`."""

    def __init__(self, parts: list[Part], notes=(), lighting: _lighting.Lighting = _lighting.Lighting(),
                 where: str = "<mesh>", sampler: str = "independent"):
        if sampler not in SAMPLERS:
            raise InputError("sampler", f"unknown sampler {sampler!r}; use one of {', '.join(SAMPLERS)}")
        self.sampler = sampler
        self.mi = set_variant()
        self.variant = self.mi.variant()
        _keep_two_shape_instances(self.mi)
        self.parts, self.notes, self.lighting, self.where = parts, list(notes), lighting, where
        allv = np.concatenate([p.vertices for p in parts])
        self.bounds = np.stack([allv.min(0), allv.max(0)])
        self.diffuse_only = all(p.material.diffuse_only for p in parts)
        d = {"type": "scene", **_lighting.emitter_dicts(self.mi, lighting)}
        for i, p in enumerate(parts):
            d[f"part{i}"] = self._mesh(i, p)
        self.scene = self.mi.load_dict(d)
        diag = float(np.linalg.norm(self.bounds[1] - self.bounds[0]))
        self._clip = (max(1e-6, 1e-4 * diag), 1e4 * max(diag, 1e-3))
        self._sensors: dict = {}
        self._integrators: dict = {}

    @classmethod
    def from_file(cls, path, frame: str = "y-up", lighting: _lighting.Lighting = _lighting.Lighting(),
                  sampler: str = "independent") -> "RenderScene":
        """Load ``path`` (declared ``frame``) into the canonical frame. ``sampler``: one of SAMPLERS."""
        parts, notes = read_parts(path, frame)
        return cls(parts, notes, lighting, str(path), sampler)

    def _mesh(self, i: int, p: Part):
        mi = self.mi
        props = mi.Properties()
        props["bsdf"] = mi.load_dict(_materials.bsdf_dict(mi, p.material))
        m = mi.Mesh(f"part{i}", len(p.vertices), len(p.faces), props=props, has_vertex_normals=True,
                    has_vertex_texcoords=p.uv is not None)
        if p.colors is not None:
            m.add_attribute(p.material.color_attribute, 3, np.ascontiguousarray(p.colors, np.float32).ravel())
        prm = mi.traverse(m)
        fl = type(prm["vertex_positions"])
        prm["vertex_positions"] = fl(np.ascontiguousarray(p.vertices, np.float32).ravel())
        prm["faces"] = type(prm["faces"])(np.ascontiguousarray(p.faces, np.uint32).ravel())
        prm["vertex_normals"] = fl(np.ascontiguousarray(p.normals, np.float32).ravel())
        if p.uv is not None:
            prm["vertex_texcoords"] = fl(np.ascontiguousarray(p.uv, np.float32).ravel())
        prm.update()
        return m

    # --- sensors and integrators ---------------------------------------------------------------------
    def _sensor(self, cam: Camera, sampler: str | None = None):
        mi = self.mi
        key = (int(cam.width), int(cam.height), float(cam.fov_deg), sampler or self.sampler)
        if key not in self._sensors:
            self._sensors[key] = mi.load_dict({
                "type": "perspective", "fov": key[2], "fov_axis": "y", "near_clip": self._clip[0],
                "far_clip": self._clip[1], "sampler": _SAMPLER_DICTS[key[3]],
                "film": {"type": "hdrfilm", "width": key[0], "height": key[1], "rfilter": {"type": "box"},
                         "pixel_format": "rgba"}})
        sensor = self._sensors[key]
        prm = mi.traverse(sensor)
        # mitsuba's camera frame: x left, y up, z forward = OpenGL (x right, y up, z back) with x, z negated
        to_world = cam.c2w_opengl() @ np.diag([-1.0, 1.0, -1.0, 1.0])
        prm["to_world"] = mi.Transform4f(to_world.tolist())
        prm.update()
        return sensor

    def _integrator(self, rgb: bool, aov: bool, spp_pass: int):
        key = (rgb, aov, spp_pass)
        if key not in self._integrators:
            if rgb:
                inner = {"type": "path", "max_depth": 3 if self.diffuse_only else 6, "hide_emitters": True}
            elif self.variant.startswith("scalar"):  # scalar path max_depth=1 reports alpha 0
                inner = {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0, "hide_emitters": True}
            else:
                inner = {"type": "path", "max_depth": 1, "hide_emitters": True}
            d = inner
            if aov:
                d = {"type": "aov", "aovs": "pp:position,nn:sh_normal", "inner": inner}
            name = inner["type"] + (f"(max_depth={inner['max_depth']})" if "max_depth" in inner else "")
            self._integrators[key] = (self.mi.load_dict(d), ("aov+" if aov else "") + name)
        return self._integrators[key]

    # --- rendering ---------------------------------------------------------------------------------
    def check_camera(self, cam: Camera) -> None:
        w, h = int(cam.width), int(cam.height)
        if max(w, h) > MAX_IMAGE_SIDE:
            raise InputError("camera", f"image size {w}x{h} exceeds the renderer's limit of {MAX_IMAGE_SIDE} px "
                                       "per side; render smaller and resample")
        pos = cam.position
        lo, hi = self.bounds
        if np.all(pos > lo) and np.all(pos < hi):
            raise InputError("camera", f"camera position {np.round(pos, 4).tolist()} is inside the object's bounding "
                                       f"box {np.round(lo, 4).tolist()}..{np.round(hi, 4).tolist()}; increase the "
                                       "radius or normalise the mesh")

    def _check_request(self, outs: tuple, spp: int | None) -> int:
        bad = [o for o in outs if o not in OUTPUTS]
        if bad or not outs:
            raise InputError("outputs", f"unknown or empty outputs {bad or outs}; choose from {', '.join(OUTPUTS)}")
        spp = DEFAULT_SPP if spp is None else int(spp)
        if not 1 <= spp <= MAX_SPP:
            raise InputError("spp", f"samples per pixel must be in 1..{MAX_SPP}, got {spp}")
        if set(outs) - {"mask"} and self.sampler != "independent" and round(spp ** 0.5) ** 2 != spp:
            raise InputError("spp", f"the {self.sampler} sampler needs a square number of samples per pixel, got {spp}")
        return spp

    def _batch_sensor(self, cams: list[Camera], sampler: str | None = None):
        """One mitsuba ``batch`` sensor over ``cams`` (equal sizes): a film ``len(cams)`` views wide, view i in
        columns [i*W, (i+1)*W). Cached by (count, size, fovs, sampler); only the ``to_world`` s change."""
        mi = self.mi
        w, h = int(cams[0].width), int(cams[0].height)
        fovs = tuple(float(c.fov_deg) for c in cams)
        key = ("batch", len(cams), w, h, fovs, sampler or self.sampler)
        film = {"type": "hdrfilm", "width": w, "height": h, "rfilter": {"type": "box"}, "pixel_format": "rgba"}
        if key not in self._sensors:
            d = {"type": "batch", "sampler": _SAMPLER_DICTS[key[5]], "film": {**film, "width": w * len(cams)}}
            for i, f in enumerate(fovs):
                # a distinct placeholder to_world each: load_dict shares equal dicts as one object
                d[f"s{i:03d}"] = {"type": "perspective", "fov": f, "fov_axis": "y", "near_clip": self._clip[0],
                                  "far_clip": self._clip[1], "film": film,
                                  "to_world": mi.ScalarTransform4f().translate([float(i), 0.0, 0.0])}
            self._sensors[key] = mi.load_dict(d)
        sensor = self._sensors[key]
        prm = mi.traverse(sensor)
        for i, cam in enumerate(cams):
            prm[f"s{i:03d}.to_world"] = mi.Transform4f((cam.c2w_opengl() @ np.diag([-1.0, 1.0, -1.0, 1.0])).tolist())
        prm.update()
        return sensor

    def _raw(self, cams: list[Camera], integ, spp: int, seed: int, sampler: str | None = None) -> list[np.ndarray]:
        """One mitsuba call for ``cams`` (equal sizes): one (H,W,C) float32 array per camera. A single camera
        uses a plain perspective sensor (the same pixels as before batching)."""
        w, h = int(cams[0].width), int(cams[0].height)
        sensor = self._sensor(cams[0], sampler) if len(cams) == 1 else self._batch_sensor(cams, sampler)
        img = np.array(self.mi.render(self.scene, sensor=sensor, integrator=integ, spp=spp, seed=seed), dtype=np.float32)
        img = img.reshape(h, w * len(cams), -1)
        return [img[:, i * w:(i + 1) * w] for i in range(len(cams))]

    def render(self, camera: Camera, spp: int | None = None, outputs=("rgb", "alpha"), seed: int = 0) -> RenderOutput:
        """Render one view; ``outputs`` is a subset of OUTPUTS. Deterministic for a given ``seed``
        (the same pixels as ``render_views([camera], ...)``)."""
        return self.render_views([camera], spp, outputs, seed)[0]

    def render_views(self, cameras: list[Camera], spp: int | None = None, outputs=("rgb", "alpha"), seed: int = 0,
                     batch_samples: int = BATCH_SAMPLES) -> list[RenderOutput]:
        """Render every camera, several views per mitsuba call (a ``batch`` sensor): cameras of one size are
        taken in order in chunks of ``max(1, batch_samples // (W*H*spp))`` views, chunk k seeded ``seed + k``.
        The pixels depend on (cameras, spp, seed, ``batch_samples``) only, so the same request on two meshes
        with identical geometry gives identical images (a GT and a perfect prediction). One camera alone is
        rendered exactly as :meth:`render` renders it."""
        outs = tuple(outputs)
        spp = self._check_request(outs, spp)
        cams = list(cameras)
        for c in cams:
            self.check_camera(c)
        want_rgb, want_aov = "rgb" in outs, "depth" in outs or "normal" in outs
        main_pass = want_rgb or want_aov or "alpha" in outs
        results: list = [None] * len(cams)
        by_size: dict = {}
        for i, c in enumerate(cams):
            by_size.setdefault((int(c.width), int(c.height)), []).append(i)
        chunk_no = 0
        for (w, h), idx in by_size.items():
            per = max(1, int(batch_samples) // (w * h * (spp if main_pass else 1)))
            for k in range(0, len(idx), per):
                part = idx[k:k + per]
                group = [cams[i] for i in part]
                masks = [None] * len(group)
                if "mask" in outs:
                    integ, _ = self._integrator(False, False, 0)
                    masks = [(np.isfinite(a[..., 3]) & (a[..., 3] >= 0.5))
                             for a in self._raw(group, integ, 1, seed + chunk_no, "grid")]
                if not main_pass:
                    for i, m in zip(part, masks):
                        results[i] = RenderOutput(None, None, None, None, None, self.variant, 0, 1,
                                                  "pixel-centre mask", m)
                else:
                    integ, name = self._integrator(want_rgb, want_aov, 0)  # mitsuba splits huge renders itself
                    raws = self._raw(group, integ, spp, seed + chunk_no)
                    for i, cam, a, m in zip(part, group, raws, masks):
                        results[i] = self._decode(a, cam, outs, spp, name, m)
                chunk_no += 1
        return results

    def _decode(self, a: np.ndarray, camera: Camera, outs: tuple, spp: int, name: str, mask) -> RenderOutput:
        """One view's raw (H,W,C) film (RGBA, then position and normal AOVs) into a :class:`RenderOutput`."""
        want_rgb, want_aov = "rgb" in outs, "depth" in outs or "normal" in outs
        finite = np.isfinite(a)
        nan_count = int((~finite).any(-1).sum())
        if nan_count:
            a = np.where(finite, a, 0.0).astype(np.float32)
        alpha = np.clip(a[..., 3], 0.0, 1.0)
        rgb_lin = rgb_s = depth = normal = None
        if want_rgb:
            rgb_lin = np.clip(a[..., :3], 0.0, RADIANCE_CLAMP)
            rgb_s = straight_from_premultiplied(rgb_lin, alpha)
        if want_aov:
            hit = alpha > 1e-6
            inv = np.where(hit, 1.0 / np.maximum(alpha, 1e-6), 0.0)[..., None]
            if "depth" in outs:
                c2w = camera.c2w_opencv()
                p = a[..., 4:7] * inv
                depth = np.where(hit, (p - c2w[:3, 3]) @ c2w[:3, 2], 0.0).astype(np.float32)
            if "normal" in outs:
                n = a[..., 7:10] * inv
                ln = np.linalg.norm(n, axis=-1, keepdims=True)
                normal = np.where(ln > 1e-8, n / np.maximum(ln, 1e-8), 0.0).astype(np.float32)
        return RenderOutput(rgb_lin, rgb_s, alpha.astype(np.float32) if "alpha" in outs or want_rgb else None,
                            depth, normal, self.variant, nan_count, spp, name, mask)
