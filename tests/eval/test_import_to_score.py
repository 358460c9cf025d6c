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


# --- the matrix: every method preset x export format x geometry protocol -------------------------------
def _geometry_protocols():
    """Every preset protocol with geometry metrics, its image / extra parts dropped (rendering is covered by
    the image tests): what a user combines with a method's mesh."""
    from dataclasses import fields, replace

    from svrbench.bench.eval.protocol import Protocol, protocol_names

    out = {}
    extras = {f.name: None for f in fields(Protocol) if f.name in ("image", "visibility", "health", "normal_maps")}
    for n in protocol_names():
        p = load_protocol(n)
        if p.geometry_metrics:
            out[n] = replace(p, **extras)
    return out


def _f05(p) -> float:
    """0.05 of the unit box in the protocol's normalised units (im3d: [-1, 1], Mesh R-CNN: longest edge 10)."""
    from svrbench.bench.eval.normalize import normalization

    box = np.array([[-0.5, -0.5, -0.5], [0.5, 0.5, 0.5], [0.5, -0.2, 0.1]])  # longest side 1, widest in x / y too
    return float(0.05 * normalization(box, "bbox", p.normalize.scale, p.normalize.size).scale)


def _matrix_protocol(p):
    """Aligning protocols with the alignment off and F@0.05 added (issue 23: the native score of a perfect
    output); sample counts capped at 2000 (20k IoU points) so the matrix stays inside the test budget."""
    from dataclasses import replace

    if p.alignment is not None or p.sampling.mode == "surface":
        th = tuple(sorted(set(p.metrics.fscore_thresholds) | {_f05(p)}))
        names = tuple(dict.fromkeys((*p.metrics.names, "fscore")))
        p = replace(p, alignment=None, also_native=False, metrics=replace(
            p.metrics, names=names, fscore_thresholds=th, volume_iou_points=min(p.metrics.volume_iou_points, 20000)),
            sampling=replace(p.sampling, n=min(p.sampling.n, 2000)))
    return p


def test_every_preset_format_and_protocol_scores_a_perfect_output_perfect(tmp_path):
    """For each (method preset, export format): the GT written in the preset's declared frame (turned by the
    item's input azimuth when view-aligned, in its box) and layout, brought in by `svrbench import`, scored by
    the runner under every geometry protocol. Deterministic point sets (vertices, visible-depth) with no
    alignment: CD <= 1e-6 and IoU = 1; surface-sampled ones, alignment off: F@0.05 >= 99 (and IoU >= 0.99
    where asked). Point outputs (3DGS, point clouds) are scored as point sets: surface-sampled protocols only.
    Every native record's frame check passes."""
    import trimesh

    from svrbench.bench.harness.config import load_config
    from svrbench.bench.harness.executors import InlineExecutor
    from svrbench.bench.harness.runner import Runner
    from svrbench.datasets.gso import GSODataset
    from svrbench.methods.imported import import_outputs
    from svrbench.methods.preset_spec import POINT_TYPES, load_presets
    from tests.methods.test_presets import _layout_path, to_method_frame

    m = make_asym_mesh()
    lo, hi = m.bounds
    m.apply_translation(-(lo + hi) / 2)
    m.apply_scale(1.0 / (hi - lo).max())  # the dataset frame is the normalised one: every protocol applies
    root = tmp_path / "gso"
    (root / "obj").mkdir(parents=True)
    zup = trimesh.Trimesh(m.vertices @ np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]), m.faces, process=False)
    zup.export(root / "obj" / "model.obj")  # canonical (x, y, z) -> GSO z-up file (x, -z, y)
    az = GSODataset(root).items()[0].camera.azimuth
    assert 10 < az % 90 < 80  # a view turn that no axis swap can fake
    methods, kinds, placements = [], {}, {}
    for preset in load_presets():
        for fmt in sorted(preset.frames):
            fr = preset.frame(fmt)
            label = f"{preset.id}-{fmt}"
            item = tmp_path / "out" / label / "obj"
            target = item / _layout_path(preset, fmt)
            target.parent.mkdir(parents=True, exist_ok=True)
            points = preset.output_type in POINT_TYPES and fmt in ("ply", "npz")
            kinds[label] = "points" if points else "mesh"
            placements[label] = fr.placement
            if points:
                pts, _ = trimesh.sample.sample_surface(m, 20000, seed=2)
                p = to_method_frame(np.asarray(pts), fr, az)
                head = f"ply\nformat ascii 1.0\nelement vertex {len(p)}\nproperty float x\nproperty float y\nproperty float z\n"
                if preset.output_type == "gaussians-ply":
                    head += "property float opacity\n"
                    p = np.concatenate([p, np.full((len(p), 1), 3.0)], 1)
                target.write_text(head + "end_header\n" + "\n".join(" ".join("%.7f" % x for x in r) for r in p) + "\n")
            else:
                f = np.asarray(m.faces)
                if fr.mirror != fr.flip_faces:
                    f = f[:, ::-1]
                trimesh.Trimesh(to_method_frame(m.vertices, fr, az), f, process=False).export(target)
            import_outputs(str(preset.path), tmp_path / "out" / label, tmp_path / "imp" / label, fmt=fmt)
            index = tmp_path / "imp" / label / "imports" / preset.id / "index.json"
            methods.append(f'[[methods]]\nid = "imported"\nlabel = "{label}"\noptions = {{ index = "{index}" }}\n')
    protos = _geometry_protocols()
    cfg = tmp_path / "run.toml"
    cfg.write_text(f'[run]\nout = "{tmp_path / "run"}"\nseed = 0\nworkers = 1\n[dataset]\nname = "gso"\npath = "{root}"\n'
                   + "".join(methods) + "[protocols]\nnames = [" + ", ".join(json.dumps(n) for n in protos) + "]\n")
    runner = Runner(load_config(cfg), executor=InlineExecutor(), progress=False)
    runner.protocols = {n: _matrix_protocol(p) for n, p in protos.items()}
    runner.protocol_hash = {n: p.fingerprint() for n, p in runner.protocols.items()}
    runner.run()
    from svrbench.bench.eval.geometry import placement_conflict

    bad, checked, conflicts = [], 0, 0
    for label, kind in kinds.items():
        for n, p in runner.protocols.items():
            if kind == "points" and p.sampling.mode != "surface":
                continue  # a point set has no surface to render or to take vertices of
            r = json.loads((tmp_path / "run" / "records" / label / n / "obj" / "record.json").read_text())
            if r["status"] != "ok":
                bad.append((label, n, r["status"], r.get("error")))
                continue
            got, checked = r["metrics"], checked + 1
            why = placement_conflict(p, placements[label])
            if why:  # the protocol needs a frame this output is not in (item 9): null with the reason, not a score
                if any(v is not None for v in got.values()) or why not in r["skipped"].values():
                    bad.append((label, n, "expected null with the reason", got, r["skipped"]))
                conflicts += 1
                continue
            if p.sampling.mode in ("vertices", "visible-depth") and p.alignment is None:
                ok = got.get("chamfer_l1", 0.0) <= 1e-6 and got.get("volume_iou", 1.0) == 1.0
            else:
                ok = got["fscore"][repr(_f05(p))] >= 99.0
                if got.get("volume_iou") is not None and kind == "mesh":
                    ok = ok and got["volume_iou"] >= 0.99
            if not ok or not r["notes"]["frame_check"]["plausible"]:
                bad.append((label, n, {k: got.get(k) for k in ("chamfer_l1", "fscore", "volume_iou")},
                            r["notes"]["frame_check"]))
    assert not bad, "\n".join(map(str, bad))
    assert len(kinds) >= 24 and checked >= 22 * len(protos), (len(kinds), checked)  # 24 (preset, format), 17 protocols
    assert 0 < conflicts < checked / 2, conflicts  # onet-like protocols need a metric GT frame no preset gives


# --- the frame check (item 9): in the record and in the tables ----------------------------------------
def test_frame_check_flags_a_prediction_in_another_unit_in_records_and_tables(tmp_path):
    """The oracle at 4x the GT's size under onet (prediction in the GT frame): its record's frame check says
    implausible (every extent ratio 4) and the protocol's table notes count it; the plain oracle passes. A
    metric GT-frame prediction under a gt_only protocol (syncdreamer_gso30) gets the GT's normalisation."""
    from svrbench.bench.eval.geometry import frame_check
    from svrbench.bench.harness.config import load_config
    from svrbench.bench.harness.executors import InlineExecutor
    from svrbench.bench.harness.runner import Runner
    from svrbench.reports.run import load_run
    from svrbench.reports.tables import build_table

    m = _gso_raw()
    (tmp_path / "ds").mkdir()
    m.export(tmp_path / "ds" / "thing.ply")
    cfg = tmp_path / "run.toml"
    cfg.write_text(f'[run]\nout = "{tmp_path / "run"}"\nseed = 0\nworkers = 1\n'
                   f'[dataset]\nname = "folder"\npath = "{tmp_path / "ds"}"\n'
                   '[[methods]]\nid = "oracle"\n[[methods]]\nid = "oracle"\nlabel = "big"\noptions = { scale = 4.0 }\n'
                   '[protocols]\nnames = ["onet", "syncdreamer_gso30"]\n')
    Runner(load_config(cfg), executor=InlineExecutor(), progress=False).run()
    rec = {lab: json.loads((tmp_path / "run" / "records" / lab / "onet" / "thing" / "record.json").read_text())
           for lab in ("oracle", "big")}
    assert rec["oracle"]["notes"]["frame_check"] == {"extent_ratio": [1.0, 1.0, 1.0], "centroid_offset": 0.0,
                                                     "plausible": True}
    fc = rec["big"]["notes"]["frame_check"]
    assert fc["plausible"] is False and fc["extent_ratio"] == pytest.approx([4.0] * 3, rel=1e-3)
    sd = json.loads((tmp_path / "run" / "records" / "oracle" / "syncdreamer_gso30" / "thing" / "record.json").read_text())
    assert sd["metrics"]["chamfer_l1"] <= 1e-6 and sd["metrics"]["volume_iou"] == 1.0 and "pred_conversion" in sd["notes"]
    t = build_table(load_run(tmp_path / "run"), ["onet"])
    notes = " ".join(t.notes)
    assert "onet / big: FRAME CHECK: 1 of 1" in notes and "onet / oracle: FRAME CHECK" not in notes
    # the rule itself on arrays: a unit offset of half the GT's size is implausible, a 10% scale is not
    g = np.random.default_rng(0).random((100, 3))
    assert frame_check(g * 1.1, g)["plausible"] and not frame_check(g + [0.5, 0, 0], g)["plausible"]
