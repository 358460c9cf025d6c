"""The metric catalogue: every metric the project reports, with its kind, direction, label and unit.

The one owner of metric names: protocols validate against it, the evaluation fills records in its
order, ``--metrics`` expands its aliases, and tables take labels, arrows and capping from it.
"""

from __future__ import annotations

from dataclasses import dataclass

from svrbench.bench.core.errors import InputError
from svrbench.bench.core.registry import suggest
from svrbench.metrics.image import PSNR_CAP_DB  # noqa: F401  (rig means cap inf dB here; tables count capped cells)


@dataclass(frozen=True)
class MetricInfo:
    """One metric. ``kind``: geometry | image; ``capped``: values may sit at a cap (PSNR of equal images)."""

    name: str
    kind: str
    higher_is_better: bool
    label: str
    unit: str = ""
    capped: bool = False


CATALOGUE: tuple[MetricInfo, ...] = (
    MetricInfo("accuracy", "geometry", False, "Acc", "protocol units"),
    MetricInfo("completeness", "geometry", False, "Comp", "protocol units"),
    MetricInfo("chamfer_l1", "geometry", False, "CD-L1", "protocol units"),
    MetricInfo("chamfer_l2", "geometry", False, "CD-L2", "protocol units²"),
    MetricInfo("fscore", "geometry", True, "F", "%"),
    MetricInfo("normal_consistency", "geometry", True, "NC"),
    MetricInfo("hausdorff", "geometry", False, "HD", "protocol units"),
    MetricInfo("volume_iou", "geometry", True, "Vol-IoU"),
    MetricInfo("psnr", "image", True, "PSNR", "dB", capped=True),
    MetricInfo("psnr_masked", "image", True, "PSNR-m", "dB", capped=True),
    MetricInfo("ssim", "image", True, "SSIM"),
    MetricInfo("mask_iou", "image", True, "Mask-IoU"),
    MetricInfo("lpips", "image", False, "LPIPS"),
    MetricInfo("clip", "image", True, "CLIP"),
    MetricInfo("clip_min", "image", True, "CLIP-min"),
)
METRICS: dict[str, MetricInfo] = {m.name: m for m in CATALOGUE}
GEOMETRY_METRICS: tuple[str, ...] = tuple(m.name for m in CATALOGUE if m.kind == "geometry")
IMAGE_METRICS: tuple[str, ...] = tuple(m.name for m in CATALOGUE if m.kind == "image")
CAPPED_METRICS: tuple[str, ...] = tuple(m.name for m in CATALOGUE if m.capped)
HIGHER_IS_BETTER: dict[str, bool] = {m.name: m.higher_is_better for m in CATALOGUE}

#: ``--metrics`` shorthands -> the metrics they stand for.
ALIASES: dict[str, tuple[str, ...]] = {
    "chamfer": ("accuracy", "completeness", "chamfer_l1", "chamfer_l2"),
    "cd": ("chamfer_l1", "chamfer_l2"),
    "f": ("fscore",), "f1": ("fscore",), "normals": ("normal_consistency",), "nc": ("normal_consistency",),
    "iou": ("volume_iou",),
}


def expand_metric_names(names, where: str) -> tuple[str, ...]:
    """Metric names (aliases expanded, duplicates dropped, order kept); InputError with a did-you-mean."""
    out: list[str] = []
    for n in names:
        n = str(n).strip().lower()
        if not n:
            continue
        for m in ALIASES.get(n, (n,)):
            if m not in METRICS:
                raise InputError(where, f"unknown metric {n!r}{suggest(n, [*METRICS, *ALIASES])}")
            if m not in out:
                out.append(m)
    if not out:
        raise InputError(where, "no metrics named")
    return tuple(out)


VARIANTS = ("native",)  # key prefixes ("native:chamfer_l1"): the unaligned value of an aligning protocol


def split_variant(key: str) -> tuple[str, str]:
    """``"native:fscore@0.05"`` -> ``("native", "fscore@0.05")``; keys without a variant -> ``("", key)``."""
    head, sep, rest = key.partition(":")
    return (head, rest) if sep and head in VARIANTS else ("", key)


def metric_label(key: str) -> str:
    """``"fscore@0.05"`` -> ``"F@0.05"``; ``"chamfer_l1"`` -> ``"CD-L1"``; ``"native:fscore@0.05"`` ->
    ``"F@0.05 (native)"``; unknown keys unchanged."""
    variant, key = split_variant(key)
    base, _, thr = key.partition("@")
    label = METRICS[base].label if base in METRICS else base
    label = f"{label}@{thr}" if thr else label
    return f"{label} ({variant})" if variant else label


def metric_rank(key: str) -> int:
    """Position of a (flat) metric key's base name in the catalogue; unknown names sort last."""
    base = split_variant(key)[1].partition("@")[0]
    names = [m.name for m in CATALOGUE]
    return names.index(base) if base in names else len(names)


def metric_direction(key: str) -> bool | None:
    """True when higher is better for a flat key (variants included), None when unknown."""
    return HIGHER_IS_BETTER.get(split_variant(key)[1].partition("@")[0])
