"""Similarity alignment of a predicted point set to a GT point set (scale × yaw or SO(3) search + ICP).

Modes (``AlignSettings.mode``, recorded in every alignment dict): ``yaw`` (below), ``so3`` (the same
coarse-to-fine scheme over an azimuth × elevation × roll grid, then a 3³ local refinement of the best
starts, then ICP; ZeroShape / MatchPropMesh-style), ``fixed`` (a declared rotation, no search); no
``[alignment]`` table = none. ICP fits scale or not (``icp_scale``).

One-2-3-45 (appendix E; code unpublished) aligns the up direction, linearly searches scale factors
and rotation angles about the up axis, runs ICP from each and keeps the result with the most
inliers. Both sets here are already in the canonical frame (+Y up) and normalised by the protocol
(centred, longest side 1), so the up direction is taken as aligned and only yaw about +Y, scale,
an optional x-mirror and translation are searched. :func:`naive_grid_align` is that full grid
(one ICP per candidate). :func:`align` is coarse-to-fine and far cheaper:

1. score every (scale × yaw [× mirror]) candidate on ``coarse_points`` points by a truncated
   two-way nearest-point distance (voxel nearest-point fields of the ``medium_points`` sets,
   :mod:`._distfield`; no ICP);
2. keep the ``top_k`` best candidates that differ in yaw by >= ``diversity_deg`` (or in mirror),
   so a symmetric object or a 180° flip cannot trap the search;
3. ICP each on ``medium_points`` points; pick by ``criterion`` at ``inlier_threshold``;
4. a final ICP on up to ``final_points`` points.

The GT side (its subsamples, KD-trees and field) depends only on the GT points and the settings, and
is built once per process for all the predictions aligned to it (``eval.gtcache.memo``).

Transforms act on the prediction: ``x' = matrix @ [x, 1] = scale * rotation @ x + translation``,
in the units of the (normalised) inputs. Deterministic for a given ``seed``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Mapping

import numpy as np

from svrbench.bench.core.errors import InputError
from svrbench.bench.core.similarity import Similarity

from svrbench.bench.eval import icp as _ops
from svrbench.bench.eval._distfield import NearestField
from svrbench.bench.eval.icp import angle_deg as _angle_deg, euler_rotation, so3_grid  # noqa: F401  (public here)
from svrbench.metrics.nearest import NearestIndex

CRITERIA = ("inliers", "fscore")
MODES = ("yaw", "so3", "fixed")  # "none" = no [alignment] table


def log_scales(lo: float, hi: float, count: int) -> tuple[float, ...]:
    """``count`` log-spaced scale factors from ``lo`` to ``hi`` (inclusive)."""
    return tuple(float(v) for v in np.geomspace(lo, hi, count))


@dataclass(frozen=True)
class AlignSettings:
    """Search and ICP settings; distances in the units of the normalised inputs (longest side 1).

    ``scales``: factors applied to the prediction (the protocol normalised both sets, so the residual
    scale is near 1; 0.65–1.55 covers the ±√2 change of a bbox under yaw). ``criterion``: how ICP
    results are ranked at ``inlier_threshold``: ``"inliers"`` (fraction of pred points within it, the
    paper's "most inliers") or ``"fscore"`` (harmonic mean with the GT→pred fraction, which cannot be
    won by shrinking the prediction onto part of the GT). ``coarse_threshold``: truncation of the
    coarse score. ``final_points``/``medium_points``/``coarse_points`` <= 0 mean all points.
    ``naive_grid``: run :func:`naive_grid_align` (ICP from every candidate) instead.
    ``mode``: ``"yaw"`` (scale x yaw about +Y, the up axes taken as aligned), ``"so3"`` (scale x a
    rotation grid ``so3_steps`` = azimuth x elevation x roll, as ZeroShape's 24x24x12 and MatchPropMesh's
    24^3 searches; coarse-scored, the best ``top_k`` at least ``diversity_deg`` apart refined by ICP) or
    ``"fixed"`` (the declared ``fixed_rotation_deg`` = (azimuth, elevation, roll), centroids matched, no
    search, no ICP). ``icp_scale``: ICP fits a scale too, or only a rigid motion. ``icp_tolerance``: the
    relative change of inlier fraction and RMSE at which the final ICP stops (open3d's default 1e-6);
    ``search_icp_tolerance``: the same for the ``top_k`` ICPs that only choose the start of the final one.
    """

    scales: tuple[float, ...] = log_scales(0.65, 1.55, 8)
    yaw_step_deg: float = 10.0
    mirror: bool = False
    inlier_threshold: float = 0.05
    coarse_threshold: float = 0.1
    icp_threshold: float = 0.1
    icp_max_iter: int = 50
    icp_scale: bool = True
    icp_tolerance: float = 1e-6
    search_icp_tolerance: float = 1e-4
    coarse_points: int = 1000
    medium_points: int = 5000
    final_points: int = 20000
    top_k: int = 6
    diversity_deg: float = 30.0
    criterion: str = "fscore"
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
_INTS = ("icp_max_iter", "coarse_points", "medium_points", "final_points", "top_k", "seed")
_FLOATS = ("yaw_step_deg", "inlier_threshold", "coarse_threshold", "icp_threshold", "diversity_deg", "icp_tolerance",
           "search_icp_tolerance")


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
    if key in ("criterion", "mode"):
        choices = CRITERIA if key == "criterion" else MODES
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
    for key in ("icp_max_iter", "top_k"):
        if getattr(s, key) < 1:
            raise InputError(f"{where}.{key}", f"must be at least 1, got {getattr(s, key)}")
    if s.icp_max_iter > 10000:
        raise InputError(f"{where}.icp_max_iter", f"must be at most 10000, got {s.icp_max_iter}")
    if s.seed < 0:
        raise InputError(f"{where}.seed", f"must be >= 0, got {s.seed}")
    if s.mode not in MODES:
        raise InputError(f"{where}.mode", f"must be one of {', '.join(MODES)}, got {s.mode!r}")
    if len(s.so3_steps) != 3 or min(s.so3_steps) < 1 or np.prod(s.so3_steps) > 50000:
        raise InputError(f"{where}.so3_steps", f"must be three positive integers, at most 50000 rotations, got {s.so3_steps}")
    if s.criterion not in CRITERIA:
        raise InputError(f"{where}.criterion", f"must be one of {', '.join(CRITERIA)}, got {s.criterion!r}")


@dataclass(frozen=True, eq=False)
class Alignment:
    """A similarity taking the prediction onto the GT: ``x' = scale * rotation @ x + translation``.

    ``rotation`` (3,3) is orthogonal with det -1 when ``mirror`` (an x-mirror before the yaw);
    ``yaw_deg`` in [0, 360) is the rotation about +Y of its proper part; ``matrix`` (4,4) is the
    whole transform. ``inlier_ratio``: fraction of pred points within ``inlier_threshold`` (<=) of
    the GT points after the transform. ``candidates``: (scale, yaw, mirror) starts scored;
    ``icp_runs``: ICP calls made. Arrays are read-only; compare alignments by ``matrix``.
    """

    scale: float
    yaw_deg: float
    mirror: bool
    rotation: np.ndarray
    translation: np.ndarray
    matrix: np.ndarray
    inlier_ratio: float
    candidates: int
    icp_runs: int
    mode: str = "yaw"
    icp_scale: bool = True

    @property
    def similarity(self) -> Similarity:
        """The transform as a :class:`~svrbench.bench.core.similarity.Similarity` (``matrix`` exactly)."""
        return Similarity.from_matrix(self.matrix)

    def to_dict(self) -> dict[str, Any]:
        return {"mode": self.mode, "icp_scale": self.icp_scale, "scale": self.scale, "yaw_deg": self.yaw_deg,
                "mirror": self.mirror, "rotation": [[float(v) for v in row] for row in self.rotation],
                "translation": [float(v) for v in self.translation], "inlier_ratio": self.inlier_ratio,
                "matrix": [[float(v) for v in row] for row in self.matrix],
                "icp_runs": self.icp_runs, "candidates": self.candidates}


def apply(alignment: Alignment, points: np.ndarray) -> np.ndarray:
    """``points`` (N,3) transformed by ``alignment.matrix`` (float64)."""
    return alignment.similarity.apply_points(points)


def _check_points(points: Any, where: str) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(where, f"must be an (N, 3) array, got shape {p.shape}")
    if len(p) < 3:
        raise InputError(where, f"needs at least 3 points to align, got {len(p)}")
    if not np.all(np.isfinite(p)):
        raise InputError(where, "contains NaN or infinite coordinates")
    if float(np.ptp(p, axis=0).max()) <= 1e-12 * max(1.0, float(np.abs(p).max())):
        raise InputError(where, "all points coincide; nothing to align")
    return p


def _grid(settings: AlignSettings) -> list[tuple[float, float, bool]]:
    mirrors = (False, True) if settings.mirror else (False,)
    return [(s, y, m) for m in mirrors for y in settings.yaws for s in settings.scales]


def _finish(matrix: np.ndarray, pred: np.ndarray, gt_tree, threshold: float, candidates: int, icp_runs: int,
            mode: str = "yaw", icp_scale: bool = True) -> Alignment:
    scale, rot, t, mirror, yaw = _ops.decompose(matrix)
    d = gt_tree.distances(_ops.transform(matrix, pred))
    ro = lambda a: np.array(a, dtype=np.float64).copy()  # noqa: E731
    mats = [ro(rot), ro(t), ro(matrix)]
    for a in mats:
        a.setflags(write=False)
    return Alignment(scale=float(scale), yaw_deg=float(yaw), mirror=bool(mirror), rotation=mats[0],
                     translation=mats[1], matrix=mats[2], inlier_ratio=float(np.mean(d <= threshold)),
                     candidates=candidates, icp_runs=icp_runs, mode=mode, icp_scale=icp_scale)


def _diverse_top(order: np.ndarray, grid: list[tuple[float, float, bool]], k: int, sep: float) -> list[int]:
    chosen: list[int] = []
    for i in order:
        _, yaw, mir = grid[i]
        ok = all(grid[j][2] != mir or min(abs(yaw - grid[j][1]) % 360, 360 - abs(yaw - grid[j][1]) % 360) >= sep
                 for j in chosen)
        if ok:
            chosen.append(int(i))
            if len(chosen) == k:
                break
    return chosen


def align(pred_points: np.ndarray, gt_points: np.ndarray, settings: AlignSettings | None = None) -> Alignment:
    """Align ``pred_points`` (N,3) to ``gt_points`` (M,3), both canonical (+Y up) and normalised.

    Coarse-to-fine search (module docstring); with ``settings.naive_grid`` the full grid of ICPs.
    Raises InputError for fewer than 3 points, non-finite or coincident points.
    """
    s = settings or AlignSettings()
    pred = _check_points(pred_points, "pred points")
    gt = _check_points(gt_points, "gt points")
    if s.mode == "fixed":
        R = euler_rotation(*s.fixed_rotation_deg)
        mat = Similarity(1.0, R, np.zeros(3)).anchored(pred.mean(0), gt.mean(0)).matrix
        return _finish(mat, pred, NearestIndex(gt), s.inlier_threshold, 1, 0, "fixed", False)
    if s.naive_grid:
        return naive_grid_align(pred, gt, settings=s)
    tau = s.coarse_threshold
    P = _side(pred, s, tau / min(s.scales), 0)
    G, gt_pcd, gt_final_pcd, gt_tree = _gt_side(gt, s)

    c_pred, c_gt = pred.mean(0), gt.mean(0)
    if s.mode == "so3":
        inits, n_cand = _so3_starts(s, P, G, c_pred, c_gt)
        starts = range(len(inits))
    else:
        grid = _grid(s)
        n_cand = len(grid)
        inits = np.stack([_ops.similarity(sc, y, m, c_pred, c_gt) for sc, y, m in grid])
        scores = _ops.coarse_scores(inits, P.coarse, G.coarse, P.field, G.field, tau)
        order = np.lexsort((np.arange(len(grid)), scores))  # ascending score, ties by grid order
        starts = _diverse_top(order, grid, s.top_k, s.diversity_deg)

    def value(mat):
        return _ops.criterion_value(s.criterion, *_ops.inlier_fractions(mat, P.medium, G.medium, P.tree, G.tree,
                                                                          s.inlier_threshold))

    best, best_val = None, -1.0
    for i in starts:
        mat = _ops.icp(P.medium, gt_pcd, inits[i], s.icp_threshold, s.icp_max_iter, s.icp_scale,
                       s.search_icp_tolerance)
        val = value(mat)
        if val > best_val:
            best, best_val = mat, val
    final = _ops.icp(P.final, gt_final_pcd, best, s.icp_threshold, s.icp_max_iter, s.icp_scale, s.icp_tolerance)
    if value(final) < best_val:  # the full-set refinement must not lose what the medium set found
        final = best
    return _finish(final, pred, gt_tree, s.inlier_threshold, n_cand, len(starts) + 1, s.mode, s.icp_scale)


@dataclass(frozen=True, eq=False)
class _Side:
    """One point set's share of a search: ``medium``/``coarse``/``final`` subsamples (coarse drawn from
    medium), a KD-tree of ``medium`` and a :class:`NearestField` of it truncated at the field's tau."""

    medium: np.ndarray
    coarse: np.ndarray
    final: np.ndarray
    tree: Any
    field: NearestField


def _side(points: np.ndarray, s: AlignSettings, tau: float, stream: int) -> _Side:
    rng = np.random.default_rng([s.seed, stream])
    medium = _ops.subsample(points, s.medium_points, rng)
    coarse = _ops.subsample(medium, s.coarse_points, rng)
    final = _ops.subsample(points, s.final_points, rng)
    return _Side(medium, coarse, final, NearestIndex(medium), NearestField(medium, tau))


def _gt_side(gt: np.ndarray, s: AlignSettings):
    """(GT side, open3d clouds of its medium and final sets, KD-tree of all GT points): the same for every prediction
    aligned to this GT with these settings, so built once per process (``eval.gtcache.memo``; the last one is
    the distance metrics' own index of these points, ``eval.gtcache.nn_index``)."""
    from svrbench.bench.eval.gtcache import array_key, memo, nn_index

    def build():
        side = _side(gt, s, s.coarse_threshold, 1)
        return side, _ops._pcd(side.medium), _ops._pcd(side.final)

    key = (array_key(gt), s.medium_points, s.coarse_points, s.final_points, s.coarse_threshold, s.seed)
    return (*memo("align-gt", key, build), nn_index(gt))


def _so3_starts(s: AlignSettings, P: _Side, G: _Side, c_pred, c_gt) -> tuple[np.ndarray, int]:
    """Coarse to fine over SO(3) x scales: score the ``so3_steps`` grid, keep the ``top_k`` best at least
    ``diversity_deg`` apart, re-score each on a 3^3 local grid of half the azimuth step, return the best
    local candidate per start (K,4,4) and the number of candidates scored."""
    rots = so3_grid(s.so3_steps)

    def mats(rs, scales):
        return np.stack([Similarity(sc, R, np.zeros(3)).anchored(c_pred, c_gt).matrix for R in rs for sc in scales])

    inits = mats(rots, s.scales)
    scores = _ops.coarse_scores(inits, P.coarse, G.coarse, P.field, G.field, s.coarse_threshold)
    chosen: list[int] = []
    for i in np.lexsort((np.arange(len(inits)), scores)):
        Ri = inits[i][:3, :3] / np.cbrt(np.linalg.det(inits[i][:3, :3]))
        if all(_angle_deg(Ri, inits[j][:3, :3] / np.cbrt(np.linalg.det(inits[j][:3, :3]))) >= s.diversity_deg
               for j in chosen):
            chosen.append(int(i))
            if len(chosen) == s.top_k:
                break
    h = 180.0 / s.so3_steps[0]
    local = [euler_rotation(a, e, r) for a in (-h, 0, h) for e in (-h, 0, h) for r in (-h, 0, h)]
    out, n = [], len(inits)
    for i in chosen:
        sc = float(np.cbrt(np.linalg.det(inits[i][:3, :3])))
        R = inits[i][:3, :3] / sc
        cand = mats([R @ d for d in local], (sc,))
        sc_local = _ops.coarse_scores(cand, P.coarse, G.coarse, P.field, G.field, s.coarse_threshold)
        n += len(cand)
        out.append(cand[int(np.argmin(sc_local))])
    return np.stack(out), n


def naive_grid_align(pred_points: np.ndarray, gt_points: np.ndarray, scales: tuple[float, ...] | None = None,
                     yaw_step_deg: float | None = None, *, settings: AlignSettings | None = None) -> Alignment:
    """Baseline: ICP from every (scale, yaw [, mirror]) of the grid, keep the best by ``criterion``.

    ``scales``/``yaw_step_deg`` override those of ``settings`` (default :class:`AlignSettings`);
    ICP and scoring use up to ``settings.final_points`` points of each set, no coarse pruning.
    """
    s = settings or AlignSettings()
    over = {k: v for k, v in (("scales", scales), ("yaw_step_deg", yaw_step_deg)) if v is not None}
    if over:
        s = AlignSettings(**{**{f.name: getattr(s, f.name) for f in fields(s)}, **over})
    pred = _check_points(pred_points, "pred points")
    gt = _check_points(gt_points, "gt points")
    rng = np.random.default_rng(s.seed)
    pred_f, gt_f = _ops.subsample(pred, s.final_points, rng), _ops.subsample(gt, s.final_points, rng)
    tree_p, tree_g = NearestIndex(pred_f), NearestIndex(gt_f)
    gt_pcd = _ops._pcd(gt_f)
    grid = _grid(s)
    c_pred, c_gt = pred.mean(0), gt.mean(0)
    best, best_val = None, -1.0
    for sc, y, m in grid:
        mat = _ops.icp(pred_f, gt_pcd, _ops.similarity(sc, y, m, c_pred, c_gt), s.icp_threshold, s.icp_max_iter,
                       s.icp_scale, s.icp_tolerance)
        val = _ops.criterion_value(s.criterion, *_ops.inlier_fractions(mat, pred_f, gt_f, tree_p, tree_g,
                                                                         s.inlier_threshold))
        if val > best_val:
            best, best_val = mat, val
    return _finish(best, pred, NearestIndex(gt), s.inlier_threshold, len(grid), len(grid))
