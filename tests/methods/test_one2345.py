"""One-2-3-45 conventions (poses), its elevation estimator, the visual hull and ``one2345-oracle``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from svrbench.bench.core.camera import Camera
from svrbench.bench.core.errors import EstimationFailed, InputError
from svrbench.methods.one2345 import (NEARBY_DELTAS, estimate_elevation, relative_camera, reprojection_error,
                                      source_deltas, stage1_deltas, triangulate)
from svrbench.methods.one2345.elevation import projection_matrix, view_cameras


def _tracks(points, cams):
    """Exact tracks: every point projected into every camera (no visibility)."""
    uvs = [c.project(points)[0] for c in cams]
    return [{k: tuple(uv[i]) for k, uv in enumerate(uvs)} for i in range(len(points))]


def test_triangulate_is_exact_for_exact_projections():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.4, 0.4, (50, 3))
    a, b = Camera(20, 10, 2.0), Camera(-5, 70, 2.5, target=(0.1, 0.0, -0.1))
    (ua, _), (ub, _) = a.project(pts), b.project(pts)
    assert np.abs(triangulate(projection_matrix(a), projection_matrix(b), ua, ub) - pts).max() < 1e-9


@pytest.mark.parametrize("true_elev", [23.0, -12.0, 47.6])
def test_elevation_is_recovered_whatever_the_azimuth_radius_and_target(true_elev):
    """Views rendered around an input at (true_elev, azimuth 140, radius 3.1, off-origin target): the
    estimator's cameras (azimuth 0, radius 1.2, origin) differ by a similarity, which the
    reprojection error cannot see, so the true elevation has (near) zero error and wins."""
    rng = np.random.default_rng(1)
    target = np.array([0.3, -0.2, 0.5])
    pts = target + rng.uniform(-0.5, 0.5, (80, 3))
    base = Camera(true_elev, 140.0, 3.1, 49.1, 256, 256, tuple(target))
    tracks = _tracks(pts, [relative_camera(base, dp, da) for dp, da in NEARBY_DELTAS])
    est = estimate_elevation(tracks, fov_deg=49.1)
    assert est.elevation_deg == round(true_elev)
    curve = dict(est.curve)
    assert curve[est.elevation_deg] == min(curve.values())
    far = [v for k, v in curve.items() if abs(k - est.elevation_deg) >= 5]
    assert min(far) > 10 * curve[est.elevation_deg] + 0.05  # a clear minimum
    exact = reprojection_error(view_cameras(true_elev, NEARBY_DELTAS, 1.2, 256, 49.1), tracks)[0]
    assert exact < 1e-6


def test_elevation_error_norms_and_bad_input():
    cams = view_cameras(10.0, NEARBY_DELTAS, 1.2, 256, 49.1)
    pts = np.random.default_rng(2).uniform(-0.3, 0.3, (20, 3))
    tracks = _tracks(pts, cams)
    shifted = [{k: (u + (1.0 if k == 3 else 0.0), v) for k, (u, v) in t.items()} for t in tracks]
    l1, n = reprojection_error(cams, shifted, "l1")
    l2, _ = reprojection_error(cams, shifted, "l2")
    assert n == 6 * 20 and l1 >= l2 > 0  # 3 starts x 2 reprojections, every point in every view
    with pytest.raises(EstimationFailed, match="three views"):
        estimate_elevation([{0: (1.0, 2.0), 1: (3.0, 4.0)}])
    # a non-finite keypoint costs the same at every candidate: the estimate does not move
    noisy = tracks + [{0: (float("nan"), 5.0), 1: (6.0, 7.0), 2: (8.0, float("inf")), 3: (1.0, 1.0)}]
    assert estimate_elevation(noisy).elevation_deg == estimate_elevation(tracks).elevation_deg == 10.0
    with pytest.raises(InputError, match="norm"):
        estimate_elevation(tracks, norm="l3")


def test_poses_follow_the_official_code():
    assert NEARBY_DELTAS == ((-10.0, 0.0), (10.0, 0.0), (0.0, -10.0), (0.0, 10.0))
    high, low = stage1_deltas(30.0), stage1_deltas(10.0)  # polar 60 <= 75: ring below; polar 80: ring above
    assert high[:4] == low[:4] == ((0.0, 0.0), (0.0, 90.0), (0.0, 180.0), (0.0, 270.0))
    assert high[4:] == tuple((30.0, a) for a in (30.0, 120.0, 210.0, 300.0))
    assert low[4:] == tuple((-30.0, a) for a in (30.0, 120.0, 210.0, 300.0))
    src = source_deltas(30.0)
    assert len(src) == len(set(src)) == 32 and src[:4] == ((-10.0, 0.0), (10.0, 0.0), (0.0, -10.0), (0.0, 10.0))
    c = relative_camera(Camera(30.0, 50.0, 2.0), 10.0, -20.0)  # +10 polar = 10 deg lower
    assert (c.elevation, c.azimuth, c.radius) == (20.0, 30.0, 2.0)


def _sphere_mask(cam: Camera, centre, r):
    o, d = cam.pixel_rays()
    oc = o - np.asarray(centre, float)
    b = d @ oc
    return (b * b - (oc @ oc - r * r) > 0).reshape(cam.height, cam.width)


def test_visual_hull_of_a_sphere():
    from svrbench.methods.one2345.hull import visual_hull

    base = Camera(20.0, 0.0, 1.2, 49.1, 128, 128)
    cams = [relative_camera(base, dp, da) for dp, da in source_deltas(20.0)]
    v, f = visual_hull([_sphere_mask(c, (0, 0, 0), 0.3) for c in cams], cams, resolution=64)
    r = np.linalg.norm(v, axis=1)
    step = 2 * 1.2 * math.tan(math.radians(49.1) / 2) / 63
    assert abs(np.median(r) - 0.3) < 1.5 * step and r.max() < 0.3 + 4 * step  # a hull never shrinks much
    tri = v[f]
    assert np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() > 0  # outward winding


@pytest.mark.parametrize("kind", ["orb", "sift"])
def test_feature_tracks_follow_a_known_shift(kind):
    from svrbench.methods.one2345.tracks import feature_tracks

    rng = np.random.default_rng(3)
    base = np.kron(rng.uniform(0, 1, (24, 24, 3)), np.ones((8, 8, 1)))  # 192² blocky texture
    shifts = [(0, 0), (5, 3), (9, 7)]  # (du, dv) pixels
    imgs = [np.roll(base, (dv, du), axis=(0, 1))[16:176, 16:176] for du, dv in shifts]
    tracks = feature_tracks(imgs, kind=kind)
    assert len(tracks) >= 10
    off = np.array([[t[k][0] - t[0][0] - du, t[k][1] - t[0][1] - dv] for t in tracks for k, (du, dv) in enumerate(shifts)])
    assert np.abs(np.median(off, axis=0)).max() < 0.5  # unbiased
    assert np.mean(np.abs(off).max(1) < 2.0) > 0.9  # ORB corners on coarse pyramid levels are ~1-2 px off


@pytest.fixture(scope="module")
def chair(synthetic_raster):
    return synthetic_raster, next(i for i in synthetic_raster.items() if i.id == "chair_00")


def test_one2345_oracle_end_to_end_and_the_cost_of_a_wrong_elevation(chair, tmp_path):
    """With the estimated elevation the hull matches the GT after One-2-3-45's alignment; forcing
    the elevation 30 deg off distorts it (the paper's Fig. 10), so F drops sharply."""
    from svrbench.bench.eval.geometry import evaluate_meshes
    from svrbench.bench.eval.protocol import load_protocol
    from svrbench.bench.core.meshio import load_mesh
    from svrbench.methods.base import MethodContext
    from svrbench.methods.registry import get_method

    ds, it = chair
    view, ctx = ds.reference_view(it), MethodContext(gt_path=it.gt_path, gt_frame=it.gt_frame)
    gt, proto = load_mesh(it.gt_path, it.gt_frame), load_protocol("one2345_approx")
    f = {}
    for name, opts in (("estimate", {}), ("off30", {"elevation": round(it.camera.elevation) + 30})):
        rec = get_method("one2345-oracle", **opts).reconstruct(view, tmp_path / name, ctx)
        f[name] = evaluate_meshes(load_mesh(rec.mesh_path), gt, proto).metrics["fscore"]["0.05"]
        if name == "estimate":
            assert abs(rec.meta["elevation"]["estimate_deg"] - it.camera.elevation) <= 1.0
            assert rec.meta["source_views"] == 32 and rec.meta["placement"] == "gt"
            assert rec.camera.azimuth == it.camera.azimuth and rec.camera.radius == it.camera.radius
            # the scored mesh is in the GT's frame (issue 23, finding 6): natively, under onet, it lies on the
            # GT (a visual hull is a superset, so completeness is near 0 and accuracy small) and passes the
            # frame check; its own-frame copy is One-2-3-45's (radius 1.2): off by the radius ratio
            nat = evaluate_meshes(load_mesh(rec.mesh_path), gt, load_protocol("onet").with_overrides(samples=5000))
            assert nat.notes["frame_check"]["plausible"] and nat.metrics["chamfer_l1"] < 0.03, nat.metrics
            own = evaluate_meshes(load_mesh(rec.meta["own_frame_mesh"]), gt, load_protocol("onet").with_overrides(samples=5000))
            assert not own.notes["frame_check"]["plausible"] and own.metrics["chamfer_l1"] > 3 * nat.metrics["chamfer_l1"]
    assert f["estimate"] >= 95.0
    assert f["off30"] < f["estimate"] - 20.0


def test_one2345_oracle_options_are_validated():
    from svrbench.methods.registry import get_method

    for bad, key in (({"matcher": "loftr"}, "matcher"), ({"elevation": "high"}, "elevation"),
                     ({"elevation": 75}, "elevation"), ({"resolution": 8}, "resolution")):
        with pytest.raises(InputError, match=key):
            get_method("one2345-oracle", **bad)
