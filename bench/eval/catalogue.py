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
    """One metric. ``kind``: geometry | image | visibility | health | normal_map; ``capped``: values may sit at
    a cap (PSNR of equal images); ``higher_is_better`` None: a descriptive column (a count, a share), no best."""

    name: str
    kind: str
    higher_is_better: bool | None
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
    # visible vs hidden GT surface (eval.visibility): "visible:<metric>" / "hidden:<metric>" keys, plus
    MetricInfo("visible_share", "visibility", None, "GT visible", "% of GT samples"),
    # mesh health of the prediction file (metrics.health), per record; flags as 100 (yes) / 0 (no)
    MetricInfo("watertight", "health", True, "Watertight", "%"),
    MetricInfo("edge_manifold", "health", True, "Edge-manifold", "%"),
    MetricInfo("non_manifold_edges", "health", False, "Non-manifold edges", "count"),
    MetricInfo("components", "health", False, "Components", "count"),
    MetricInfo("floater_share", "health", False, "Floaters", "% of area"),
    MetricInfo("self_intersections", "health", False, "Self-intersecting faces", "count"),
    MetricInfo("degenerate_faces", "health", False, "Degenerate faces", "count"),
    MetricInfo("triangles", "health", None, "Triangles", "count"),
    MetricInfo("vertices", "health", None, "Vertices", "count"),
    MetricInfo("has_uv", "health", None, "UVs", "%"),
    MetricInfo("has_texture", "health", None, "Texture", "%"),
    MetricInfo("file_mb", "health", None, "File", "MB"),
    # normal maps at a rig (eval.normalmaps); "sharp:<metric>" on the GT's sharp-edge pixels
    MetricInfo("normal_angle", "normal_map", False, "NAE", "degrees"),
    MetricInfo("normal_acc", "normal_map", True, "N-acc", "% of pixels"),
    MetricInfo("normal_psnr", "normal_map", True, "N-PSNR", "dB", capped=True),
)
METRICS: dict[str, MetricInfo] = {m.name: m for m in CATALOGUE}
GEOMETRY_METRICS: tuple[str, ...] = tuple(m.name for m in CATALOGUE if m.kind == "geometry")
IMAGE_METRICS: tuple[str, ...] = tuple(m.name for m in CATALOGUE if m.kind == "image")
CAPPED_METRICS: tuple[str, ...] = tuple(m.name for m in CATALOGUE if m.capped)
HIGHER_IS_BETTER: dict[str, bool | None] = {m.name: m.higher_is_better for m in CATALOGUE}
HEALTH_METRICS: tuple[str, ...] = tuple(m.name for m in CATALOGUE if m.kind == "health")
NORMAL_MAP_METRICS: tuple[str, ...] = tuple(m.name for m in CATALOGUE if m.kind == "normal_map")
#: the geometry metrics a ``[visibility]`` table may split into visible / hidden parts
VISIBILITY_PART_METRICS: tuple[str, ...] = ("accuracy", "completeness", "chamfer_l1", "fscore")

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


VARIANTS = ("native", "visible", "hidden", "sharp")  # key prefixes: "native:chamfer_l1" the unaligned value of an
# aligning protocol; "visible:" / "hidden:" on the GT surface seen / not seen from the input camera; "sharp:" a
# normal-map metric on the GT's sharp-edge pixels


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
