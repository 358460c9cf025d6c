"""A silhouette loss on the SDF lattice (svrbench, not in the MeTTA paper or code): the views prior's masks
constrain the signed distances at every tet-grid vertex, not only the extracted surface's contour.

Why: the rasterised mask loss moves the surface only where its contour is (the antialiased edge), so material
the init lacks far from the contour is never grown and a hole the init fills is never cut (docs/experiments/
metta.md, "Never below its own supervision": the bank views stayed at 2-16x the visual hull's mask error).
Here each view's mask is area-resampled to ``res`` x ``res`` pixels (about one lattice spacing a pixel) and
every lattice point is projected into it (undeformed positions; the deformation is at most a quarter spacing):

- a pixel entirely outside the mask (mean 0): every point projecting there is outside the object, so
  ``relu(margin - sdf)`` for each of them (the visual hull's carve);
- a pixel entirely inside (mean 1): some point on its ray is inside, so ``relu(min sdf + margin)`` over the
  points projecting there that every view sees and none carves (the one nearest to being inside, within the
  views' visual hull, is pushed in: growth toward the silhouette that no other view contradicts);
- fill (weight ``fill``, relative; ``losses.views_hull_fill``, 0 = off): a point that projects into a wholly
  inside pixel of every view lies in the views' visual hull, so ``relu(sdf + margin)`` over all such points:
  the hull carved from the views is filled, and the other terms may only refine it. Concavities no silhouette
  shows (a bowl's inside) are filled with it, as the hull fills them.

Pixels the mask covers in part are not constrained. A point outside a view's image is not carved by that view,
and it is never grown or filled: the views frame the whole object, so such a point lies outside that view's cone
and so outside the hull (until version 6 "every view that sees it" counted, and rays through the object filled
a slab at the lattice's edge wherever the frame left the views' images; docs/experiments/metta.md, session 23).
The loss of a view is the carve's mean over its carved points plus the growth's mean over its inside pixels; the
term is the mean over views, plus ``fill`` x the fill's mean over the hull's points. SDF negative inside, in
the normalised object frame of :mod:`.fit` (units of that frame).

Weight ``losses.views_hull``: in the CPU preset since session 20 (1000, with ``views_hull_fill`` = 1 and the
views prior's 32 source views), 0 before; session 18 measured it with a coarser geometry hash grid (not adopted),
session 19 moved the growth inside the views' hull (until then it took any point of the ray, including points
another view carves), session 20 added the fill, session 23 kept both to points every view sees
(docs/experiments/metta.md).

:func:`hull_reach` says how far the same views' visual hull reaches, which is how MeTTA sizes its frame
(``grid.hull_bound``, :mod:`.method`).
"""

from __future__ import annotations

from typing import Sequence

import torch
from torch import Tensor

from .render import project
from .vcam import CameraTensors

EPS = 1e-6  # a coarse pixel's coverage within this of 0 or 1 counts as entirely outside / inside


def _pixels(pts: Tensor, cam: CameraTensors, res: int) -> tuple[Tensor, Tensor]:
    """Each point's pixel of a ``res`` x ``res`` image at ``cam``: its row-major index (clamped into the image)
    and whether the point projects into the image in front of the camera (only then is the index its own)."""
    uv, z = project(pts, cam, res)
    ij = torch.floor(uv).long()
    ok = (z > 0) & (ij >= 0).all(1) & (ij < res).all(1)
    return (ij[:, 1] * res + ij[:, 0]).clamp(0, res * res - 1), ok


def lattice_silhouette_loss(sdf: Tensor, points: Tensor, cams: Sequence[CameraTensors], masks: Tensor,
                            res: int, margin: float, fill: float = 0.0) -> Tensor:
    """``sdf`` (V,) at ``points`` (V,3); ``cams``: K cameras (projected without gradient); ``masks`` (K,H,W)
    in [0,1] at those cameras; ``res``: the coarse pixel grid; ``margin``: the hinge's SDF margin (>= 0);
    ``fill`` (>= 0): the weight of the fill part, ``relu(sdf + margin)`` over the points that project into
    a wholly-inside pixel of every view (the views' visual hull filled; a point outside any view's image is not
    in it)."""
    if len(cams) != masks.shape[0]:
        raise ValueError(f"lattice_silhouette_loss: {len(cams)} cameras for {masks.shape[0]} masks")
    coarse = torch.nn.functional.interpolate(masks[:, None].to(sdf.dtype), size=(res, res), mode="area")[:, 0]
    total = sdf.sum() * 0.0
    pts = points.to(sdf.dtype)
    views = []
    with torch.no_grad():
        carved = torch.zeros(len(pts), dtype=torch.bool, device=sdf.device)
        seen_all = torch.ones_like(carved)  # in every view's image: only such points can lie in the hull
        in_all = torch.ones_like(carved)
        for cam, m in zip(cams, coarse):
            pix, ok = _pixels(pts, cam, res)
            c = m.reshape(-1)[pix]
            outside, inside = ok & (c <= EPS), ok & (c >= 1.0 - EPS)
            carved |= outside
            seen_all &= ok
            in_all &= inside
            views.append((pix, outside, inside))
    for pix, outside, inside in views:
        if bool(outside.any()):
            total = total + torch.relu(margin - sdf[outside]).mean()
        grow = inside & ~carved & seen_all
        if bool(grow.any()):
            idx = pix[grow]
            low = torch.full((res * res,), float("inf"), dtype=sdf.dtype, device=sdf.device)
            low = low.scatter_reduce(0, idx, sdf[grow], reduce="amin", include_self=False)
            hit = torch.unique(idx)
            total = total + torch.relu(low[hit] + margin).mean()
    total = total / max(len(cams), 1)
    filled = in_all
    if fill > 0 and bool(filled.any()):
        total = total + fill * torch.relu(sdf[filled] + margin).mean()
    return total


def hull_reach(cams: Sequence[CameraTensors], masks: Tensor, half: float, n: int = 64, doublings: int = 3) -> float:
    """How far the views' visual hull reaches: the largest |coordinate| of the centres of an ``n``³ lattice of
    cells over ``±half`` that project, at every one of the K ``cams``, into the image and onto a mask pixel
    >= 0.5 (``masks`` (K,S,S) in [0,1]); 0.0 when no centre does. A reach within one cell of the box's edge
    doubles the box (at most ``doublings`` times), so the box does not bound the answer. Units of the
    normalised frame (as the cameras). The hull contains the object wherever the masks are exact, so the object
    reaches no further than this plus half a cell (``2 half / n``)."""
    if len(cams) != masks.shape[0]:
        raise ValueError(f"hull_reach: {len(cams)} cameras for {masks.shape[0]} masks")
    size = int(masks.shape[-1])
    for _ in range(doublings + 1):
        t = (torch.arange(n, dtype=torch.float32) + 0.5) * (2.0 * half / n) - half
        pts = torch.stack(torch.meshgrid(t, t, t, indexing="ij"), -1).reshape(-1, 3)
        with torch.no_grad():
            for cam, m in zip(cams, masks):
                pix, ok = _pixels(pts, cam, size)
                pts = pts[ok & (m.reshape(-1)[pix] >= 0.5)]
                if len(pts) == 0:
                    return 0.0
        reach = float(pts.abs().max())
        if reach < half - 2.0 * half / n:
            break
        half *= 2.0
    return reach


__all__ = ["hull_reach", "lattice_silhouette_loss"]
