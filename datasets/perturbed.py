"""A dataset whose input views are perturbed and whose GT is kept: one level of a robustness sweep.

``load_dataset("perturbed", base="synthetic", kind="jpeg", level=30, base_options={...})`` wraps any
dataset: the items keep their GT mesh and frame; the input view changes by ``kind`` at ``level``:

- ``elevation`` / ``azimuth``: the input camera moved by ``level`` degrees (elevation clipped to +-89),
  the view re-rendered from the GT (mitsuba PBR, ``REFERENCE_SPP``, seed 0, the synthetic set's rule), the
  item's camera moved with it (visible / hidden then uses the moved camera);
- ``fov``: vertical field of view ``level`` degrees, the radius refitted so the object fills the frame
  as before (``fit_camera``'s rule), re-rendered;
- ``jpeg``: the view encoded as JPEG at quality ``level`` (Pillow, 4:2:0) and decoded; mask unchanged;
- ``resolution``: the view resized to ``level`` px on the longer side (area filter; mask by nearest),
  the camera resized with it;
- ``occlusion``: a grey (0.5) box over the right ``level`` fraction (0-1) of the mask's bounding box, full
  height; the box's pixels leave the mask (what a segmenter would return);
- ``background``: the pixels outside the mask set to ``level`` 0 (black) or 1 (seeded uniform noise).

Level 0 of a camera kind, ``jpeg`` 100 and so on are still re-encoded or re-rendered: compare a sweep's
levels with each other, not with the base dataset. Each level writes its images under
``cache_dir/<base>-<kind>-<level>/`` (default ``$SVRBENCH_CACHE/perturbed``): its input files differ, so its
records have their own cache keys. Lighting is not a kind (the renderer's lighting is fixed here).
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from svrbench.bench.core.errors import InputError
from svrbench.datasets.base import Item, View

KINDS = ("elevation", "azimuth", "fov", "jpeg", "resolution", "occlusion", "background")
VERSION = "1"


def _check(kind: str, level: float) -> None:
    where = "dataset perturbed"
    if kind not in KINDS:
        raise InputError(f"{where}: kind", f"{kind!r} is not one of {', '.join(KINDS)}")
    ok = {"fov": 0 < level < 180, "jpeg": 1 <= level <= 100, "resolution": level >= 8,
          "occlusion": 0 <= level < 1, "background": level in (0, 1)}.get(kind, math.isfinite(level))
    if not ok:
        raise InputError(f"{where}: level", f"{level!r} is out of range for kind {kind!r}")


def jpeg(rgb: np.ndarray, quality: int) -> np.ndarray:
    """(H,W,3) float sRGB in [0,1] through a JPEG at ``quality`` (Pillow) and back."""
    import io

    from PIL import Image

    from svrbench.bench.core.color import to_uint8

    buf = io.BytesIO()
    Image.fromarray(to_uint8(rgb)).save(buf, format="JPEG", quality=int(quality))
    return np.asarray(Image.open(io.BytesIO(buf.getvalue())).convert("RGB"), np.float32) / 255.0


def resize(rgb: np.ndarray, mask: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Resized to ``size`` px on the longer side: colour by area averaging, mask by nearest."""
    from PIL import Image

    h, w = mask.shape
    k = size / max(h, w)
    nw, nh = max(1, round(w * k)), max(1, round(h * k))
    chans = [np.asarray(Image.fromarray(np.asarray(rgb[..., c], np.float32)).resize((nw, nh), Image.BOX)) for c in range(3)]
    m = np.asarray(Image.fromarray(mask.astype(np.uint8) * 255).resize((nw, nh), Image.NEAREST)) > 127
    return np.clip(np.stack(chans, -1), 0, 1).astype(np.float32), m


def occlude(rgb: np.ndarray, mask: np.ndarray, fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """A grey box over the right ``fraction`` of the mask's bounding box (full height); the box leaves the mask."""
    rgb, mask = rgb.copy(), mask.copy()
    if fraction <= 0 or not mask.any():
        return rgb, mask
    rows, cols = np.nonzero(mask)
    x0, x1, y0, y1 = cols.min(), cols.max() + 1, rows.min(), rows.max() + 1
    cut = x1 - int(round(fraction * (x1 - x0)))
    rgb[y0:y1, cut:x1] = 0.5
    mask[y0:y1, cut:x1] = False
    return rgb, mask


def background(rgb: np.ndarray, mask: np.ndarray, which: int, seed: int = 0) -> np.ndarray:
    """The pixels outside ``mask`` set to black (0) or seeded uniform noise (1)."""
    out = rgb.copy()
    bg = np.zeros_like(out) if which == 0 else np.random.default_rng(seed).random(out.shape).astype(out.dtype)
    out[~mask] = bg[~mask]
    return out


class PerturbedDataset:
    """See the module docstring."""

    name = "perturbed"
    frame = "y-up"

    def __init__(self, base: str = "synthetic", kind: str = "jpeg", level: float = 90, base_options: dict | None = None,
                 root: str | None = None, frame: str | None = None, seed: int = 0, cache_dir: str | None = None):
        from svrbench.bench.core.paths import cache_root
        from svrbench.datasets.registry import load_dataset

        level = float(level)
        _check(kind, level)
        opts = dict(base_options or {})
        if root is not None:
            opts["root"] = root
        if frame is not None:
            opts["frame"] = frame
        opts.setdefault("seed", seed)
        self.base = load_dataset(base, **opts)
        self.kind, self.level, self.seed = kind, level, seed
        self.version = f"{self.base.version}+{kind}={level:g}+perturbed{VERSION}"
        self.attribution = getattr(self.base, "attribution", None)
        tag = f"{self.base.name}-{kind}-{level:g}"
        self.dir = Path(cache_dir) if cache_dir else cache_root() / "perturbed" / f"{tag}-v{self.base.version}"

    def _camera(self, item: Item):
        from svrbench.bench.core.camera import fit_camera

        cam = item.camera
        if cam is None:
            raise InputError(item.id, f"kind {self.kind} needs the item's camera; it has none")
        if self.kind == "elevation":
            return replace(cam, elevation=float(np.clip(cam.elevation + self.level, -89.0, 89.0)))
        if self.kind == "azimuth":
            return replace(cam, azimuth=(cam.azimuth + self.level) % 360.0)
        if self.kind == "fov":  # same framing: the radius that keeps the object's extent in the image
            from svrbench.bench.core.meshio import load_mesh

            b = load_mesh(item.gt_path, item.gt_frame).vertices
            old = fit_camera(b, cam.elevation, cam.azimuth, cam.fov_deg, cam.width, cam.height)
            new = fit_camera(b, cam.elevation, cam.azimuth, self.level, cam.width, cam.height)
            return replace(cam, fov_deg=self.level, radius=cam.radius * new.radius / old.radius)
        return cam

    def _view(self, item: Item, base_item: Item) -> View:
        from svrbench.datasets.synthetic import REFERENCE_SPP
        from svrbench.bench.render.reference import render_reference_pbr

        if self.kind in ("elevation", "azimuth", "fov"):
            return render_reference_pbr(item.gt_path, item.gt_frame, item.camera, spp=REFERENCE_SPP)
        v = self.base.reference_view(base_item)
        rgb, mask, cam = np.asarray(v.rgb, np.float32), np.asarray(v.mask, bool), v.camera
        if self.kind == "jpeg":
            rgb = jpeg(rgb, int(self.level))
        elif self.kind == "resolution":
            rgb, mask = resize(rgb, mask, int(self.level))
            cam = None if cam is None else cam.resized(mask.shape[1], mask.shape[0])
        elif self.kind == "occlusion":
            rgb, mask = occlude(rgb, mask, self.level)
        elif self.kind == "background":
            rgb = background(rgb, mask, int(self.level), self.seed)
        return View(rgb=rgb, mask=mask, camera=cam, source=f"perturbed:{self.kind}={self.level:g}")

    def items(self) -> list[Item]:
        from svrbench.bench.core.imageio import write_view

        self.dir.mkdir(parents=True, exist_ok=True)
        out = []
        for it in self.base.items():
            if it.meta and it.meta.get("error"):
                out.append(it)
                continue
            cam = self._camera(it) if self.kind in ("elevation", "azimuth", "fov") else it.camera
            item = replace(it, camera=cam, meta={**dict(it.meta or {}), "perturbation": {"kind": self.kind,
                                                                                          "level": self.level}})
            img, msk = self.dir / f"{it.id}.png", self.dir / f"{it.id}_mask.png"
            if not (img.is_file() and msk.is_file()):
                v = self._view(item, it)
                write_view(v, img, msk)
                if self.kind == "resolution" and cam is not None:
                    item = replace(item, camera=cam.resized(v.mask.shape[1], v.mask.shape[0]))
            elif self.kind == "resolution" and cam is not None:
                from PIL import Image

                with Image.open(msk) as im:
                    item = replace(item, camera=cam.resized(*im.size))
            out.append(replace(item, image_path=str(img), mask_path=str(msk)))
        return out

    def reference_view(self, item: Item) -> View:
        from svrbench.bench.core.imageio import read_view

        return read_view(item.image_path, item.mask_path, item.camera, source=f"perturbed:{self.kind}={self.level:g}")
