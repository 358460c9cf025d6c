"""MeTTA's loss assembly with the official weights and schedules (``utils/train.py`` of the
official code; ``../shared/reviews/metta-official-settings.md`` §4).

``total = λ_prior·L_prior + λ_photo·L1(I_ref, x_ref) + λ_mask·L1(α_ref, M_ref)
         + w_sdf(it)·L_sdf-BCE + w_lap(it)·L_lap``

- photo/mask: λ = 10 each (official ``λ_rgb·10``, ``λ_mask·10``), reference view only;
- SDF edge BCE: ``w_sdf(it) = [s0 - (s0 - s1)·min(1, it / (ramp·N))]·λ_normal`` with official
  s0 = 0.6, s1 = 0.01, ramp = 0.25 (375 of 1500), λ_normal = 2: 1.2 -> 0.02;
- Laplacian (uniform, extracted-mesh vertices): ``laplace_scale·λ_lap`` = 10000·2 for
  ``it > start·N`` (official start 0.4 of the geometry range);
- prior (SDS or view supervision): λ = 1; the GT-views stand-in (``metta-views-*``) x ``views_prior`` on top
  (svrbench, not official; 1 = the same weight as SDS; docs/experiments/metta.md, session 14);
- hull: ``views_hull`` x the views' silhouettes on the SDF lattice (``silhouette.py``; svrbench, not official:
  the views stand-in only, whose masks it reads; 0 = off), its fill part x ``views_hull_fill`` within it.

``N`` = the run's iteration count. :class:`LossWeights` holds the preset values;
:func:`assemble` returns the total and a dict of float terms (unweighted) for the trace.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Mapping

import torch

from svrbench.bench.core.errors import InputError

from .config import LOSS_CHOICES


@dataclass(frozen=True)
class LossWeights:
    photo: float = 10.0
    mask: float = 10.0
    prior: float = 1.0
    views_prior: float = 1.0  # x prior when the prior is the views stand-in (not Zero123's SDS)
    views_hull: float = 0.0  # the views' silhouettes on the SDF lattice (silhouette.py; views stand-in only)
    views_hull_margin: float = 0.01  # its hinge margin (SDF units of the normalised frame)
    views_hull_fill: float = 0.0  # the term's fill part, relative (silhouette.py: the views' hull pushed inside)
    sdf_start: float = 0.6
    sdf_end: float = 0.01
    sdf_ramp: float = 0.25
    sdf_mult: float = 2.0
    laplacian: float = 20000.0
    laplacian_start: float = 0.4
    laplacian_kind: str = "uniform"

    @classmethod
    def from_mapping(cls, d: Mapping[str, object], where: str = "metta losses") -> "LossWeights":
        known = {f.name: f.type for f in fields(cls)}
        bad = sorted(set(d) - set(known))
        if bad:
            raise InputError(where, f"unknown loss keys {bad}; known: {', '.join(known)}")
        out = {}
        for k, v in d.items():
            if k in LOSS_CHOICES:
                if v not in LOSS_CHOICES[k]:
                    raise InputError(where, f"{k} must be one of {', '.join(LOSS_CHOICES[k])}, got {v!r}")
                out[k] = v
                continue
            try:
                out[k] = float(v)
            except (TypeError, ValueError):
                raise InputError(where, f"{k} must be a number, got {v!r}") from None
            if not (math.isfinite(out[k]) and out[k] >= 0):
                raise InputError(where, f"{k} must be finite and >= 0, got {v!r}")
        return cls(**out)

    def sdf_weight(self, it: int, n_iter: int) -> float:
        frac = min(1.0, it / max(self.sdf_ramp * n_iter, 1e-9))
        return (self.sdf_start - (self.sdf_start - self.sdf_end) * frac) * self.sdf_mult

    def laplacian_weight(self, it: int, n_iter: int) -> float:
        return self.laplacian if it > self.laplacian_start * n_iter else 0.0


def photo_l1(pred_rgb: torch.Tensor, ref_rgb: torch.Tensor) -> torch.Tensor:
    """Mean absolute difference of (H,W,3) images composited on the same background."""
    return (pred_rgb - ref_rgb).abs().mean()


def mask_l1(pred_alpha: torch.Tensor, ref_mask: torch.Tensor) -> torch.Tensor:
    """Mean |α - 1[M > 0.5]| over (H,W)."""
    return (pred_alpha - (ref_mask > 0.5).to(pred_alpha.dtype)).abs().mean()


def assemble(terms: Mapping[str, torch.Tensor], w: LossWeights, it: int, n_iter: int):
    """``terms``: any of photo, mask, prior, sdf, laplacian, hull (unweighted tensors). Returns
    (total tensor, {name: float unweighted}, {name: float weight})."""
    weights = {"photo": w.photo, "mask": w.mask, "prior": w.prior, "sdf": w.sdf_weight(it, n_iter),
               "laplacian": w.laplacian_weight(it, n_iter), "hull": w.views_hull}
    total = None
    for k, t in terms.items():
        if weights[k] == 0.0:
            continue
        total = weights[k] * t if total is None else total + weights[k] * t
    if total is None:
        total = next(iter(terms.values())) * 0.0
    return total, {k: float(t.detach()) for k, t in terms.items()}, weights
