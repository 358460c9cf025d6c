"""Normal-map metrics on the analytic case: a cube against the same cube rotated by a known small angle.

Turning the cube by theta about +Y turns its side-face normals by exactly theta and leaves the top face's
unchanged, so every pixel where both renders show the same face has error theta (side) or 0 (top); only
the thin band where the silhouettes and face edges moved differs.
"""

import numpy as np
import pytest
import trimesh

from svrbench.bench.core.camera import Camera
from svrbench.bench.eval.cell import evaluate_cell
from svrbench.bench.eval.protocol import parse_protocol
from svrbench.bench.render.raster import RasterScene
from svrbench.datasets import mesh_from_arrays
from svrbench.metrics.normal_maps import angular_error, normal_psnr, pool, sharp_mask, view_errors

CAM = Camera(elevation=30.0, azimuth=30.0, radius=3.0, fov_deg=40.0, width=192, height=192)


def _rot_y(deg):
    a = np.radians(deg)
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


def _cube():
    b = trimesh.creation.box()
    return np.asarray(b.vertices, float), np.asarray(b.faces, np.int64)


def _maps(theta):
    v, f = _cube()
    g = RasterScene.from_arrays(v, f).render(CAM, outputs=("mask", "normal"))
    p = RasterScene.from_arrays(v @ _rot_y(theta).T, f).render(CAM, outputs=("mask", "normal"))
    return g, p


@pytest.mark.parametrize("theta", [5.0, 15.0])
def test_rotated_cube_errors_are_the_rotation_angle(theta):
    g, p = _maps(theta)
    ve = view_errors(g.normal, g.mask, p.normal, p.mask, sharp_deg=30.0)
    both = g.mask & p.mask
    n_gt = g.normal[both].astype(np.float64)
    expected = angular_error(n_gt, n_gt @ _rot_y(theta).T)  # theta on the side faces, 0 on the top
    side = expected > theta / 2
    assert np.allclose(expected[side], theta, atol=0.05) and side.mean() > 0.3 and (~side).mean() > 0.1
    # which cube face each render shows at a pixel (the prediction's turned back by the rotation)
    axes = np.concatenate([np.eye(3), -np.eye(3)])
    face_gt = np.argmax(n_gt @ axes.T, axis=1)
    face_pred = np.argmax(p.normal[both].astype(np.float64) @ _rot_y(theta) @ axes.T, axis=1)
    same = face_gt == face_pred
    assert same.mean() > (0.9 if theta == 5.0 else 0.8)  # all but the band where the faces' edges moved
    err_ok = np.abs(ve.errors - expected) < 0.05  # float32 normals: arccos near 1 resolves ~0.03 deg
    assert err_ok[same].all() and (ve.errors[~same] > 45).all()  # the band: another face, ~90 deg off
    out = pool([ve], (theta / 2, 11.25, 22.5))
    # exact: the matched top-face pixels (error 0) pass theta/2; the matched side pixels (error theta) pass
    # 11.25 only for theta = 5; the band (> 45 deg) passes none
    top = 100 * (same & ~side).mean()
    assert out["normal_acc"][repr(theta / 2)] == pytest.approx(top)
    assert out["normal_acc"]["11.25"] == pytest.approx(100 * same.mean() if theta == 5.0 else top)
    assert out["normal_acc"]["22.5"] == pytest.approx(100 * same.mean())
    assert ve.errors[same].mean() == pytest.approx(theta * side[same].mean(), abs=0.05)
    assert np.isfinite(out["normal_psnr"]) and out["normal_psnr"] < 40


def test_identical_maps_are_perfect_and_sharp_pixels_are_the_cube_edges():
    g, _ = _maps(0.0)
    ve = view_errors(g.normal, g.mask, g.normal, g.mask, sharp_deg=30.0)
    out = pool([ve], (11.25,))
    assert out["normal_angle"] == 0.0 and out["normal_acc"]["11.25"] == 100.0 and out["normal_psnr"] == float("inf")
    assert out["sharp:normal_angle"] == 0.0
    # sharp pixels: exactly the covered pixels with a covered 4-neighbour on another face of the cube
    axes = np.concatenate([np.eye(3), -np.eye(3)])
    label = np.argmax(g.normal.astype(np.float64) @ axes.T, axis=-1)
    m = g.mask
    expect = np.zeros_like(m)
    for a, b in (((slice(None, -1), slice(None)), (slice(1, None), slice(None))),
                 ((slice(None), slice(None, -1)), (slice(None), slice(1, None)))):
        diff = m[a] & m[b] & (label[a] != label[b])
        expect[a] |= diff
        expect[b] |= diff
    got = sharp_mask(g.normal, m, 30.0)
    assert got.sum() > 50 and np.array_equal(got, expect)


def test_psnr_counts_coverage():
    n = np.zeros((4, 4, 3))
    n[..., 2] = 1.0
    full, half = np.ones((4, 4), bool), np.zeros((4, 4), bool)
    half[:2] = True
    # uncovered pixels encode 0.5 grey: the z channel differs by 0.5 on 8 of 16 pixels, in 1 of 3 channels
    assert normal_psnr(n, full, n, half) == pytest.approx(10 * np.log10(1 / (0.25 * 8 / 48)))


def test_cell_with_a_rig():
    v, f = _cube()
    gt = mesh_from_arrays(v, f)
    pred = mesh_from_arrays(v @ _rot_y(5.0).T, f)
    proto = parse_protocol({"name": "nm", "paper": "ours", "metrics": {"names": []},
                            "normal_maps": {"rig": "syncdreamer_16", "size": 96}}, "nm.toml")
    same = evaluate_cell(gt, gt, proto)
    assert same.metrics["normal_angle"] == 0.0 and same.metrics["normal_psnr"] == float("inf")
    assert same.notes["normal_maps"]["views"] == 16
    rot = evaluate_cell(pred, gt, proto)
    assert 2.0 < rot.metrics["normal_angle"] < 5.0 + 3.0  # side faces 5, top 0, plus the edge band
    assert rot.metrics["sharp:normal_angle"] > rot.metrics["normal_angle"]  # the moved edges
    assert set(rot.metrics["normal_acc"]) == {"11.25", "22.5", "30.0"}
