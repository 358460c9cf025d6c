"""OmniObject3D loader on a fixture in the real layout: raw_scans/<cat>/<obj>/Scan/Scan.obj (+Y up, scan
units) and blender_renders/<cat>/<obj>/render/{transforms.json, images/r_0.png} made by the Blender rule
(object scaled by `scale`, OBJ +Y -> Blender +Z, camera tracking the origin with +Z up)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from conftest import make_asym_mesh
from dataset_fixtures import iou, max_nn_distance, rasterize, save_png, write_obj
from svrbench.bench.core.meshio import load_mesh
from svrbench.datasets.registry import load_dataset

UNITS, W, H, ANGLE_X = 40.0, 160, 120, 0.69


def _blender_c2w(pos):
    """Blender camera matrix_world tracking the origin (TRACK_NEGATIVE_Z, UP_Y: camera +y toward world +Z)."""
    back = pos / np.linalg.norm(pos)
    right = np.cross([0, 0, 1.0], back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = right, up, back, pos
    return m


def _write_oo3d(root, with_render=True):
    mesh = make_asym_mesh()
    canon = np.asarray(mesh.vertices)
    scan = root / "raw_scans/toy_train/toy_train_001/Scan"
    write_obj(scan / "Scan.obj", canon * UNITS, mesh.faces)  # +Y up, in scan units
    (root / "raw_scans/toy_train/toy_train_002/Scan").mkdir(parents=True)  # a folder without its scan
    if not with_render:
        return canon, None
    scale = 1 / UNITS
    blender = np.stack([canon[:, 0], -canon[:, 2], canon[:, 1]], 1) * UNITS * scale  # import axes, then scale
    c2w = _blender_c2w(np.array([2.2, -3.0, 1.6]))
    p = (blender - c2w[:3, 3]) @ c2w[:3, :3]  # camera coordinates (OpenGL: looks along -z)
    f = 0.5 * W / math.tan(0.5 * ANGLE_X)
    uv = np.stack([W / 2 + f * p[:, 0] / -p[:, 2], H / 2 - f * p[:, 1] / -p[:, 2]], 1)
    mask = rasterize(uv, -p[:, 2], mesh.faces, W, H)
    rgba = np.zeros((H, W, 4))
    rgba[mask] = (0.2, 0.5, 0.7, 1.0)
    rend = root / "blender_renders/toy_train/toy_train_001/render"
    save_png(rend / "images/r_0.png", rgba)
    frames = [{"file_path": "/mnt/cluster/somewhere/render/r_0", "rotation": 0.3, "transform_matrix": c2w.tolist(),
               "scale": scale}]
    (rend / "transforms.json").write_text(json.dumps({"camera_angle_x": ANGLE_X, "frames": frames}))
    return canon, mask


def test_omniobject3d_scan_canonical_and_render_camera(tmp_path):
    canon, mask = _write_oo3d(tmp_path)
    ds = load_dataset("omniobject3d", root=tmp_path)
    assert ds.frame == "y-up" and "CC BY 4.0" in ds.attribution
    ok, missing = ds.items()
    assert ok.id == "toy_train_001" and ok.category == "toy_train" and not ok.meta.get("error")
    assert "Scan/Scan.obj" in missing.meta["error"] and "scan not found" in missing.meta["error"]
    m = load_mesh(ok.gt_path, frame=ok.gt_frame)
    assert max_nn_distance(m.vertices, canon * UNITS) < 1e-5  # +Y up already; scan units kept
    assert ok.meta["view_source"] == "dataset" and ok.image_path == ok.meta["render"]  # no roll: used as it is
    assert abs(ok.camera.radius - math.sqrt(2.2**2 + 3**2 + 1.6**2) * UNITS) < 1e-6
    assert ok.camera.elevation == pytest.approx(math.degrees(math.asin(1.6 / math.sqrt(2.2**2 + 9 + 1.6**2))))
    v = ds.reference_view(ok)
    assert v.camera == ok.camera and v.mask.shape == (H, W)
    uv, z = ok.camera.project(m.vertices)
    assert iou(rasterize(uv, z, m.faces, W, H), v.mask) > 0.97
    assert iou(v.mask, mask) == 1.0


def test_omniobject3d_without_renders_and_bad_transforms(tmp_path):
    _write_oo3d(tmp_path, with_render=False)
    it = load_dataset("omniobject3d", root=tmp_path / "raw_scans").items()[0]
    assert it.meta["view_source"] == "rendered-from-gt" and it.camera is not None and it.image_path is None
    _write_oo3d(tmp_path / "b")
    t = tmp_path / "b/blender_renders/toy_train/toy_train_001/render/transforms.json"
    t.write_text(json.dumps({"frames": []}))
    it = load_dataset("omniobject3d", root=tmp_path / "b").items()[0]
    assert "camera_angle_x" in it.meta["error"] and "transforms.json" in it.meta["error"]
    ok = load_dataset("omniobject3d", root=tmp_path / "b", renders=False).items()[0]
    assert not ok.meta.get("error") and ok.meta["view_source"] == "rendered-from-gt"
