"""MeTTA's multi-view prior, behind one interface: ``zero123`` (SDS, ``zero123.py``), ``views``
(photometric + mask supervision from a view synthesizer: ``oracle`` GT renders or ``degraded`` ones)
and ``none``.

Data passed around (all images (B,H,W,...) or (H,W,...), linear RGB):

- ``render_fn(cams: Sequence[CameraTensors]) -> Rendered``: the method renders its current shape
  and texture at each camera, colour *premultiplied* (zero outside, edge-antialiased) and alpha.
- :class:`Reference`: the reference image (linear, straight colour), its mask and the learnable
  reference :class:`~.vcam.VirtualCamera`.
- :class:`NovelViews`: cameras offset from the (learnable) reference camera and their relative
  poses (d_polar, d_azimuth, d_radius) for Zero123; ``index`` names a view bank's entries.

Every prior: ``id``, ``views(ref_cam, n, generator) -> NovelViews`` (which poses it wants rendered),
``loss(render_fn, ref, cams, step) -> scalar tensor`` and ``diagnostics`` (floats of the last call).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Protocol, Sequence

import numpy as np
import torch
from torch import Tensor

from .shading import composite
from .vcam import NOVEL_AZIMUTH, NOVEL_ELEVATION, CameraTensors, VirtualCamera, wrap180
from svrbench.bench.core.color import srgb_to_linear
from svrbench.bench.render.mitsuba import RenderScene
from svrbench.bench.render.raster import RasterScene
from svrbench.methods.one2345.poses import relative_camera, source_deltas, stage1_deltas


@dataclass(frozen=True, eq=False)
class Rendered:
    """rgb (B,H,W,3) premultiplied linear colour; alpha (B,H,W) soft coverage."""

    rgb: Tensor
    alpha: Tensor


@dataclass(frozen=True, eq=False)
class Reference:
    """rgb (H,W,3) linear straight colour; mask (H,W) float 0/1; camera: the learnable reference camera."""

    rgb: Tensor
    mask: Tensor
    camera: VirtualCamera


@dataclass(frozen=True, eq=False)
class NovelViews:
    """cams: offsets of the learnable reference camera; rel (B,3): (d_polar deg, d_azimuth deg in
    [-180,180), d_radius); index (B,) long: the view-bank entries (views prior) or None."""

    cams: list[CameraTensors]
    rel: Tensor
    index: Tensor | None = None

    @classmethod
    def at(cls, ref_cam: VirtualCamera, d_elev, d_azim, index=None) -> "NovelViews":
        """Offsets (d_elev, d_azim) deg from ``ref_cam`` (same radius); relative poses as Zero123 uses."""
        de = [float(x) for x in d_elev]
        da = [float(x) for x in d_azim]
        cams = [ref_cam(e, a) for e, a in zip(de, da)]
        rel = torch.tensor([[-e, wrap180(a), 0.0] for e, a in zip(de, da)], dtype=torch.float64).reshape(-1, 3)
        return cls(cams, rel, None if index is None else torch.as_tensor(index, dtype=torch.long))

    @classmethod
    def sample(cls, ref_cam: VirtualCamera, n: int, generator: torch.Generator | None = None,
               elevation=NOVEL_ELEVATION, azimuth=NOVEL_AZIMUTH) -> "NovelViews":
        """``n`` random offsets, d_elev ~ U[elevation], d_azim ~ U[azimuth) (official ranges)."""
        u = torch.rand((n, 2), generator=generator, dtype=torch.float64)
        de = elevation[0] + (elevation[1] - elevation[0]) * u[:, 0]
        da = azimuth[0] + (azimuth[1] - azimuth[0]) * u[:, 1]
        return cls.at(ref_cam, de.tolist(), da.tolist())


RenderFn = Callable[[Sequence[CameraTensors]], Rendered]


class Prior(Protocol):
    id: str
    diagnostics: dict

    def views(self, ref_cam: VirtualCamera, n: int, generator: torch.Generator | None = None) -> NovelViews: ...

    def loss(self, render_fn: RenderFn, ref: Reference, cams: NovelViews, step: int) -> Tensor: ...


class NoPrior:
    """``none``: no novel views, zero loss."""

    id = "none"

    def __init__(self):
        self.diagnostics: dict = {}

    def views(self, ref_cam, n, generator=None) -> NovelViews:
        return NovelViews([], torch.zeros(0, 3, dtype=torch.float64))

    def loss(self, render_fn, ref, cams, step) -> Tensor:
        self.diagnostics = {}
        return torch.zeros(())


# --- view synthesizers ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Degradation:
    """Controlled inconsistency of synthesized views (emulating a diffusion model's errors):
    pose_jitter_deg: std of the Gaussian error of the pose each view was really rendered at (elevation
    and azimuth independently); color_shift: per-view per-channel gain drawn from U[1 - c, 1 + c];
    blur_px: Gaussian blur sigma (pixels) of colour and mask; erode_px: silhouette erosion (Euclidean
    distance, pixels; the colour outside the eroded mask becomes the background)."""

    pose_jitter_deg: float = 0.0
    color_shift: float = 0.0
    blur_px: float = 0.0
    erode_px: float = 0.0
    seed: int = 0

    def __post_init__(self):
        for k in ("pose_jitter_deg", "color_shift", "blur_px", "erode_px"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"Degradation.{k} must be finite and >= 0, got {v}")
        if self.color_shift >= 1:
            raise ValueError(f"Degradation.color_shift must be < 1, got {self.color_shift}")


@dataclass(frozen=True, eq=False)
class ViewBank:
    """Synthesized views: d_elev, d_azim (N,) deg (nominal offsets from the reference view);
    rgb (N,H,W,3) linear straight colour on ``background``; mask (N,H,W) float in [0,1]."""

    d_elev: np.ndarray
    d_azim: np.ndarray
    rgb: np.ndarray
    mask: np.ndarray
    background: tuple = (1.0, 1.0, 1.0)
    meta: dict = field(default_factory=dict)


POSES = ("stage1", "source")  # the views prior's bank: One-2-3-45's 8 stage-1 views, or its 32 source views
DEFAULT_POSES = "source"  # since session 20 (docs/experiments/metta.md); "stage1" until then


def default_deltas(ref_elevation_deg: float, poses: str = DEFAULT_POSES) -> tuple[np.ndarray, np.ndarray]:
    """One-2-3-45's relative poses (``one2345/poses.py``) as (d_elev, d_azim) deg: ``stage1``, the 8 stage-1
    views; ``source``, the 32 stage-2 source views its reconstruction module (and ``one2345-oracle``'s hull) sees."""
    if poses not in POSES:
        raise ValueError(f"views prior poses must be one of {', '.join(POSES)}, got {poses!r}")
    d = np.array((stage1_deltas if poses == "stage1" else source_deltas)(ref_elevation_deg), dtype=np.float64)
    return -d[:, 0], d[:, 1]


def raster_view_fn(gt_path, frame: str = "y-up") -> Callable:
    """GT renderer for :func:`gt_view_bank` with the project's rasteriser (``bench/render/raster.py``): unlit
    albedo (its sRGB converted to linear), mask = pixel-centre coverage. Fast (tens of ms a view)."""
    scene = RasterScene.from_file(gt_path, frame=frame)

    def render(cam):
        r = scene.render(cam, ("rgb", "mask"))
        return srgb_to_linear(r.rgb, np.float32), r.mask

    return render


def mitsuba_view_fn(gt_path, frame: str = "y-up", spp: int = 16) -> Callable:
    """GT renderer made as the synthetic set's reference views are (``bench/render`` mitsuba PBR under
    the benchmark lighting), composited on white in linear light; mask = render alpha >= 0.5."""
    scene = RenderScene.from_file(gt_path, frame=frame)

    def render(cam):
        r = scene.render(cam, spp=spp, outputs=("rgb", "alpha"), seed=0)
        a = r.alpha[..., None]
        return (r.rgb_linear + (1 - a)).astype(np.float32), r.alpha >= 0.5  # rgb_linear is premultiplied

    return render


def gt_view_bank(render_view: Callable, ref_camera, d_elev, d_azim, degradation: Degradation | None = None) -> ViewBank:
    """Synthesize views by rendering the GT: ``render_view(camera) -> (rgb_linear (H,W,3), mask (H,W))``
    at ``ref_camera`` (a project Camera, the *true* reference camera) moved by each (d_elev, d_azim)
    (``one2345.poses.relative_camera``). ``degradation``: see :class:`Degradation` (None = oracle)."""
    deg = degradation or Degradation()
    rng = np.random.default_rng(deg.seed)
    de, da = np.asarray(d_elev, dtype=np.float64), np.asarray(d_azim, dtype=np.float64)
    rgbs, masks, jit = [], [], []
    for e, a in zip(de, da):
        je, ja = rng.normal(0.0, deg.pose_jitter_deg, 2) if deg.pose_jitter_deg > 0 else (0.0, 0.0)
        rgb, mask = render_view(relative_camera(ref_camera, -(e + je), a + ja))
        rgbs.append(np.asarray(rgb, dtype=np.float32))
        masks.append(np.asarray(mask, dtype=np.float32))
        jit.append((je, ja))
    bank = ViewBank(de, da, np.stack(rgbs), np.stack(masks), meta={"pose_error_deg": np.array(jit)})
    return degrade(bank, deg, rng) if degradation is not None else bank


def degrade(bank: ViewBank, deg: Degradation, rng: np.random.Generator | None = None) -> ViewBank:
    """Colour shift, blur and silhouette erosion of a bank's images (pose jitter happens at render time)."""
    from scipy import ndimage

    rng = rng or np.random.default_rng(deg.seed)
    bg = np.asarray(bank.background, dtype=np.float32)
    rgb, mask = bank.rgb.copy(), bank.mask.copy()
    gains = rng.uniform(1 - deg.color_shift, 1 + deg.color_shift, (len(rgb), 3)).astype(np.float32)
    for i in range(len(rgb)):
        m = mask[i] > 0.5
        if deg.erode_px > 0:
            m = ndimage.distance_transform_edt(m) > deg.erode_px
        c = np.where(m[..., None], rgb[i] * gains[i], bg)
        a = m.astype(np.float32)
        if deg.blur_px > 0:
            c = np.stack([ndimage.gaussian_filter(c[..., k], deg.blur_px, mode="nearest") for k in range(3)], -1)
            a = ndimage.gaussian_filter(a, deg.blur_px, mode="nearest")
        rgb[i], mask[i] = c, a
    return ViewBank(bank.d_elev, bank.d_azim, rgb, mask, bank.background, {**bank.meta, "gains": gains})


class ViewsPrior:
    """``views``: L = w_rgb mean|composite(render) - I_k| + w_mask mean|alpha - M_k| over the bank
    views drawn this step (at the learnable reference camera moved by the bank's nominal offsets),
    renders composited on the bank's background in linear light."""

    def __init__(self, bank: ViewBank, kind: str = "oracle", w_rgb: float = 1.0, w_mask: float = 1.0):
        if kind not in ("oracle", "degraded"):
            raise ValueError(f"views prior kind must be 'oracle' or 'degraded', got {kind!r}")
        self.id = f"views-{kind}"
        self.bank = bank
        self.rgb = torch.from_numpy(bank.rgb)
        self.mask = torch.from_numpy(bank.mask)
        self.w_rgb, self.w_mask = float(w_rgb), float(w_mask)
        self.diagnostics: dict = {}

    def views(self, ref_cam: VirtualCamera, n: int, generator: torch.Generator | None = None) -> NovelViews:
        n = min(int(n), len(self.rgb))
        idx = torch.randperm(len(self.rgb), generator=generator)[:n]
        return NovelViews.at(ref_cam, self.bank.d_elev[idx.numpy()], self.bank.d_azim[idx.numpy()], idx)

    def silhouettes(self, ref: "Reference") -> tuple[list[CameraTensors], Tensor]:
        """Every bank view's camera (the learnable reference camera moved by its offset) and the reference
        view's, with their masks (K+1,H,W): what :func:`.silhouette.lattice_silhouette_loss` reads."""
        cams = NovelViews.at(ref.camera, self.bank.d_elev, self.bank.d_azim).cams + [ref.camera()]
        return cams, torch.cat([self.mask, ref.mask[None].to(self.mask)])

    def loss(self, render_fn, ref, cams, step) -> Tensor:
        if cams.index is None or len(cams.cams) == 0:
            return torch.zeros(())
        out = render_fn(cams.cams)
        tgt_rgb = self.rgb.index_select(0, cams.index).to(out.rgb)
        tgt_mask = self.mask.index_select(0, cams.index).to(out.alpha)
        if tgt_mask.shape != out.alpha.shape:
            raise ValueError(f"views prior: renders are {tuple(out.alpha.shape[1:])}, bank views "
                             f"{tuple(tgt_mask.shape[1:])}; render at the bank's size")
        img = composite(out.rgb, out.alpha, self.bank.background)
        l_rgb = (img - tgt_rgb).abs().mean()
        l_mask = (out.alpha - tgt_mask).abs().mean()
        self.diagnostics = {"views_rgb": l_rgb.item(), "views_mask": l_mask.item()}
        return self.w_rgb * l_rgb + self.w_mask * l_mask


__all__ = ["Rendered", "Reference", "NovelViews", "Prior", "RenderFn", "NoPrior", "Degradation", "ViewBank",
           "POSES", "DEFAULT_POSES", "default_deltas", "gt_view_bank", "degrade", "ViewsPrior"]
