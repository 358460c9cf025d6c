"""Import-to-score (issue 23, Build 1-2): perfect outputs written in a method's own frame and file layout,
brought in by ``svrbench import``, scored through the runner (``svrbench run``), must score perfect natively.

SyncDreamer's GSO30 is checked object by object (yaws 0, 180, 225, 112.5, 270 and -90): the test writes each
object's ``mesh.ply`` as SyncDreamer's own evaluation expects it (``eval_mesh.py`` transform_gt: norm_coords,
then R_z(-angle), transcribed here), in the subset's layout with the released input view ``000.png``, so the
runner turns it by the item camera's azimuth and the protocol must yaw it exactly once.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tests.conftest import make_asym_mesh

from svrbench.bench.eval.protocol import load_protocol

YAWS = {"teapot": 0.0, "elephant": 180.0, "shoe": 225.0, "sorter": 112.5, "chicken": 270.0, "sofa": -90.0}


def _transform_gt(raw: np.ndarray, angle_deg: float) -> np.ndarray:
    """SyncDreamer eval_mesh.py:109-126, transcribed: scale by 1 / longest bbox side, centre the bbox, then
    v @ R.T with R = euler2mat(-angle, 0, 0, 'szyx') = R_z(-angle)."""
    v = raw * (1 / np.max(raw.max(0) - raw.min(0)))
    v = v - (v.max(0) + v.min(0)) / 2
    a = math.radians(-angle_deg)
    rz = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])
    return v @ rz.T


def _gso_raw():
    """An asymmetric object in GSO's raw frame (metres, +Z up, resting on z = 0, off the origin)."""
    m = make_asym_mesh()
    m.apply_scale(0.21)
    lo = m.bounds[0]
    m.apply_translation([0.03 - lo[0], -0.02 - lo[1], -lo[2]])
    return m


def _write_png(path, size=256):
    from PIL import Image

    a = np.zeros((size, size, 4), np.uint8)
    a[size // 4: 3 * size // 4, size // 4: 3 * size // 4] = (200, 120, 60, 255)
    Image.fromarray(a, "RGBA").save(path)


@pytest.fixture(scope="module")
def gso30(tmp_path_factory):
    """A GSO root with SyncDreamer's 30 folder names (each the same raw object and a 000.png) and
    SyncDreamer-layout outputs for the objects of YAWS."""
    from svrbench.datasets.gso_subsets import load_subsets

    root = tmp_path_factory.mktemp("gso30")
    raw = _gso_raw()
    outs = root.parent / (root.name + "_outputs")
    for oid in load_subsets()["syncdreamer-gso30"].ids:
        d = root / oid / "meshes"
        d.mkdir(parents=True)
        raw.export(d / "model.obj")
        _write_png(root / oid / "000.png")
    import trimesh

    for oid, yaw in YAWS.items():
        o = outs / oid / "renderer" / f"{oid}-neus"
        o.mkdir(parents=True)
        trimesh.Trimesh(_transform_gt(np.asarray(raw.vertices), yaw), raw.faces, process=False).export(o / "mesh.ply")
    return root, outs, raw


def _run(tmp, root, index, protocols, label="syncdreamer"):
    from svrbench.bench.harness.config import load_config
    from svrbench.bench.harness.executors import InlineExecutor
    from svrbench.bench.harness.runner import Runner

    cfg = tmp / "run.toml"
    names = ", ".join(json.dumps(p) for p in protocols)
    cfg.write_text(f'[run]\nout = "{tmp / "run"}"\nseed = 0\nworkers = 1\n'
                   f'[dataset]\nname = "gso"\npath = "{root}"\noptions = {{ subset = "syncdreamer-gso30" }}\n'
                   f'[[methods]]\nid = "imported"\nlabel = "{label}"\noptions = {{ index = "{index}" }}\n'
                   f'[protocols]\nnames = [{names}]\n')
    Runner(load_config(cfg), executor=InlineExecutor(), progress=False).run()
    return tmp / "run" / "records" / label


def test_syncdreamer_gso30_through_import_and_run_scores_perfect(gso30, tmp_path):
    """CD <= 1e-6 and IoU = 1 at every yaw of the table (0, 180, 225, 112.5, 270, -90), natively, the GT's yaw
    applied once; the frame check passes; objects without an output are failed records that say why."""
    from svrbench.bench.cli import main

    root, outs, _ = gso30
    assert main(["import", "syncdreamer", str(outs), "--out", str(tmp_path / "imp")]) == 0
    index = tmp_path / "imp" / "imports" / "syncdreamer" / "index.json"
    recs = _run(tmp_path, root, index, ["syncdreamer_gso30"])
    for oid, yaw in YAWS.items():
        r = json.loads((recs / "syncdreamer_gso30" / oid / "record.json").read_text())
        assert r["status"] == "ok", (oid, r.get("error"))
        m = r["metrics"]
        assert m["chamfer_l1"] <= 1e-6 and m["volume_iou"] == 1.0, (oid, yaw, m)
        assert r["notes"]["gt_rotation_deg"] == pytest.approx(-yaw) and r["notes"]["frame_check"]["plausible"]
    other = json.loads((recs / "syncdreamer_gso30" / "bell" / "record.json").read_text())
    assert other["status"] == "failed" and "no output for item 'bell'" in other["error"]


def test_the_old_azimuth0_would_have_rotated_the_yaw0_objects(gso30, tmp_path):
    """The preset before the fix (azimuth0 = -y) puts the yaw-0 teapot 90 deg off: CD well above 0, the
    frame check flags it (elongated object turned), so the matrix above is what catches the error."""
    from svrbench.methods.imported import import_outputs

    root, outs, _ = gso30
    from svrbench.methods.preset_spec import PRESET_DIR

    bad = tmp_path / "presets"
    bad.mkdir()
    text = (PRESET_DIR / "syncdreamer.toml").read_text().replace('azimuth0 = "+x"', 'azimuth0 = "-y"')
    (bad / "syncdreamer.toml").write_text(text)
    idx = import_outputs(str(bad / "syncdreamer.toml"), outs, tmp_path / "imp")
    assert "teapot" in idx["items"]
    index = tmp_path / "imp" / "imports" / "syncdreamer" / "index.json"
    recs = _run(tmp_path, root, index, ["syncdreamer_gso30"], label="old")
    r = json.loads((recs / "syncdreamer_gso30" / "teapot" / "record.json").read_text())
    assert r["status"] == "ok" and r["metrics"]["chamfer_l1"] > 0.02 and r["metrics"]["volume_iou"] < 0.9


def test_evaluate_with_the_prediction_in_the_rendering_frame_applies_the_yaw_once(gso30, tmp_path):
    """The other way in: ``svrbench evaluate PRED GT --pred-frame z-up --item-id NAME`` with the mesh in
    SyncDreamer's frame (the protocol's expected frame), and the same mesh handed over in the dataset frame
    (``pred_in="dataset"``) score alike."""
    from svrbench.bench.core.meshio import load_mesh
    from svrbench.bench.eval.geometry import evaluate_meshes

    root, outs, raw = gso30
    p = load_protocol("syncdreamer_gso30")
    gt = load_mesh(str(root / "sorter" / "meshes" / "model.obj"), "z-up")
    pred = load_mesh(str(next(outs.glob("sorter/**/mesh.ply"))), "z-up")
    a = evaluate_meshes(pred, gt, p, item_id="sorter")
    assert a.metrics["chamfer_l1"] <= 1e-6 and a.metrics["volume_iou"] == 1.0
    # the same mesh turned back by the yaw = in the dataset frame, normalised units
    from svrbench.bench.core.meshio import LoadedMesh

    yaw = math.radians(112.5)
    ry = np.array([[math.cos(yaw), 0, math.sin(yaw)], [0, 1, 0], [-math.sin(yaw), 0, math.cos(yaw)]])
    ds = LoadedMesh(pred.vertices @ ry.T, pred.faces, "<t>", "y-up")
    b = evaluate_meshes(ds, gt, p, item_id="sorter", pred_in="dataset")
    assert b.metrics["chamfer_l1"] <= 1e-6 and b.metrics["volume_iou"] == 1.0
    assert evaluate_meshes(ds, gt, p, item_id="sorter").metrics["chamfer_l1"] > 0.02  # yawed twice
