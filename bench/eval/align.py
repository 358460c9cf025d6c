"""Similarity alignment of a predicted point set to a GT point set: a scale x rotation search, a symmetric
ICP, and a certificate of convergence.

Modes (``AlignSettings.mode``, recorded in every alignment dict): ``yaw`` (scale x yaw about +Y [x an
x-mirror]: the up axes taken as aligned, One-2-3-45's appendix E), ``so3`` (scale x an azimuth x elevation
x roll grid with a 3^3 local refinement of the best starts; ZeroShape / MatchPropMesh-style), ``fixed`` (a
declared rotation, centroids matched, no search); no ``[alignment]`` table = none.

The search (yaw and so3):

1. the scale reference ``s0``: the ratio of the two sets' RMS radii about their centroids
   (``scale_reference = "rms"``; rotation-invariant, exact for a prediction that is a similar copy of the GT)
   or 1 (``"none"``). Candidate scales are ``s0 * scales``; ICP keeps the scale inside
   ``[min(scales) / scale_margin, max(scales) * scale_margin] * s0`` and a record says when the result lies
   on that bound (``on_bound``);
2. starts. yaw: the sweep, a short ICP (``sweep_iter`` iterations on ``sweep_points`` points) from every
   (scale x yaw [x mirror]) candidate, ranked by ``criterion`` on ``coarse_points`` points. so3: every
   candidate scored without ICP by a truncated two-way nearest-point distance, the best refined on a 3^3 local
   grid. Either way the ``top_k`` best that are distinct (rotation more than ``diversity_deg`` apart, scale a factor
   more than ``diversity_scale`` apart, or one mirrored) are the starts; in yaw mode with ``starts = "all"``, every
   sweep result (the yaw protocols: the sweep's ranking says little about where the ICP converges; on four
   cells that a denser search moved, the best basins' starts ranked 92-178 of 180 in the sweep);
3. the certificate's denser check: around the ``certify_k`` best starts, the neighbours of a search one level
   denser (half the yaw / rotation step each way, and half the scale step when several scales are searched);
4. a symmetric truncated point-to-plane ICP (:func:`svrbench.bench.eval.icp.icp`: both directions, so it
   cannot be won by shrinking or inflating the prediction) from every start and neighbour at once, on
   ``coarse_points`` query points, with correspondences from voxel nearest-point fields of the
   ``final_points`` sets (:mod:`._distfield`), ranked on ``medium_points`` points;
5. the ``refine_k`` best distinct basins (within ``refine_margin`` points of the best) refined on the medium
   points and ranked there by the criterion the metrics then report, with exact distances; the best one
   refined on all points, then its last ICP steps with exact correspondences on the coarse points; of these
   three stages the one with the best criterion on all points (exact) is kept, so that no ICP stage can lower
   the reported score; its objective is that value.

Criteria (``criterion``, at ``inlier_threshold``): ``fscore`` (two-sided F, the default); ``inliers`` (the
fraction of predicted points near the GT: One-2-3-45's "most inliers", one-sided, so a prediction shrunk onto
part of the GT wins it; a named setting, its degeneracy tested); ``chamfer`` (the symmetric truncated
Chamfer-L2 at ``icp_threshold``, as a score in percent).

The certificate (``Alignment``): ``objective`` (percent: the criterion on all points at the stored transform,
exact distances), ``search_objective`` / ``dense_objective`` (the best of the regular starts and of the denser
check, on the fields), ``basin_gap`` (the best refined basin's score less the next one's, medium points,
exact distances, or None), ``converged`` (the denser check did not beat the search by more than
``certify_tol`` points; the better one is kept either way).

The GT side (subsamples and its field) depends only on the GT points and the settings, and is built once per
process for all the predictions aligned to it (``eval.gtcache.memo``) and kept on disk for other workers and
later runs (``eval.gtcache.disk_arrays``: about 130 kB a GT).

Transforms act on the prediction: ``x' = matrix @ [x, 1] = scale * rotation @ x + translation``, in the
units of the (normalised) inputs. Deterministic for a given ``seed``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from svrbench.bench.core.errors import InputError
from svrbench.bench.core.similarity import Similarity

from svrbench.bench.eval import icp as _ops
from svrbench.bench.eval.alignpoints import Side, gt_side, side
from svrbench.bench.eval.alignsettings import CRITERIA, MODES, AlignSettings, log_scales  # noqa: F401  (public here)
from svrbench.bench.eval.icp import angle_deg as _angle_deg, euler_rotation, so3_grid  # noqa: F401  (public here)
from svrbench.metrics.nearest import NearestIndex

PRED_FIELD_CELLS = 64  # the prediction's field (built per cell); the GT's is ``field_cells`` (built once per GT)


@dataclass(frozen=True, eq=False)
class Alignment:
    """A similarity taking the prediction onto the GT: ``x' = scale * rotation @ x + translation``.

    ``rotation`` (3,3) is orthogonal with det -1 when ``mirror`` (an x-mirror before the yaw);
    ``yaw_deg`` in [0, 360) is the rotation about +Y of its proper part; ``matrix`` (4,4) is the
    whole transform. ``inlier_ratio``: fraction of pred points within ``inlier_threshold`` (<=) of
    the GT points after the transform (exact distances). ``candidates``: starts scored; ``icp_runs``: ICP
    starts run. The certificate (module docstring): ``objective`` (percent, exact), ``search_objective``,
    ``dense_objective`` (percent, the search's field distances), ``basin_gap`` (points, or None), ``converged``;
    ``on_bound``: the scale ended on the search's bound ``scale_bounds``; ``scale_reference``: s0.
    Arrays are read-only; compare alignments by ``matrix``.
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
    criterion: str = "fscore"
    objective: float | None = None
    search_objective: float | None = None
    dense_objective: float | None = None
    basin_gap: float | None = None
    converged: bool = True
    on_bound: bool = False
    scale_reference: float = 1.0
    scale_bounds: tuple[float, float] = (0.0, math.inf)

    @property
    def similarity(self) -> Similarity:
        """The transform as a :class:`~svrbench.bench.core.similarity.Similarity` (``matrix`` exactly)."""
        return Similarity.from_matrix(self.matrix)

    def to_dict(self) -> dict[str, Any]:
        return {"mode": self.mode, "icp_scale": self.icp_scale, "scale": self.scale, "yaw_deg": self.yaw_deg,
                "mirror": self.mirror, "rotation": [[float(v) for v in row] for row in self.rotation],
                "translation": [float(v) for v in self.translation], "inlier_ratio": self.inlier_ratio,
                "matrix": [[float(v) for v in row] for row in self.matrix],
                "icp_runs": self.icp_runs, "candidates": self.candidates, "criterion": self.criterion,
                "objective": self.objective, "search_objective": self.search_objective,
                "dense_objective": self.dense_objective, "basin_gap": self.basin_gap,
                "converged": self.converged, "on_bound": self.on_bound, "scale_reference": self.scale_reference,
                "scale_bounds": [float(v) for v in self.scale_bounds]}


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


def scale_reference(pred: np.ndarray, gt: np.ndarray, how: str) -> float:
    """The scale that matches the prediction's RMS radius about its centroid to the GT's (``"rms"``), or 1."""
    if how == "none":
        return 1.0
    rp = float(np.sqrt(np.mean(np.sum((pred - pred.mean(0)) ** 2, axis=1))))
    rg = float(np.sqrt(np.mean(np.sum((gt - gt.mean(0)) ** 2, axis=1))))
    return rg / rp if rp > 0 and rg > 0 else 1.0


def _proper(m: np.ndarray) -> tuple[np.ndarray, bool, float]:
    """(rotation with the x-mirror taken out, mirrored?, scale) of a similarity (4,4) built by this module (its
    3x3 block is an exact scaled rotation, so the scale is |det|^(1/3) and no SVD is needed)."""
    det = float(np.linalg.det(m[:3, :3]))
    r = m[:3, :3] / abs(det) ** (1.0 / 3.0)
    return (r * np.array([-1.0, 1.0, 1.0]) if det < 0 else r), det < 0, float(_ops.scales_of(m[None])[0])


SEPARATION_TOL = 1e-6  # degrees / log-scale: a separation equal to the diversity's (grid neighbours) is not distinct


def _diverse(order, mats: np.ndarray, k: int, s: "AlignSettings") -> list[int]:
    """The first ``k`` of ``order`` distinct from every one kept: two similarities (4,4) are distinct when one
    mirrors and the other not, their scales differ by a factor of more than ``diversity_scale``, or their
    rotations by more than ``diversity_deg`` degrees, each by more than :data:`SEPARATION_TOL` (so3 grid
    neighbours lie exactly ``diversity_deg`` apart, and their rounding decided before; counted as distinct they
    moved 15 of 172 cells under a denser search, as not distinct 8). Each similarity is decomposed once."""
    log_sep, sep = math.log(s.diversity_scale) + SEPARATION_TOL, s.diversity_deg + SEPARATION_TOL
    kept: list[tuple[int, tuple]] = []
    for i in order:
        ri, mi, si = _proper(mats[i])
        if all(mi != mj or abs(math.log(si / sj)) > log_sep or _angle_deg(ri, rj) > sep
               for _, (rj, mj, sj) in kept):
            kept.append((int(i), (ri, mi, si)))
            if len(kept) == k:
                break
    return [i for i, _ in kept]


def _starts(order, mats: np.ndarray, s: "AlignSettings") -> list[int]:
    """The yaw sweep's results (indices into ``mats``, best first) that start ICPs: every one (``starts = "all"``)
    or the ``top_k`` best distinct ones."""
    return [int(i) for i in order] if s.starts == "all" else _diverse(order, mats, s.top_k, s)


def _finish(matrix: np.ndarray, pred: np.ndarray, gt_tree, s: "AlignSettings", candidates: int, icp_runs: int,
            inliers: np.ndarray | None = None, **certificate) -> Alignment:
    """The :class:`Alignment` of ``matrix``; ``inliers``: which of all ``pred`` points lie within
    ``inlier_threshold`` of the GT at ``matrix`` (exact) where already known (else queried from ``gt_tree``)."""
    scale, rot, t, mirror, yaw = _ops.decompose(matrix)
    if inliers is None:
        inliers = gt_tree.distances(_ops.transform(matrix, pred)) <= s.inlier_threshold
    ro = lambda a: np.array(a, dtype=np.float64).copy()  # noqa: E731
    mats = [ro(rot), ro(t), ro(matrix)]
    for a in mats:
        a.setflags(write=False)
    return Alignment(scale=float(scale), yaw_deg=float(yaw), mirror=bool(mirror), rotation=mats[0],
                     translation=mats[1], matrix=mats[2], inlier_ratio=float(np.mean(inliers)),
                     candidates=candidates, icp_runs=icp_runs, mode=s.mode,
                     icp_scale=s.icp_scale if s.mode != "fixed" else False, criterion=s.criterion, **certificate)


def align(pred_points: np.ndarray, gt_points: np.ndarray, settings: AlignSettings | None = None,
          pred_normals: np.ndarray | None = None, gt_normals: np.ndarray | None = None) -> Alignment:
    """Align ``pred_points`` (N,3) to ``gt_points`` (M,3), both canonical (+Y up) and normalised; their unit
    normals (N,3)/(M,3) are estimated from the points where not given (the ICP's plane residuals).

    The certified search of the module docstring; with ``settings.naive_grid`` the full grid of ICPs.
    Raises InputError for fewer than 3 points, non-finite or coincident points.
    """
    s = settings or AlignSettings()
    pred = _check_points(pred_points, "pred points")
    gt = _check_points(gt_points, "gt points")
    if s.mode == "fixed":
        R = euler_rotation(*s.fixed_rotation_deg)
        mat = Similarity(1.0, R, np.zeros(3)).anchored(pred.mean(0), gt.mean(0)).matrix
        return _finish(mat, pred, NearestIndex(gt), s, 1, 0)
    if s.naive_grid:
        return naive_grid_align(pred, gt, settings=s, pred_normals=pred_normals, gt_normals=gt_normals)
    s0, bounds, tau = _scale_search(pred, gt, s)
    P = side(pred, pred_normals, s, tau / bounds[0], PRED_FIELD_CELLS, 0)
    G, gt_tree = gt_side(gt, gt_normals, s, tau)
    c_pred, c_gt = pred.mean(0), gt.mean(0)
    scales = tuple(s0 * f for f in s.scales)

    def mats(rots, scs):
        return _ops.anchored(np.asarray(rots), scs, c_pred, c_gt)

    if s.mode == "so3":
        inits, n_cand = _so3_starts(s, scales, P, G, mats)
        n_sweep = 0
        order = list(range(len(inits)))
        h = 180.0 / s.so3_steps[0]  # half the azimuth step
        steps = [euler_rotation(a, e, r) for a, e, r in
                 ((h, 0, 0), (-h, 0, 0), (0, h, 0), (0, -h, 0), (0, 0, h), (0, 0, -h))]
        starts = centres = inits[_diverse(order, inits, s.top_k, s)]
    else:
        mirrors = (False, True) if s.mirror else (False,)
        grid = [(sc, y, m) for m in mirrors for y in s.yaws for sc in scales]
        n_cand = n_sweep = len(grid)
        inits = np.stack([_ops.yaw_matrix(sc, y, m, c_pred, c_gt) for sc, y, m in grid])
        # the sweep: a short ICP from every candidate on a few points, ranked on the coarse points
        swept, _ = _ops.icp(inits, P.sweep, G.sweep, P.field, G.field, s.icp_threshold, s.sweep_iter, s.icp_scale,
                            s.search_icp_tolerance, bounds)
        val = _ops.field_scores(s.criterion, swept, P.coarse, G.coarse, P.field, G.field, s.inlier_threshold,
                                s.icp_threshold)
        order = np.lexsort((np.arange(len(grid)), -val))  # best first, ties by grid order
        h = s.yaw_step_deg / 2
        steps = [Similarity.yaw(a).rotation for a in (h, -h)]
        top = _starts(order, swept, s)
        starts, centres = swept[top], inits[top]
    dense = _denser_neighbours(centres[:s.certify_k], steps, scales, s.mode, c_pred, c_gt)
    every = np.concatenate([starts, dense]) if len(dense) else starts
    found, _ = _ops.icp(every, P.coarse, G.coarse, P.field, G.field, s.icp_threshold, s.icp_max_iter, s.icp_scale,
                        s.search_icp_tolerance, bounds)
    proxy = _ops.field_scores(s.criterion, found, P.medium, G.medium, P.field, G.field, s.inlier_threshold,
                              s.icp_threshold)
    k = len(starts)
    search_objective = float(proxy[:k].max())
    dense_objective = float(proxy[k:].max()) if len(proxy) > k else search_objective
    chosen, objective, gap, runs, inl = _refine_best(found, proxy, P, G, s, bounds)
    sc = _ops.scales_of(chosen[None])[0]
    return _finish(chosen, pred, gt_tree, s, n_cand + len(dense), n_sweep + len(every) + runs,
                   inl if len(P.final) == len(pred) else None,
                   objective=objective, search_objective=search_objective, dense_objective=dense_objective,
                   basin_gap=gap, converged=bool(dense_objective <= search_objective + s.certify_tol),
                   on_bound=bool(s.icp_scale and (sc <= bounds[0] * (1 + 1e-6) or sc >= bounds[1] * (1 - 1e-6))),
                   scale_reference=float(s0), scale_bounds=(float(bounds[0]), float(bounds[1])))


def _denser_neighbours(centres: np.ndarray, steps: list[np.ndarray], scales, mode: str, c_pred, c_gt) -> np.ndarray:
    """(K,4,4) the certificate's denser check: each centre (a similarity) turned by every rotation of
    ``steps`` (half the search's step; about the start's own axes in so3 mode, about +Y in yaw mode) and, when
    several scales are searched, scaled by half the scale step each way."""
    half = math.sqrt(scales[1] / scales[0]) if len(scales) > 1 else None
    out = []
    for m in centres:
        sim = Similarity.from_matrix(m)
        nb = [(sim.rotation @ d if mode == "so3" else d @ sim.rotation, sim.scale) for d in steps]
        if half is not None:
            nb += [(sim.rotation, sim.scale * f) for f in (half, 1 / half)]
        out += [Similarity(sc, R, np.zeros(3)).anchored(c_pred, c_gt).matrix for R, sc in nb]
    return np.stack(out) if out else np.zeros((0, 4, 4))


def _refine_best(found: np.ndarray, proxy: np.ndarray, P: Side, G: Side, s: AlignSettings, bounds):
    """(chosen (4,4), its exact score on all points, the basin gap, ICP starts run, the inlier mask of
    ``P.final`` at ``chosen``, exact) from the search's results ``found`` (K,4,4) and their field scores
    ``proxy``: the best distinct basins (a regular start before a dense neighbour on equal values, within
    ``refine_margin`` of the best) refined on the medium points and ranked there by the criterion with exact
    distances; the best one refined on all points, then :data:`EXACT_STEPS` steps with exact correspondences on
    the coarse points. Of the basin as refined on the medium points, after the all-points ICP and after the exact
    steps, the one with the best criterion on all points (exact: what the metrics score) is kept, so no stage
    can lower the reported score (the ICP minimises a truncated point-to-plane distance, not the F-score)."""
    basins = _diverse(np.lexsort((np.arange(len(found)), -proxy)), found, s.refine_k, s)
    basins = [i for i in basins if proxy[i] >= proxy[basins[0]] - s.refine_margin]
    refined, _ = _ops.icp(found[basins], P.medium, G.medium, P.field, G.field, s.icp_threshold, s.icp_max_iter,
                          s.icp_scale, s.icp_tolerance, bounds)
    pred_tree = NearestIndex(P.final)
    both = (P.field, G.field)
    medium = np.array([_exact(m, P.medium, G.medium, pred_tree, G.tree, s, both)[0] for m in refined])
    order = np.argsort(-medium, kind="stable")
    best = int(order[0])
    gap = float(medium[best] - medium[order[1]]) if len(order) > 1 else None
    whole, _ = _ops.icp(refined[best:best + 1], P.final, G.final, P.field, G.field, s.icp_threshold,
                        s.icp_max_iter, s.icp_scale, s.icp_tolerance, bounds)
    exact_p = _ops.ExactNearest(pred_tree, P.field.normals)
    exact_g = _ops.ExactNearest(G.tree, G.field.normals)
    final, _ = _ops.icp(whole, P.coarse, G.coarse, exact_p, exact_g, s.icp_threshold,
                        min(EXACT_STEPS, s.icp_max_iter), s.icp_scale, s.icp_tolerance, bounds)
    stages = (refined[best], whole[0], final[0])
    scored = [_exact(m, P.final, G.final, pred_tree, G.tree, s, both) for m in stages]
    k = max(range(len(stages)), key=lambda i: (scored[i][0], -i))  # ties: the earlier stage
    return stages[k], scored[k][0], gap, len(basins) + 2, scored[k][1]


EXACT_STEPS = 8  # ICP iterations with exact correspondences at the end (on the coarse points, both ways)


def _scale_search(pred: np.ndarray, gt: np.ndarray, s: AlignSettings) -> tuple[float, tuple[float, float], float]:
    """(scale reference s0, the ICP's scale bounds, the fields' reach) of a search."""
    s0 = scale_reference(pred, gt, s.scale_reference)
    bounds = (s0 * min(s.scales) / s.scale_margin, s0 * max(s.scales) * s.scale_margin)
    return s0, bounds, max(s.coarse_threshold, s.icp_threshold, s.inlier_threshold)


def _exact(matrix: np.ndarray, pred: np.ndarray, gt: np.ndarray, pred_tree, gt_tree, s: AlignSettings,
           fields_=None):
    """(the criterion's score (percent), the inlier mask (N,) of ``pred``'s points at ``inlier_threshold``)
    with exact nearest neighbours: ``pred`` transformed against ``gt_tree``'s points, ``gt`` against
    ``pred_tree``'s points transformed. ``fields_`` = (the prediction's field, the GT's), fields of the trees'
    points: the F-score and inlier criteria then ask the trees only about the points a field cannot classify
    (:meth:`NearestField.within`; the same values); the Chamfer needs the distances themselves."""
    sc = _ops.scales_of(matrix[None])[0]
    fwd, back = _ops.transform(matrix, pred), _ops.transform(np.linalg.inv(matrix), gt)
    if fields_ is None or s.criterion == "chamfer":
        d_f = gt_tree.distances(fwd)
        d_b = pred_tree.distances(back) * sc
        return float(_ops.score(s.criterion, d_f, d_b, s.inlier_threshold, s.icp_threshold)), d_f <= s.inlier_threshold
    in_f = fields_[1].within(fwd, s.inlier_threshold, gt_tree)
    p = float(in_f.mean())
    if s.criterion == "inliers":
        return 100.0 * p, in_f
    r = float(fields_[0].within(back, s.inlier_threshold, pred_tree, sc).mean())
    return 100.0 * _ops.criterion_value("fscore", p, r), in_f


def _so3_starts(s: AlignSettings, scales, P: Side, G: Side, mats) -> tuple[np.ndarray, int]:
    """Coarse to fine over SO(3) x scales: score the ``so3_steps`` grid, keep the ``top_k`` best at least
    ``diversity_deg`` apart, re-score each on a 3^3 local grid of half the azimuth step; returns the best
    local candidate per start (K,4,4), best first, and the number of candidates scored."""
    inits = mats(so3_grid(s.so3_steps), scales)
    scores = _ops.coarse_scores(inits, P.coarse, G.coarse, P.field, G.field, s.coarse_threshold)
    chosen = _diverse(np.lexsort((np.arange(len(inits)), scores)), inits, s.top_k, s)
    h = 180.0 / s.so3_steps[0]
    local = [euler_rotation(a, e, r) for a in (-h, 0, h) for e in (-h, 0, h) for r in (-h, 0, h)]
    out, n = [], len(inits)
    for i in chosen:
        sim = Similarity.from_matrix(inits[i])
        cand = mats([sim.rotation @ d for d in local], (sim.scale,))
        sc_local = _ops.coarse_scores(cand, P.coarse, G.coarse, P.field, G.field, s.coarse_threshold)
        n += len(cand)
        out.append(cand[int(np.argmin(sc_local))])
    return np.stack(out), n


def naive_grid_align(pred_points: np.ndarray, gt_points: np.ndarray, scales: tuple[float, ...] | None = None,
                     yaw_step_deg: float | None = None, *, settings: AlignSettings | None = None,
                     pred_normals: np.ndarray | None = None, gt_normals: np.ndarray | None = None) -> Alignment:
    """Baseline: the same ICP from every (scale, yaw [, mirror]) of the grid on all ``final_points`` points,
    the best by ``criterion`` with exact distances (no coarse pruning, no certificate: every start is run).

    ``scales``/``yaw_step_deg`` override those of ``settings`` (default :class:`AlignSettings`).
    """
    s = settings or AlignSettings()
    over = {k: v for k, v in (("scales", scales), ("yaw_step_deg", yaw_step_deg)) if v is not None}
    if over:
        s = AlignSettings(**{**{f.name: getattr(s, f.name) for f in fields(s)}, **over})
    pred = _check_points(pred_points, "pred points")
    gt = _check_points(gt_points, "gt points")
    s0, bounds, tau = _scale_search(pred, gt, s)
    P = side(pred, pred_normals, s, tau / bounds[0], PRED_FIELD_CELLS, 0)
    G = side(gt, gt_normals, s, tau, s.field_cells, 1)
    c_pred, c_gt = pred.mean(0), gt.mean(0)
    mirrors = (False, True) if s.mirror else (False,)
    inits = np.stack([_ops.yaw_matrix(s0 * f, y, m, c_pred, c_gt) for m in mirrors for y in s.yaws for f in s.scales])
    found, _ = _ops.icp(inits, P.final, G.final, P.field, G.field, s.icp_threshold, s.icp_max_iter, s.icp_scale,
                        s.icp_tolerance, bounds)
    gt_tree, pred_tree = NearestIndex(gt), NearestIndex(P.final)
    vals = [_exact(m, P.final, G.final, pred_tree, gt_tree, s)[0] for m in found]
    return _finish(found[int(np.argmax(vals))], pred, gt_tree, s, len(inits), len(inits),
                   scale_reference=float(s0), scale_bounds=bounds)
