"""3D-FUTURE loader on a fixture in the release layout: 3D-FUTURE-model/<model_id>/{raw_model.obj, model.mtl,
texture.png} and model_info.json (a list with model_id / super-category / category / style ...)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import make_asym_mesh
from dataset_fixtures import iou, max_nn_distance, rasterize
from svrbench.bench.core.errors import InputError
from svrbench.bench.core.meshio import load_mesh
from svrbench.datasets.registry import load_dataset

MID = "0a1b2c3d-4e5f-4a6b-8c7d-9e0f1a2b3c4d"


def _write_future(root):
    from PIL import Image

    m = make_asym_mesh()
    canon = np.asarray(m.vertices)
    d = root / "3D-FUTURE-model" / MID
    d.mkdir(parents=True)
    lines = ["mtllib model.mtl", "usemtl m"] + [f"v {a:.9f} {b:.9f} {c:.9f}" for a, b, c in canon] + ["vt 0.5 0.5"]
    lines += [f"f {a + 1}/1 {b + 1}/1 {c + 1}/1" for a, b, c in m.faces]
    (d / "raw_model.obj").write_text("\n".join(lines) + "\n")  # y-up, metres, as 3D-FRONT places it
    (d / "model.mtl").write_text("newmtl m\nKd 1 1 1\nmap_Kd texture.png\n")
    Image.fromarray(np.tile(np.array([[[200, 40, 30]]], np.uint8), (8, 8, 1))).save(d / "texture.png")
    info = [{"model_id": MID, "style": "Modern", "theme": None, "material": "Wood", "super-category": "Chair",
             "category": "Lounge Chair / Cafe Chair / Office Chair"},
            {"model_id": "missing-model", "super-category": "Table", "category": None},
            {"style": "no id"}]
    (root / "3D-FUTURE-model" / "model_info.json").write_text(json.dumps(info))
    return canon


def test_future3d_canonical_categories_and_view(tmp_path):
    canon = _write_future(tmp_path)
    ds = load_dataset("3d-future", root=tmp_path / "3D-FUTURE-model")
    assert ds.frame == "y-up" and "3D-FUTURE Data Sets Use License Agreement" in ds.attribution
    good, missing, noid = ds.items()
    assert good.id == MID and good.category == "lounge chair/cafe chair/office chair"
    assert good.meta["super_category"] == "chair" and good.meta["style"] == "Modern" and good.textured
    m = load_mesh(good.gt_path, frame=good.gt_frame)
    assert max_nn_distance(m.vertices, canon) < 1e-6
    assert "raw_model.obj" in missing.meta["error"] and "model file not found" in missing.meta["error"]
    assert missing.category == "unknown" and "model_id" in noid.meta["error"]
    v = ds.reference_view(good)
    uv, z = good.camera.project(m.vertices)
    assert iou(rasterize(uv, z, m.faces, good.camera.width, good.camera.height), v.mask) > 0.95
    assert np.allclose(v.rgb[v.mask].mean(0), np.array([200, 40, 30]) / 255, atol=3 / 255)  # texture.png used
    with pytest.raises(InputError, match="missing-model"):
        ds.reference_view(missing)


def test_future3d_filters_and_errors(tmp_path):
    _write_future(tmp_path)
    root = tmp_path / "3D-FUTURE-model"
    assert [i.id for i in load_dataset("3d-future", root=root, super_categories=["Chair"]).items()] == [MID]
    assert [i.id for i in load_dataset("3d-future", root=root, model_ids=[MID]).items()] == [MID]
    with pytest.raises(InputError, match="no models left"):
        load_dataset("3d-future", root=root, categories=["sofa"])
    with pytest.raises(InputError, match="mesh must be one of raw_model, normalized_model"):
        load_dataset("3d-future", root=root, mesh="model")
    (root / "model_info.json").unlink()
    with pytest.raises(InputError, match="model_info.json"):
        load_dataset("3d-future", root=root)
