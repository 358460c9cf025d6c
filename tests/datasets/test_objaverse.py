"""Objaverse loader on a fixture in the v1 download layout: glbs/<000-xxx>/<uid>.glb, object-paths.json.gz,
lvis-annotations.json.gz, metadata/<000-xxx>.json.gz. The GLB stores z-up vertices under a node that
turns them +Y up (as Sketchfab's exports of z-up sources do)."""

from __future__ import annotations

import gzip
import json

import numpy as np
import pytest

from conftest import make_asym_mesh
from dataset_fixtures import max_nn_distance
from svrbench.bench.core.errors import InputError
from svrbench.bench.core.frames import frame_matrix
from svrbench.bench.core.meshio import load_mesh
from svrbench.datasets.registry import load_dataset

U1, U2, U3 = "8f3a1c0e5b7d4e2fa9c6b1d0e3f47a21", "0123456789abcdef0123456789abcdef", "ffee0011223344556677889900aabbcc"


def _gz(path, obj):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(gzip.compress(json.dumps(obj).encode()))


def _write_objaverse(root):
    import trimesh

    m = make_asym_mesh()
    canon = np.asarray(m.vertices)
    zup = frame_matrix("z-up")
    node = np.eye(4)
    node[:3, :3] = zup  # the node takes the stored z-up vertices to glTF's +Y up
    scene = trimesh.Scene()
    scene.add_geometry(trimesh.Trimesh(canon @ zup, m.faces, process=False), node_name="Sketchfab_model",
                       transform=node)
    (root / "glbs/000-001").mkdir(parents=True)
    scene.export(root / f"glbs/000-001/{U1}.glb")
    (root / "glbs/000-002").mkdir(parents=True)
    trimesh.creation.box([0.1, 0.2, 0.3]).export(root / f"glbs/000-002/{U3}.glb")
    _gz(root / "object-paths.json.gz", {U1: f"glbs/000-001/{U1}.glb", U2: f"glbs/000-001/{U2}.glb"})
    _gz(root / "lvis-annotations.json.gz", {"chair": [U1], "mug": [U3, U2]})
    _gz(root / "metadata/000-001.json.gz", {U1: {"uid": U1, "name": "Asymmetric thing", "license": "by"}})
    return canon


def test_objaverse_glb_canonical_lvis_and_licence(tmp_path):
    canon = _write_objaverse(tmp_path)
    ds = load_dataset("objaverse", root=tmp_path)
    assert ds.frame == "y-up" and "ODC-By" in ds.attribution
    items = ds.items()
    assert [i.id for i in items] == sorted([U1, U3])  # every GLB on disk
    a = items[[i.id for i in items].index(U1)]
    assert a.category == "chair" and a.meta["license"] == "by" and a.meta["name"] == "Asymmetric thing"
    assert a.camera is not None and a.meta["view_source"] == "rendered-from-gt"
    assert max_nn_distance(load_mesh(a.gt_path, frame=a.gt_frame).vertices, canon) < 1e-5
    b = items[[i.id for i in items].index(U3)]
    assert b.category == "mug" and "license" not in b.meta  # found on disk though object-paths lacks it


def test_objaverse_uids_categories_and_missing_glb(tmp_path):
    _write_objaverse(tmp_path)
    items = load_dataset("objaverse", root=tmp_path, categories=["mug"]).items()
    assert [i.id for i in items] == sorted([U2, U3])
    missing = items[[i.id for i in items].index(U2)]
    assert f"GLB of uid {U2} not found" in missing.meta["error"] and f"{U2}.glb" in missing.meta["error"]
    assert not items[[i.id for i in items].index(U3)].meta.get("error")
    assert [i.id for i in load_dataset("objaverse", root=tmp_path, uids=[U3]).items()] == [U3]
    with pytest.raises(InputError, match="unknown LVIS categories: sofa"):
        load_dataset("objaverse", root=tmp_path, categories=["sofa"])
    (tmp_path / "lvis-annotations.json.gz").write_bytes(b"not gzip")
    with pytest.raises(InputError, match="lvis-annotations.json.gz: cannot be inflated"):
        load_dataset("objaverse", root=tmp_path)
    with pytest.raises(InputError, match="Objaverse folder not found"):
        load_dataset("objaverse", root=tmp_path / "nope")
