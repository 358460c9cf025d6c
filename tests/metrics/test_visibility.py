"""Visible vs hidden surface: the split on analytic cases, and the per-part scores.

A sphere of radius r seen by a pinhole at distance D from its centre shows the cap cos(angle) > r / D:
(1 - r/D) / 2 of its area (half for a distant camera). A prediction exact on that cap and empty behind
scores visible F 100 and hidden F near 0 (only the GT points within tau of the cap's rim are recalled).
"""

import numpy as np
import pytest
import trimesh

from svrbench.bench.core.camera import Camera
from svrbench.bench.eval.cell import ImageInputs, evaluate_cell
from svrbench.bench.eval.protocol import parse_protocol
from svrbench.datasets import mesh_from_arrays
from svrbench.metrics.visibility import part_scores, visible_mask

R = 0.5


def _sphere():
    s = trimesh.creation.icosphere(subdivisions=6, radius=R)
    return np.asarray(s.vertices, np.float64), np.asarray(s.faces, np.int64)


def _protocol(tol=0.01, size=512, thresholds=(0.01, 0.02)):
    return parse_protocol({
        "name": "vis_test", "paper": "test", "version": 1,
        "normalize": {"center": "bbox", "scale": "longest_side", "size": 1.0, "apply": "gt"},
        "sampling": {"n": 60000, "seed": 0},
        "metrics": {"names": ["accuracy", "completeness", "chamfer_l1", "fscore"], "fscore_thresholds": list(thresholds)},
        "visibility": {"tolerance": tol, "size": size},
    }, "vis_test.toml")


class _Item:
    def __init__(self, camera):
        self.camera, self.id = camera, "sphere"


def _cell(pred, gt, camera, protocol=None):
    images = ImageInputs("<arrays>", "y-up", _Item(camera), lambda: None)
    return evaluate_cell(pred, gt, protocol or _protocol(), images)


@pytest.mark.parametrize("distance,fov", [(2.0, 40.0), (60.0, 1.2)])
def test_sphere_visible_share_is_the_analytic_cap(distance, fov):
    v, f = _sphere()
    gt = mesh_from_arrays(v, f)
    cam = Camera(elevation=20.0, azimuth=35.0, radius=distance, fov_deg=fov, width=256, height=256)
    res = _cell(gt, gt, cam)
    expected = 100.0 * (1 - R / distance) / 2  # 37.5 % at D = 2, 49.6 % (about half) at D = 60
    assert res.metrics["visible_share"] == pytest.approx(expected, abs=0.8)
    n = res.notes["visibility"]
    assert n["gt_visible"] + n["gt_hidden"] == 60000
    # a perfect prediction is perfect on both parts (up to the sampling: 60k samples are ~0.007 apart)
    for part in ("visible", "hidden"):
        assert res.metrics[f"{part}:fscore"]["0.02"] == pytest.approx(100.0)
        assert res.metrics[f"{part}:chamfer_l1"] == pytest.approx(res.metrics["chamfer_l1"], rel=0.05)


def test_prediction_exact_on_the_visible_cap_and_empty_behind():
    v, f = _sphere()
    gt = mesh_from_arrays(v, f)
    cam = Camera(elevation=0.0, azimuth=0.0, radius=2.0, fov_deg=40.0)
    # keep the faces on the analytic visible cap: centroid . camera > r^2 (the sphere is centred at 0)
    cen = v[f].mean(1)
    on_sphere = R * cen / np.linalg.norm(cen, axis=1, keepdims=True)
    keep = on_sphere @ cam.position > R * R
    pred = mesh_from_arrays(v, f[keep])
    res = _cell(pred, gt, cam)
    m = res.metrics
    # 100 up to the depth slack: GT samples just past the rim, at a grazing angle, pass the depth test (~0.2 %)
    assert m["visible:fscore"]["0.02"] > 99.5
    # on the cap, the distances are those of two samplings of one surface: the perfect prediction's
    whole = _cell(gt, gt, cam).metrics
    assert m["visible:accuracy"] == pytest.approx(whole["visible:accuracy"], rel=0.1)
    # (the cap prediction carries all its 60k samples on 37.5 % of the area: denser, so closer to the GT's)
    assert m["visible:completeness"] < 1.05 * whole["visible:completeness"]
    # behind: nothing; only the rim band within tau of the cap is recalled (about 2 tau / r ~ 4 % of the
    # hidden area at tau 0.01), so F is a few percent, and completeness is the mean distance to the cap
    assert m["hidden:fscore"]["0.01"] < 6.0
    assert m["hidden:completeness"] > 0.3
    assert m["hidden:fscore"]["0.01"] < m["hidden:fscore"]["0.02"] < 12.0  # a wider band recalls more
    # the whole-surface F sits between the two parts
    assert m["hidden:fscore"]["0.01"] < m["fscore"]["0.01"] < m["visible:fscore"]["0.01"]


def test_depth_test_tolerance_and_outside_image():
    cam = Camera(elevation=0.0, azimuth=0.0, radius=2.0, fov_deg=40.0, width=64, height=64)
    depth = np.full((64, 64), 2.0)  # a wall at z_cv = 2, i.e. the plane z = 0 (camera at z = 2 looking at -z)
    pts = np.array([[0.0, 0.0, 0.0],      # on the wall: visible
                    [0.0, 0.0, -0.004],   # 0.004 behind: within tolerance 0.005
                    [0.0, 0.0, -0.02],    # behind the wall: hidden
                    [5.0, 0.0, 0.0],      # outside the image: hidden
                    [0.0, 0.0, 3.0]])     # behind the camera: hidden
    nrm = np.tile([0.0, 0.0, 1.0], (5, 1))
    assert visible_mask(pts, nrm, depth, cam, 0.005).tolist() == [True, True, False, False, False]
    assert visible_mask(pts, nrm, depth, cam, 0.05).tolist() == [True, True, True, False, False]


def test_part_scores_by_hand():
    # 4 GT samples, parts {0, 1} and {2, 3}; 3 prediction points nearest to GT 0, 0 and 3
    d_pg = np.array([0.0, 0.3, 0.1])
    near = np.array([0, 0, 3])
    d_gp = np.array([0.0, 0.05, 0.5, 0.1])
    a = part_scores(d_pg, near, d_gp, np.array([True, True, False, False]), [0.2])
    assert (a.n_gt, a.n_pred) == (2, 2)
    assert a.accuracy == pytest.approx(0.15) and a.completeness == pytest.approx(0.025)
    assert a.chamfer_l1 == pytest.approx(0.0875)
    assert a.fscore["0.2"] == pytest.approx(100 * 2 * 0.5 * 1.0 / 1.5)  # precision 1/2, recall 2/2
    b = part_scores(d_pg, near, d_gp, np.array([False, False, True, True]), [0.2])
    assert b.accuracy == pytest.approx(0.1) and b.fscore["0.2"] == pytest.approx(100 * 2 * 1 * 0.5 / 1.5)
    empty = part_scores(d_pg, near, d_gp, np.zeros(4, bool), [0.2])
    assert empty.completeness is None and empty.fscore["0.2"] is None and empty.accuracy is None
    nopred = part_scores(d_pg, np.array([0, 0, 0]), d_gp, np.array([False, False, True, True]), [0.2])
    assert nopred.accuracy is None and nopred.fscore["0.2"] == pytest.approx(100 * 0.0)  # recall 1/2, precision 0


def test_no_camera_gives_null_with_reason():
    v, f = _sphere()
    gt = mesh_from_arrays(v, f)
    res = evaluate_cell(gt, gt, _protocol())
    assert res.metrics["visible:fscore"] is None and "no input camera" in res.skipped["visible:fscore"]
    assert res.metrics["fscore"]["0.01"] > 99  # the whole-surface metrics are unaffected


def test_protocol_validation_names_the_key():
    from svrbench.bench.core.errors import InputError

    with pytest.raises(InputError, match="visibility.metrics"):
        parse_protocol({"name": "x", "paper": "p", "metrics": {"names": ["fscore"]},
                        "visibility": {"metrics": ["hausdorff"]}}, "x.toml")
    with pytest.raises(InputError, match="visibility.tolerance"):
        parse_protocol({"name": "x", "paper": "p", "metrics": {"names": ["fscore"]},
                        "visibility": {"tolerance": -1.0}}, "x.toml")
    with pytest.raises(InputError, match="visibility"):
        parse_protocol({"name": "x", "paper": "p", "metrics": {"names": ["volume_iou"]},
                        "visibility": {}}, "x.toml")
