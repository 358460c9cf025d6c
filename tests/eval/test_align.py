"""Alignment (svrbench.bench.eval.align): recovers known similarities, symmetric/mirror/degenerate cases, settings."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from svrbench.bench.core.similarity import Similarity
from svrbench.bench.eval.icp import decompose, yaw_matrix as yaw_similarity
from svrbench.bench.eval.align import AlignSettings, Alignment, align, apply, log_scales, naive_grid_align
from svrbench.datasets import InputError, load_mesh
from conftest import make_asym_mesh, make_box, make_sphere

N = 4000
FAST = AlignSettings(final_points=N, medium_points=3000)


def yaw_matrix(deg):
    return Similarity.yaw(deg).rotation


def normalise(p):
    lo, hi = p.min(0), p.max(0)
    return (p - (lo + hi) / 2) / (hi - lo).max()


def fscore(a, b, t=0.05):
    pa = np.mean(cKDTree(b).query(a)[0] <= t)
    pb = np.mean(cKDTree(a).query(b)[0] <= t)
    return 0.0 if pa + pb == 0 else 100 * 2 * pa * pb / (pa + pb)


def lumpy():
    """Box with three unequal blobs at different azimuths and heights: no symmetry, chiral."""
    return make_asym_mesh()


def tower():
    """Stacked offset boxes with a cone: elongated in Y, asymmetric about it."""
    return trimesh.util.concatenate([
        make_box([0.5, 0.2, 0.3]),
        make_box([0.2, 0.6, 0.2]).apply_translation([0.15, 0.4, 0.05]),
        trimesh.creation.cone(radius=0.12, height=0.3).apply_translation([-0.2, 0.1, 0.1])])


def sample(mesh, seed, n=N):
    return trimesh.sample.sample_surface(mesh, n, seed=seed)[0]


def make_case(mesh, yaw, scale, mirror=False):
    """GT and a prediction = GT (other samples) rotated by ``yaw`` about +Y, scaled, both normalised.

    Returns (pred, gt, expected alignment scale, expected alignment yaw in degrees, as Alignment.yaw_deg).
    """
    g_raw, p_raw = sample(mesh, 1), sample(mesh, 2)
    if mirror:
        p_raw = p_raw * [-1.0, 1.0, 1.0]
    p_raw = scale * p_raw @ yaw_matrix(yaw).T + [0.3, -0.2, 0.1]
    lg, lp = np.ptp(g_raw, 0).max(), np.ptp(p_raw, 0).max()
    # inverse of Ry(yaw) is Ry(-yaw); inverse of Ry(yaw) Mx is Mx Ry(-yaw) = Ry(yaw) Mx
    return normalise(p_raw), normalise(g_raw), lp / (scale * lg), (yaw if mirror else -yaw) % 360.0


def yaw_err(a, b):
    d = abs(a - b) % 360.0
    return min(d, 360.0 - d)


def test_yaw_matrix_convention():
    assert np.allclose(yaw_matrix(90) @ [0, 0, 1], [1, 0, 0])
    assert np.allclose(yaw_matrix(90) @ [0, 1, 0], [0, 1, 0])
    m = yaw_similarity(2.0, 30.0, True, np.zeros(3), np.array([1.0, 2, 3]))
    s, r, t, mir, yaw = decompose(m)
    assert s == pytest.approx(2.0) and mir and yaw == pytest.approx(30.0) and np.allclose(t, [1, 2, 3])
    assert np.linalg.det(r) == pytest.approx(-1.0)


@pytest.mark.parametrize("shape,yaw,scale", [
    (lumpy, 0.0, 1.0), (lumpy, 37.0, 2.0), (lumpy, 180.0, 0.3), (lumpy, 359.0, 3.0),
    (tower, 90.0, 0.5), (tower, 180.0, 1.7), (tower, 251.0, 2.9)])
def test_recovers_yaw_and_scale(shape, yaw, scale):
    pred, gt, s_expect, yaw_expect = make_case(shape(), yaw, scale)
    a = align(pred, gt, FAST)
    assert fscore(apply(a, pred), gt) >= 99.0
    assert a.scale == pytest.approx(s_expect, rel=0.02)
    assert yaw_err(a.yaw_deg, yaw_expect) < 2.0
    assert not a.mirror and a.inlier_ratio >= 0.99
    dense = FAST.certify_k * 4  # half a yaw step and half a scale step each way around the best starts
    assert a.candidates == len(FAST.scales) * 36 + dense  # the sweep's grid and the denser check's neighbours
    assert a.icp_runs >= a.candidates + FAST.top_k + 1
    assert a.converged and not a.on_bound and a.objective >= 99.0


@pytest.mark.parametrize("name,frame,yaw,scale", [
    ("classic/stanford_bunny/bunny.obj", "y-up", 123.0, 2.5),
    ("gso/Threshold_Porcelain_Teapot_White/model_0.obj", "z-up", 200.0, 0.4)])
def test_recovers_real_mesh(shared_data, name, frame, yaw, scale):
    m = load_mesh(shared_data / name, frame=frame)
    pred, gt, s_expect, yaw_expect = make_case(trimesh.Trimesh(m.vertices, m.faces, process=False), yaw, scale)
    a = align(pred, gt, FAST)
    assert fscore(apply(a, pred), gt) >= 99.0
    assert a.scale == pytest.approx(s_expect, rel=0.02)
    assert yaw_err(a.yaw_deg, yaw_expect) < 3.0


@pytest.mark.parametrize("mesh", [trimesh.creation.cylinder(radius=0.3, height=0.8, sections=64),
                                  make_sphere(subdivisions=3, radius=0.5)], ids=["cylinder", "sphere"])
def test_symmetric_object_converges_deterministically(mesh):
    pred, gt, s_expect, _ = make_case(mesh, 77.0, 1.9)
    a, b = align(pred, gt, FAST), align(pred, gt, FAST)
    assert np.array_equal(a.matrix, b.matrix) and a.yaw_deg == b.yaw_deg
    assert np.all(np.isfinite(a.matrix))
    assert a.inlier_ratio >= 0.99 and fscore(apply(a, pred), gt) >= 99.0
    assert a.scale == pytest.approx(s_expect, rel=0.02)


def test_mirrored_prediction():
    pred, gt, _, yaw_expect = make_case(lumpy(), 140.0, 1.3, mirror=True)
    found = align(pred, gt, AlignSettings(final_points=N, medium_points=3000, mirror=True))
    assert found.mirror and np.linalg.det(found.rotation) == pytest.approx(-1.0)
    assert yaw_err(found.yaw_deg, yaw_expect) < 2.0
    assert fscore(apply(found, pred), gt) >= 99.0
    assert found.candidates == 2 * len(FAST.scales) * 36 + FAST.certify_k * 4
    # Documented outcome with mirror=False: the best proper similarity, clearly worse than the mirror.
    proper = align(pred, gt, FAST)
    assert not proper.mirror and np.linalg.det(proper.rotation) == pytest.approx(1.0)
    assert fscore(apply(proper, pred), gt) < 95.0


def test_collinear_and_coplanar_sets_give_finite_transforms():
    rng = np.random.default_rng(0)
    t = rng.uniform(-0.5, 0.5, (500, 1))
    line = t * [1.0, 0.2, 0.3]
    plane = np.c_[rng.uniform(-0.5, 0.5, 500), np.zeros(500), rng.uniform(-0.3, 0.3, 500)]
    wall = plane[:, [0, 2, 1]]
    for pred, gt in ((line, line[::-1] * 0.9), (plane, plane @ yaw_matrix(30).T), (wall, wall), (line, plane),
                     (line[:3], plane[:4])):
        a = align(pred, gt, FAST)
        assert np.all(np.isfinite(a.matrix)) and a.scale > 0
        assert 0.0 <= a.inlier_ratio <= 1.0
    a = align(plane, plane @ yaw_matrix(30).T, FAST)
    assert a.inlier_ratio >= 0.99


def test_bad_points_raise_input_error():
    ok = np.random.default_rng(0).normal(size=(50, 3))
    with pytest.raises(InputError, match="pred points: needs at least 3"):
        align(ok[:2], ok)
    with pytest.raises(InputError, match="gt points: contains NaN"):
        align(ok, np.vstack([ok, [np.nan, 0, 0]]))
    with pytest.raises(InputError, match=r"gt points: must be an \(N, 3\)"):
        align(ok, ok[:, :2])
    with pytest.raises(InputError, match="all points coincide"):
        align(np.ones((10, 3)), ok)


def test_naive_grid_and_dispatch():
    pred, gt, s_expect, yaw_expect = make_case(tower(), 90.0, 1.0)
    st = AlignSettings(final_points=1500, icp_max_iter=30)
    a = naive_grid_align(pred, gt, scales=(0.9, 1.1), yaw_step_deg=90.0, settings=st)
    assert a.candidates == 8 and a.icp_runs == 8
    assert yaw_err(a.yaw_deg, yaw_expect) < 3.0 and fscore(apply(a, pred), gt) >= 99.0
    b = align(pred, gt, AlignSettings(scales=(0.9, 1.1), yaw_step_deg=90.0, final_points=1500, icp_max_iter=30,
                                      naive_grid=True))
    assert b.icp_runs == 8 and np.array_equal(a.matrix, b.matrix)


def test_alignment_dict_and_apply_consistent():
    pred, gt, _, _ = make_case(lumpy(), 45.0, 1.2)
    a = align(pred, gt, FAST)
    assert isinstance(a, Alignment)
    d = json.loads(json.dumps(a.to_dict()))
    assert set(d) == {"mode", "icp_scale", "scale", "yaw_deg", "mirror", "rotation", "translation", "inlier_ratio", "matrix",
                      "icp_runs", "candidates", "criterion", "objective", "dense_objective", "basin_gap", "converged",
                      "on_bound", "scale_reference", "scale_bounds", "search_objective"}
    assert d["mode"] == "yaw" and d["icp_scale"] is True
    m = np.array(d["matrix"])
    assert np.allclose(m[:3, :3], a.scale * a.rotation) and np.allclose(m[:3, 3], a.translation)
    assert np.allclose(m[3], [0, 0, 0, 1])
    assert np.allclose(apply(a, pred[:5]), pred[:5] @ m[:3, :3].T + m[:3, 3])
    assert np.allclose(a.rotation @ a.rotation.T, np.eye(3), atol=1e-9)


def test_settings_from_mapping():
    s = AlignSettings.from_mapping({"scales": {"min": 0.5, "max": 2.0, "count": 3}, "yaw_step_deg": 7,
                                    "mirror": True, "criterion": "inliers", "top_k": 3})
    assert s.scales == pytest.approx((0.5, 1.0, 2.0)) and s.mirror and s.top_k == 3
    assert len(s.yaws) == 52 and s.yaws[-1] == pytest.approx(357.0)
    assert len(AlignSettings().yaws) == 36 and len(AlignSettings().scales) == 5
    assert log_scales(1, 8, 4) == pytest.approx((1, 2, 4, 8))
    assert AlignSettings.from_mapping({"scales": [1, 1.5]}).scales == (1.0, 1.5)


@pytest.mark.parametrize("d,key,msg", [
    ({"scale": [1.0]}, "scale", "unknown key; known keys: scales,"),
    ({"top_k": "3"}, "top_k", "expected an integer, got str '3'"),
    ({"top_k": 0}, "top_k", "expected an integer >= 1, got 0"),
    ({"mirror": 1}, "mirror", "expected a boolean, got 1"),
    ({"scales": []}, "scales", "expected a non-empty list"),
    ({"scales": [1.0, -2.0]}, "scales[1]", "expected a number > 0, got -2.0"),
    ({"scales": {"min": 2, "max": 1, "count": 3}}, "scales", "expected min <= max"),
    ({"inlier_threshold": -0.1}, "inlier_threshold", "expected a number > 0"),
    ({"icp_threshold": "x"}, "icp_threshold", "expected a number, got str 'x'"),
    ({"criterion": "best"}, "criterion", "expected one of fscore, chamfer, inliers, got 'best'"),
])
def test_settings_errors_name_the_key(d, key, msg):
    with pytest.raises(InputError) as e:
        AlignSettings.from_mapping(d, "prot.toml")
    assert e.value.where == f"prot.toml: key 'alignment.{key}'" and msg in e.value.problem


def test_so3_recovers_random_rotations_of_an_asymmetric_shape():
    """``mode = "so3"``: any rotation (not only yaw) of a chiral shape is recovered, F@0.05 >= 99."""
    from scipy.spatial.transform import Rotation

    m = lumpy()
    gt = normalise(trimesh.sample.sample_surface(m, N, seed=1)[0])
    s = AlignSettings(mode="so3", scales=(1.0,), final_points=N, medium_points=2000, coarse_points=400, top_k=4)
    rng = np.random.default_rng(5)
    for k in range(3):
        R = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
        pred = normalise(trimesh.sample.sample_surface(m, N, seed=10 + k)[0]) @ R.T + rng.normal(0, 0.05, 3)
        a = align(pred, gt, s)
        assert a.mode == "so3" and a.to_dict()["mode"] == "so3"
        assert fscore(apply(a, pred), gt) >= 99.0, (k, a.to_dict())
        ang = np.rad2deg(np.arccos(np.clip((np.trace(a.rotation @ R) - 1) / 2, -1, 1)))
        assert ang < 5.0  # the recovered rotation undoes R


def test_fixed_applies_a_declared_rotation():
    from svrbench.bench.eval.align import euler_rotation

    m = lumpy()
    gt = normalise(trimesh.sample.sample_surface(m, N, seed=1)[0])
    R = euler_rotation(0.0, 90.0, 0.0)  # a 90-degree tilt about x
    pred = gt @ R.T
    fixed = align(pred, gt, AlignSettings(mode="fixed", fixed_rotation_deg=(0.0, -90.0, 0.0)))
    assert fixed.mode == "fixed" and fixed.icp_runs == 0 and fscore(apply(fixed, pred), gt) > 99.9
    with pytest.raises(InputError, match="alignment.mode"):
        AlignSettings.from_mapping({"mode": "sphere"})
    with pytest.raises(InputError, match="alignment.so3_steps"):
        AlignSettings.from_mapping({"so3_steps": [24, 0, 12]})


def _exact_f(pred, gt, t=0.05):
    return fscore(pred, gt, t)


def test_the_inliers_criterion_is_won_by_shrinking_and_fscore_is_not():
    """One-2-3-45's "most inliers" (precision only) prefers a prediction shrunk onto one face of the GT; the
    two-sided F-score prefers the right size. Through align: with the scale held at each start (no ICP scale),
    "inliers" picks the smallest searched scale, "fscore" the right one."""
    from svrbench.bench.eval.icp import criterion_value

    gt = normalise(sample(make_box([1.0, 0.6, 0.8]), 1))
    pred_raw = normalise(sample(make_sphere(subdivisions=3, radius=0.5), 2))
    good = pred_raw * 0.9
    shrunk = pred_raw * 0.04 + [0.0, 0.3, 0.0]  # a tiny ball on the top face
    tree = cKDTree(gt)

    def pr(p):
        return np.mean(tree.query(p)[0] <= 0.05), np.mean(cKDTree(p).query(gt)[0] <= 0.05)

    assert criterion_value("inliers", *pr(shrunk)) > criterion_value("inliers", *pr(good))
    assert criterion_value("fscore", *pr(shrunk)) < 0.2 < criterion_value("fscore", *pr(good))
    base = dict(final_points=N, medium_points=2000, scale_reference="none", scales=log_scales(0.1, 1.0, 6),
                icp_scale=False, yaw_step_deg=90.0)
    by_inliers = align(pred_raw, gt, AlignSettings(criterion="inliers", **base))
    by_f = align(pred_raw, gt, AlignSettings(criterion="fscore", **base))
    assert by_inliers.scale < by_f.scale
    assert fscore(apply(by_inliers, pred_raw), gt) < fscore(apply(by_f, pred_raw), gt) - 5


@pytest.mark.parametrize("seed", [0, 1])
def test_an_imperfect_prediction_scores_the_same_under_a_denser_or_wider_search(seed):
    """The convex hull of a non-convex, chiral GT (a blob-like prediction) under an unknown similarity: the
    F-score after alignment is a property of the two shapes. Half the yaw step, twice the scales, 4x the
    starts and 2x the coarse points, or a scale range 1.6x wider each way, move it by <= 0.5 points; the
    fitted scale is not on the search bound and the certificate says converged."""
    rng = np.random.default_rng(seed)
    gt_mesh = tower()
    hull = gt_mesh.convex_hull
    gt = normalise(sample(gt_mesh, 1))
    yaw, scale = float(rng.uniform(0, 360)), float(rng.uniform(0.5, 2.0))
    pred = normalise(scale * sample(hull, 2) @ yaw_matrix(yaw).T + rng.normal(0, 0.2, 3))
    base = AlignSettings(final_points=N, medium_points=3000)
    dense = AlignSettings(final_points=N, medium_points=3000, yaw_step_deg=5.0, scales=log_scales(1 / 1.4, 1.4, 9),
                          top_k=4 * base.top_k, coarse_points=2 * base.coarse_points)
    step = 1.4 ** 0.5  # the base search's scale step; the wide one keeps it over a range 1.6x wider each way
    wide = AlignSettings(final_points=N, medium_points=3000, scales=tuple(step ** i for i in range(-4, 5)))
    f = {k: _exact_f(apply(align(pred, gt, st), pred), gt) for k, st in (("base", base), ("dense", dense), ("wide", wide))}
    a = align(pred, gt, base)
    assert a.converged and not a.on_bound
    assert 50.0 < f["base"] < 99.0  # imperfect, not degenerate
    assert abs(f["dense"] - f["base"]) <= 0.5 and abs(f["wide"] - f["base"]) <= 0.5, f
    assert a.objective == pytest.approx(f["base"], abs=1.5)  # the certificate's objective is the F it scored


def test_the_scale_reference_makes_the_search_scale_free():
    """A prediction 50x too large is aligned exactly as the same prediction at the right size (the scale
    search is centred on the RMS-radius match, not on 1)."""
    pred, gt, _, _ = make_case(lumpy(), 70.0, 1.0)
    a = align(pred, gt, FAST)
    b = align(pred * 50.0, gt, FAST)
    assert b.scale_reference == pytest.approx(a.scale_reference / 50.0, rel=1e-9)
    assert b.scale * 50.0 == pytest.approx(a.scale, rel=1e-3)
    assert fscore(apply(b, pred * 50.0), gt) >= 99.0


def test_every_sweep_result_starts_an_icp_when_starts_all():
    """``starts = "all"``: the ICP runs from each of the sweep's candidates (plus the denser check and the
    refinements); ``top_k`` runs from at most that many."""
    pred, gt, s_expect, _ = make_case(lumpy(), 37.0, 2.0)
    grid = len(FAST.scales) * 36
    every = align(pred, gt, AlignSettings(final_points=N, medium_points=3000, starts="all"))
    few = align(pred, gt, AlignSettings(final_points=N, medium_points=3000, top_k=2))
    assert every.icp_runs >= 2 * grid + FAST.certify_k * 4  # the sweep's short ICPs, then one from each result
    assert few.icp_runs < grid + 2 + FAST.certify_k * 4 + FAST.refine_k + 2 + 1
    assert every.scale == pytest.approx(s_expect, rel=0.02) and every.objective >= 99.0


def test_no_refinement_stage_is_kept_where_it_lowers_the_score(monkeypatch):
    """The all-points ICP minimises a truncated point-to-plane distance, not the F-score: stages that end
    lower (here forced: the all-points ICP's and the exact steps' results shifted by 0.15) are not kept, and the reported objective is the exact
    F-score at the transform returned."""
    import svrbench.bench.eval.align as AL

    pred, gt, _, _ = make_case(tower(), 90.0, 0.5)
    s = AlignSettings(final_points=N, medium_points=3000)
    honest = align(pred, gt, s)
    real_icp = AL._ops.icp

    def worse_after_medium(inits, pred_q, gt_q, pred_field, *args, **kw):
        out, it = real_icp(inits, pred_q, gt_q, pred_field, *args, **kw)
        if len(pred_q) == N or isinstance(pred_field, AL._ops.ExactNearest):  # all points, then the exact steps
            out = out.copy()
            out[:, 0, 3] += 0.15
        return out, it

    monkeypatch.setattr(AL._ops, "icp", worse_after_medium)
    a = align(pred, gt, s)
    assert a.objective == pytest.approx(fscore(apply(a, pred), gt), abs=1e-6)
    assert a.objective >= 95.0 and honest.objective >= 99.0  # the medium-refined basin, not the shifted one
    assert abs(a.translation[0] - honest.translation[0]) < 0.05


def test_so3_grid_neighbours_are_one_start_whatever_their_rounding():
    """so3 grid neighbours lie exactly diversity_deg apart; their computed angle falls either side of it by
    rounding (azimuths 0 and 30: 29.99999999999998), and the rounding must not decide which starts are kept:
    none of them is distinct from the grid rotation, one 30.5 degrees away is."""
    from svrbench.bench.eval import align as AL
    from svrbench.bench.eval.icp import anchored, angle_deg, euler_rotation, so3_grid

    g = so3_grid((12, 7, 12))
    on = [R for R in g if abs(angle_deg(g[0], R) - 30.0) < 1e-9]
    assert any(angle_deg(g[0], R) < 30.0 for R in on) and any(angle_deg(g[0], R) >= 30.0 for R in on)
    s = AlignSettings(mode="so3", scales=(1.0,), diversity_deg=30.0)
    pair = lambda R: anchored(np.stack([g[0], R]), (1.0,), np.zeros(3), np.zeros(3))  # noqa: E731
    for R in on:
        assert AL._diverse([0, 1], pair(R), 2, s) == [0]
    assert AL._diverse([0, 1], pair(g[0] @ euler_rotation(30.5, 0, 0)), 2, s) == [0, 1]
