"""The settings of an alignment search (:mod:`svrbench.bench.eval.align`): one frozen type, validated at
construction and read from a protocol's ``[alignment]`` table with errors naming the key."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Mapping

import numpy as np

from svrbench.bench.core.errors import InputError

CRITERIA = ("fscore", "chamfer", "inliers")
MODES = ("yaw", "so3", "fixed", "zeroshape_grid", "matchpropmesh_grid")  # "none" = no [alignment] table; the grids: eval.gridsearch
SCALE_REFERENCES = ("rms", "none")


def log_scales(lo: float, hi: float, count: int) -> tuple[float, ...]:
    """``count`` log-spaced scale factors from ``lo`` to ``hi`` (inclusive)."""
    return tuple(float(v) for v in np.geomspace(lo, hi, count))


@dataclass(frozen=True)
class AlignSettings:
    """Search and ICP settings; distances in the units of the normalised inputs (longest side 1).

    ``scales``: factors applied to the prediction on top of the scale reference ``scale_reference``
    (``"rms"``: the RMS-radius ratio of the two sets; ``"none"``: 1); ``scale_margin``: how far beyond the
    searched factors ICP may take the scale. ``criterion`` (``"fscore"``, ``"chamfer"``, ``"inliers"``): how
    results are ranked, at ``inlier_threshold`` (module docstring). ``coarse_threshold``: truncation of the so3
    coarse score. Point counts (<= 0: all): ``sweep_points`` (the yaw sweep's ICP queries, ``sweep_iter``
    iterations), ``coarse_points`` (its ranking, the so3 coarse scores and the search ICPs' queries),
    ``medium_points`` (ranking and refinement of the best basins), ``final_points`` (the fields, the finalists'
    comparison). ``field_cells``: voxels along the longest side of the GT's field. ``top_k`` starts, distinct by
    ``diversity_deg`` / ``diversity_scale``; ``refine_k`` basins within ``refine_margin`` points of the best
    are refined. ``naive_grid``: run :func:`naive_grid_align` (ICP from every candidate) instead. ``mode``:
    ``"yaw"``, ``"so3"`` (``so3_steps`` = azimuth x elevation x roll) or ``"fixed"`` (``fixed_rotation_deg`` =
    (azimuth, elevation, roll), centroids matched, no search, no ICP). ``icp_scale``: ICP fits a scale too, or
    keeps each start's. ``icp_threshold``: the ICP's inlier distance; ``icp_tolerance``: the relative decrease
    of the ICP objective below which the refinements stop; ``search_icp_tolerance``: the same for the sweep and
    the search ICPs. ``certify_k``, ``certify_tol`` (points): the certificate's denser check.
    """

    scales: tuple[float, ...] = log_scales(1 / 1.4, 1.4, 5)
    scale_reference: str = "rms"
    scale_margin: float = 1.5
    yaw_step_deg: float = 10.0
    mirror: bool = False
    inlier_threshold: float = 0.05
    coarse_threshold: float = 0.1
    icp_threshold: float = 0.1
    icp_max_iter: int = 50
    icp_scale: bool = True
    icp_tolerance: float = 1e-6
    search_icp_tolerance: float = 1e-4
    sweep_points: int = 250
    sweep_iter: int = 8
    coarse_points: int = 1000
    medium_points: int = 5000
    final_points: int = 20000
    field_cells: int = 128
    top_k: int = 8
    diversity_deg: float = 30.0
    diversity_scale: float = 1.25
    criterion: str = "fscore"
    refine_k: int = 8
    refine_margin: float = 5.0
    certify_k: int = 2
    certify_tol: float = 0.5
    naive_grid: bool = False
    seed: int = 0
    mode: str = "yaw"
    so3_steps: tuple[int, ...] = (12, 7, 12)
    fixed_rotation_deg: tuple[float, ...] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        object.__setattr__(self, "scales", tuple(float(s) for s in self.scales))
        object.__setattr__(self, "so3_steps", tuple(self.so3_steps))
        object.__setattr__(self, "fixed_rotation_deg", tuple(float(v) for v in self.fixed_rotation_deg))
        _validate(self, "alignment")

    @property
    def yaws(self) -> tuple[float, ...]:
        """Yaw angles searched, degrees: 0, step, 2·step, ... < 360."""
        n = max(1, int(math.ceil(360.0 / self.yaw_step_deg - 1e-9)))
        return tuple(float(i * self.yaw_step_deg) for i in range(n))

    @classmethod
    def from_mapping(cls, d: Mapping[str, Any], where: str = "alignment") -> "AlignSettings":
        """Settings from a TOML ``[alignment]`` table; unknown keys and bad values raise InputError.

        ``scales`` is a list of positive numbers or a table ``{min, max, count}`` (log-spaced).
        """
        if not isinstance(d, Mapping):
            raise InputError(where, f"must be a table, got {type(d).__name__}")
        known = {f.name: f for f in fields(cls)}
        kwargs: dict[str, Any] = {}
        for key, value in d.items():
            if key not in known:
                raise InputError(where, f"unknown key {key!r}; known keys: {', '.join(known)}")
            kwargs[key] = _coerce(key, value, f"{where}.{key}")
        try:
            out = cls(**kwargs)
        except InputError as e:
            raise InputError(f"{where}.{e.where.split('.', 1)[-1]}", e.problem) from None
        return out


_BOOLS = ("mirror", "icp_scale", "naive_grid")
_INTS = ("icp_max_iter", "sweep_points", "sweep_iter", "coarse_points", "medium_points", "final_points", "top_k", "seed", "field_cells",
         "certify_k", "refine_k")
_FLOATS = ("yaw_step_deg", "inlier_threshold", "coarse_threshold", "icp_threshold", "diversity_deg", "icp_tolerance",
           "search_icp_tolerance", "scale_margin", "certify_tol", "diversity_scale", "refine_margin")
_CHOICES = {"criterion": CRITERIA, "mode": MODES, "scale_reference": SCALE_REFERENCES}
def _coerce(key: str, value: Any, where: str) -> Any:
    if key in _BOOLS:
        if not isinstance(value, bool):
            raise InputError(where, f"must be true or false, got {value!r}")
        return value
    if key in _INTS:
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(where, f"must be an integer, got {value!r}")
        return value
    if key in _FLOATS:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(where, f"must be a number, got {value!r}")
        return float(value)
    if key in _CHOICES:
        choices = _CHOICES[key]
        if value not in choices:
            raise InputError(where, f"must be one of {', '.join(choices)}, got {value!r}")
        return value
    if key in ("so3_steps", "fixed_rotation_deg"):
        ok = isinstance(value, list) and len(value) == 3 and all(
            not isinstance(v, bool) and isinstance(v, int if key == "so3_steps" else (int, float))
            and math.isfinite(v) for v in value)
        if not ok or (key == "so3_steps" and min(value) < 1):
            what = "three positive integers" if key == "so3_steps" else "three finite numbers (degrees)"
            raise InputError(where, f"must be a list of {what}, got {value!r}")
        return tuple(value)
    if key == "scales":
        if isinstance(value, Mapping):
            extra = set(value) - {"min", "max", "count"}
            if extra or len(value) != 3:
                raise InputError(where, "a scale table needs exactly the keys min, max, count")
            lo, hi, n = value["min"], value["max"], value["count"]
            if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in (lo, hi)) or not (0 < lo <= hi):
                raise InputError(where, f"min and max must be numbers with 0 < min <= max, got {lo!r}, {hi!r}")
            if isinstance(n, bool) or not isinstance(n, int) or n < 1:
                raise InputError(where, f"count must be a positive integer, got {n!r}")
            return log_scales(float(lo), float(hi), n)
        if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
            raise InputError(where, f"must be a list of positive numbers or {{min, max, count}}, got {value!r}")
        vals = list(value)
        if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in vals):
            raise InputError(where, f"must be a list of positive numbers, got {value!r}")
        return tuple(float(v) for v in vals)
    return value  # unreachable: keys are checked by the caller


def _validate(s: AlignSettings, where: str) -> None:
    if not s.scales or not all(math.isfinite(v) and v > 0 for v in s.scales):
        raise InputError(f"{where}.scales", f"must be a non-empty list of positive finite numbers, got {list(s.scales)}")
    for key in ("yaw_step_deg", "inlier_threshold", "coarse_threshold", "icp_threshold"):
        v = getattr(s, key)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise InputError(f"{where}.{key}", f"must be a positive number, got {v!r}")
    for key in ("icp_tolerance", "search_icp_tolerance"):
        v = getattr(s, key)
        if not (math.isfinite(v) and 0 < v < 1):
            raise InputError(f"{where}.{key}", f"must be a number in (0, 1), got {v!r}")
    if s.yaw_step_deg > 360:
        raise InputError(f"{where}.yaw_step_deg", f"must be at most 360, got {s.yaw_step_deg}")
    if not (0 <= s.diversity_deg <= 180):
        raise InputError(f"{where}.diversity_deg", f"must be in [0, 180], got {s.diversity_deg}")
    for key in ("icp_max_iter", "top_k", "certify_k", "refine_k", "sweep_iter"):
        if getattr(s, key) < 1:
            raise InputError(f"{where}.{key}", f"must be at least 1, got {getattr(s, key)}")
    if s.icp_max_iter > 10000:
        raise InputError(f"{where}.icp_max_iter", f"must be at most 10000, got {s.icp_max_iter}")
    if s.seed < 0:
        raise InputError(f"{where}.seed", f"must be >= 0, got {s.seed}")
    if len(s.so3_steps) != 3 or min(s.so3_steps) < 1 or np.prod(s.so3_steps) > 50000:
        raise InputError(f"{where}.so3_steps", f"must be three positive integers, at most 50000 rotations, got {s.so3_steps}")
    for key, choices in _CHOICES.items():
        if getattr(s, key) not in choices:
            raise InputError(f"{where}.{key}", f"must be one of {', '.join(choices)}, got {getattr(s, key)!r}")
    if not (math.isfinite(s.diversity_scale) and s.diversity_scale >= 1):
        raise InputError(f"{where}.diversity_scale", f"must be a number >= 1, got {s.diversity_scale!r}")
    if not (math.isfinite(s.scale_margin) and s.scale_margin >= 1):
        raise InputError(f"{where}.scale_margin", f"must be a number >= 1, got {s.scale_margin!r}")
    if not (math.isfinite(s.certify_tol) and s.certify_tol >= 0):
        raise InputError(f"{where}.certify_tol", f"must be a number >= 0 (F points), got {s.certify_tol!r}")
    if not (8 <= s.field_cells <= 512):
        raise InputError(f"{where}.field_cells", f"must be in [8, 512], got {s.field_cells}")
