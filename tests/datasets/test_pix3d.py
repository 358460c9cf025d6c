"""Pix3D loader on a fixture in the real ``pix3d.json`` format: the model in Pix3D's frame (+x left,
+z inward), a photo and mask made by Pix3D's own camera rule (demo.py), a rolled camera."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import make_asym_mesh
from dataset_fixtures import iou, max_nn_distance, rasterize, save_png, write_obj
from svrbench.bench.core.errors import InputError
from svrbench.bench.core.meshio import load_mesh
from svrbench.datasets.registry import load_dataset

W, H, F_MM = 200, 150, 40.0
T = np.array([0.08, -0.05, 2.6])


def _pix3d_project(p_model, rot, t, w=W, h=H, f_mm=F_MM):
    """Pix3D's rendering rule, written out: camera at the origin looking along +z, image-right = -x,
    image-up = +y, f_px = f_mm / 32 * width, principal point at the centre."""
    pc = p_model @ rot.T + t
    f = f_mm / 32 * w
    return np.stack([w / 2 - f * pc[:, 0] / pc[:, 2], h / 2 - f * pc[:, 1] / pc[:, 2]], 1), pc[:, 2]


def _write_pix3d(root, rot, entries_extra=()):
    mesh = make_asym_mesh()
    canon = np.asarray(mesh.vertices)
    native = canon * np.array([-1.0, 1.0, -1.0])  # canonical (+X right, +Z front) -> Pix3D (+x left, +z inward)
    write_obj(root / "model/chair/fake_chair/model.obj", native, mesh.faces)
    uv, z = _pix3d_project(native, rot, T)
    mask = rasterize(uv, z, mesh.faces, W, H)
    photo = np.ones((H, W, 3))
    photo[mask] = (0.6, 0.3, 0.2)
    save_png(root / "img/chair/0001.png", photo)
    save_png(root / "mask/chair/0001.png", mask)
    entry = {"img": "img/chair/0001.png", "mask": "mask/chair/0001.png", "model": "model/chair/fake_chair/model.obj",
             "category": "chair", "img_size": [W, H], "rot_mat": rot.tolist(), "trans_mat": T.tolist(),
             "focal_length": F_MM, "inplane_rotation": 0.4, "bbox": [10, 10, 100, 100], "truncated": False}
    (root / "pix3d.json").write_text(json.dumps([entry, *entries_extra]))
    return canon, mesh.faces, mask


@pytest.fixture
def rolled():
    return Rotation.from_euler("zxy", [45, 20, 35], degrees=True).as_matrix()


def test_pix3d_mesh_canonical_and_camera_projects_onto_mask(tmp_path, rolled):
    canon, _, mask = _write_pix3d(tmp_path, rolled)
    ds = load_dataset("pix3d", root=tmp_path)
    assert ds.frame == "matrix:-1,0,0,0,1,0,0,0,-1" and "CC BY 4.0" in ds.attribution
    (it,) = ds.items()
    assert it.id == "chair_0001" and it.category == "chair" and not it.meta.get("error") and not it.textured
    # the GT as loaded is the asymmetric mesh in its known canonical pose
    m = load_mesh(it.gt_path, frame=it.gt_frame)
    assert max_nn_distance(m.vertices, canon) < 1e-6
    # a rolled camera: levelled, so the photo is resampled and the files are not the view as they are
    assert abs(it.meta["leveling"]["roll_deg"]) > 20 and it.image_path is None
    v = ds.reference_view(it)
    assert v.source == "photo" and v.camera == it.camera and v.mask.shape == (it.camera.height, it.camera.width)
    uv, z = it.camera.project(m.vertices)
    ours = rasterize(uv, z, m.faces, it.camera.width, it.camera.height)
    assert iou(ours, v.mask) > 0.95
    assert abs(v.mask.sum() - mask.sum()) < 0.05 * mask.sum()  # resampling keeps the object's area
    # the photo's colour came along, and outside the mask is white
    assert np.allclose(v.rgb[v.mask].mean(0), (0.6, 0.3, 0.2), atol=0.03) and (v.rgb[~v.mask] == 1).all()
    # ignoring the in-plane rotation does not fit: the unlevelled mask at the camera's own size
    from dataclasses import replace

    f_px = it.meta["leveling"]["focal_px"]
    flat = replace(it.camera, width=W, height=H, fov_deg=float(np.degrees(2 * np.arctan(0.5 * H / f_px))))
    assert flat.focal_px == pytest.approx(it.camera.focal_px)
    uv2, z2 = flat.project(m.vertices)
    assert iou(rasterize(uv2, z2, m.faces, W, H), mask) < 0.7
    # the project's rasteriser agrees: the GT rendered at the item's camera covers the levelled mask
    from svrbench.bench.render.raster import RasterScene

    try:
        rendered = RasterScene.from_file(it.gt_path, frame=it.gt_frame).render(it.camera, ("mask",)).mask
    except Exception as e:  # no GL context on this machine
        pytest.skip(f"rasteriser unavailable: {type(e).__name__}: {e}")
    assert iou(np.asarray(rendered, bool), v.mask) > 0.95


def test_pix3d_unrolled_camera_uses_the_files_as_they_are(tmp_path):
    # a camera on the horizon turned about the vertical only: no roll, the photo is the view as it is
    rot = Rotation.from_euler("y", 40, degrees=True).as_matrix()
    _, _, mask = _write_pix3d(tmp_path, rot)
    (it,) = load_dataset("pix3d", root=tmp_path).items()
    assert abs(it.meta["leveling"]["roll_deg"]) < 1e-6 and it.image_path.endswith("0001.png")
    assert (it.camera.width, it.camera.height) == (W, H)
    assert abs(it.camera.elevation) < 1e-6
    m = load_mesh(it.gt_path, frame=it.gt_frame)
    uv, z = it.camera.project(m.vertices)
    assert iou(rasterize(uv, z, m.faces, W, H), mask) > 0.97


def test_pix3d_bad_entries_fail_their_items_only(tmp_path, rolled):
    bad = [{"img": "img/chair/0002.png", "category": "chair"},  # keys missing
           {"img": "img/chair/0003.png", "mask": "mask/chair/0001.png", "model": "model/chair/nope/model.obj",
            "category": "chair", "img_size": [W, H], "rot_mat": np.eye(3).tolist(), "trans_mat": [0, 0, 2],
            "focal_length": 30},  # model missing
           {"img": "img/chair/0001.png", "mask": "mask/chair/0001.png", "model": "model/chair/fake_chair/model.obj",
            "category": "chair", "img_size": [W, H], "rot_mat": (2 * np.eye(3)).tolist(), "trans_mat": [0, 0, 2],
            "focal_length": 30},  # not a rotation
           "not an object"]
    _write_pix3d(tmp_path, rolled, bad)
    items = load_dataset("pix3d", root=tmp_path).items()
    assert len(items) == 5 and not items[0].meta.get("error")
    errs = [i.meta.get("error", "") for i in items[1:]]
    assert "missing key(s) mask, model, img_size, rot_mat, trans_mat, focal_length" in errs[0]
    assert "model file not found" in errs[1] and "nope/model.obj" in errs[1]
    assert "rot_mat is not a rotation" in errs[2] and "pix3d.json [3]" in errs[2]
    assert "not a JSON object" in errs[3]
    assert all("\n" not in e for e in errs)
    assert len({i.id for i in items}) == 5


def test_pix3d_index_errors_and_filters(tmp_path, rolled):
    with pytest.raises(InputError, match="Pix3D folder not found"):
        load_dataset("pix3d", root=tmp_path / "absent")
    with pytest.raises(InputError, match="pix3d.json"):
        load_dataset("pix3d", root=tmp_path)
    (tmp_path / "pix3d.json").write_text("{not json")
    with pytest.raises(InputError, match="cannot be read as JSON"):
        load_dataset("pix3d", root=tmp_path)
    (tmp_path / "pix3d.json").write_text("{}")
    with pytest.raises(InputError, match="must be a JSON list"):
        load_dataset("pix3d", root=tmp_path)
    _write_pix3d(tmp_path, rolled)
    with pytest.raises(InputError, match="no annotations left"):
        load_dataset("pix3d", root=tmp_path, categories=["sofa"])
    (tmp_path / "s1_test.json").write_text(json.dumps({"images": [{"file_name": "img/chair/0001.png"}]}))
    assert len(load_dataset("pix3d", root=tmp_path, split="s1_test.json").items()) == 1
    (tmp_path / "empty_split.json").write_text(json.dumps(["img/chair/9999.png"]))
    with pytest.raises(InputError, match="no annotations left"):
        load_dataset("pix3d", root=tmp_path, split="empty_split.json")
