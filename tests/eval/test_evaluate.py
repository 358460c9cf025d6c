"""`svrbench evaluate`: the command-line contract and the stiff and extreme cases."""

import json
import subprocess
import sys

import numpy as np
import pytest
import trimesh

from svrbench.bench.cli import main
from svrbench.bench.eval.geometry import evaluate_files, evaluate_meshes
from svrbench.bench.eval.protocol import load_protocol
from svrbench.datasets import mesh_from_arrays
from conftest import make_bumped_box

KEYS = {"accuracy", "completeness", "chamfer_l1", "chamfer_l2", "fscore", "normal_consistency", "hausdorff",
        "volume_iou"}


def save(mesh, path):
    mesh.export(path)
    return str(path)


def cli_json(*args, capsys):
    code = main(["evaluate", *map(str, args), "--json"])
    out = capsys.readouterr()
    return code, (json.loads(out.out) if code == 0 else None), out.err


def test_contract_keys_and_identity(tmp_path, capsys):
    gt = save(make_bumped_box(), tmp_path / "gt.ply")
    code, res, _ = cli_json(gt, gt, "--protocol", "onet", "--samples", "20000", capsys=capsys)
    assert code == 0 and res["status"] == "ok" and res["protocol"] == "onet"
    assert set(res["metrics"]) >= KEYS
    assert set(res["timings"]) >= {"load_s", "sample_s", "align_s", "metrics_s"}
    assert res["alignment"] is None and "alignment" in res["skipped"]
    m = res["metrics"]
    assert m["chamfer_l1"] < 0.01 and m["fscore"]["0.01"] > 90 and m["normal_consistency"] > 0.95
    assert m["volume_iou"] == 1.0  # ONet's occupancy IoU in the padded box: identical meshes agree at every point


def test_metrics_flag_computes_only_those(tmp_path, capsys):
    gt = save(make_bumped_box(), tmp_path / "gt.obj")
    code, res, _ = cli_json(gt, gt, "--metrics", "chamfer,fscore", "--fscore-thresholds", "0.02,0.05",
                            "--samples", "5000", capsys=capsys)
    m = res["metrics"]
    assert set(m["fscore"]) == {"0.02", "0.05"}
    assert m["normal_consistency"] is None and m["hausdorff"] is None and "hausdorff" in res["skipped"]
    assert m["chamfer_l1"] is not None and m["accuracy"] is not None


def test_readable_table_without_json(tmp_path, capsys):
    gt = save(make_bumped_box(), tmp_path / "gt.ply")
    assert main(["evaluate", gt, gt, "--samples", "2000"]) == 0
    out = capsys.readouterr().out
    assert "chamfer_l1" in out and "fscore@0.01" in out


@pytest.mark.parametrize("content,problem", [
    (b"", "file is empty"),
    (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
     b"element face 1\nproperty list uchar int vertex_indices\nend_header\nnan 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", "NaN"),
    (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
     b"element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 1 1\n2 2 2\n3 0 1 2\n", "degenerate"),
    (b"this is not a mesh at all", ""),
])
def test_bad_input_exits_2_with_one_line(tmp_path, content, problem):
    gt = save(make_bumped_box(), tmp_path / "gt.ply")
    bad = tmp_path / "bad.ply"
    bad.write_bytes(content)
    r = subprocess.run([sys.executable, "-m", "svrbench.bench", "evaluate", str(bad), gt, "--json"],
                       capture_output=True, text=True)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "bad.ply" in lines[0] and problem in lines[0] and "Traceback" not in r.stderr
    assert r.stdout == ""


def test_missing_file_and_unknown_protocol(tmp_path, capsys):
    gt = save(make_bumped_box(), tmp_path / "gt.ply")
    assert main(["evaluate", str(tmp_path / "nope.obj"), gt]) == 2
    assert "nope.obj: file not found" in capsys.readouterr().err
    assert main(["evaluate", gt, gt, "--protocol", "onte"]) == 2
    assert "did you mean 'onet'" in capsys.readouterr().err


# (offset 1e6 with scale 1e-6 is left out: float64 itself cannot hold a 1e-6-sized object at 1e6,
# spacing 1.2e-10, so the input already differs by ~1e-4 relative before svrbench sees it.)
@pytest.mark.parametrize("offset,scale", [(1e6, 1.0), (0.0, 1e-6), (0.0, 1e6), (-1e6, 1e6)])
def test_far_offsets_and_extreme_scales_do_not_change_metrics(offset, scale):
    base = make_bumped_box()
    pred = base.copy()
    pred.apply_translation((0.01, 0.02, 0.0))
    proto = load_protocol("onet").with_overrides(samples=20000)
    ref = evaluate_meshes(mesh_from_arrays(pred.vertices, pred.faces), mesh_from_arrays(base.vertices, base.faces), proto)
    tv = lambda m: m.vertices * scale + offset  # noqa: E731
    got = evaluate_meshes(mesh_from_arrays(tv(pred), pred.faces), mesh_from_arrays(tv(base), base.faces), proto)
    for k in ("accuracy", "completeness", "chamfer_l1", "chamfer_l2", "normal_consistency"):
        assert got.metrics[k] == pytest.approx(ref.metrics[k], rel=1e-6), k
    assert got.metrics["fscore"] == pytest.approx(ref.metrics["fscore"], rel=1e-6)


def test_single_triangle_and_open_mesh(tmp_path):
    tri = mesh_from_arrays([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    from dataclasses import replace

    conv = load_protocol("convonet").with_overrides(samples=2000)
    res = evaluate_meshes(tri, tri, replace(conv, metrics=replace(conv.metrics, volume_iou_method="manifold")))
    assert res.metrics["chamfer_l1"] < 0.01
    assert res.metrics["volume_iou"] is None and "watertight" in res.skipped["volume_iou"]
    occ = evaluate_meshes(tri, tri, conv)  # ConvONet's occupancy IoU: an open sheet encloses (almost) nothing
    assert occ.metrics["volume_iou"] in (None, 0.0)


def test_concentric_spheres_end_to_end(tmp_path):
    outer, inner = trimesh.creation.icosphere(5, 1.0), trimesh.creation.icosphere(5, 0.8)
    p = load_protocol("onet").with_overrides(samples=50000)
    res = evaluate_files(save(inner, tmp_path / "i.ply"), save(outer, tmp_path / "o.ply"), p)
    # GT longest side 2 -> normalised by 1/2: gap 0.2 becomes 0.1
    assert res.metrics["chamfer_l1"] == pytest.approx(0.1, rel=0.02)


def test_mirrored_prediction_with_declared_frame(tmp_path, capsys):
    m = make_bumped_box()
    mirrored = m.copy()
    mirrored.vertices[:, 0] *= -1
    mirrored.invert()
    gt, pr = save(m, tmp_path / "gt.ply"), save(mirrored, tmp_path / "mirror.ply")
    _, raw, _ = cli_json(pr, gt, "--samples", "20000", "--fscore-thresholds", "0.02", capsys=capsys)
    _, fixed, _ = cli_json(pr, gt, "--samples", "20000", "--fscore-thresholds", "0.02", "--pred-frame",
                           "mirror-x", capsys=capsys)
    assert raw["metrics"]["fscore"]["0.02"] < 80
    assert fixed["metrics"]["fscore"]["0.02"] > 95


@pytest.mark.parametrize("yaw,scale", [(37.0, 0.3), (180.0, 3.0), (271.0, 1.7)])
def test_one2345_alignment_recovers_yaw_and_scale(yaw, scale, tmp_path, capsys):
    m = make_bumped_box()
    pred = m.copy()
    rot = trimesh.transformations.rotation_matrix(np.radians(yaw), [0, 1, 0])
    pred.apply_transform(rot)
    pred.apply_scale(scale)
    pred.apply_translation((0.3, -0.2, 0.5))
    gt, pr = save(m, tmp_path / "gt.ply"), save(pred, tmp_path / "pred.ply")
    code, res, err = cli_json(pr, gt, "--protocol", "one2345_approx", capsys=capsys)
    assert code == 0, err
    assert res["metrics"]["fscore"]["0.05"] >= 99
    assert res["alignment"] is not None and 0 <= res["alignment"]["inlier_ratio"] <= 1
    assert res["timings"]["align_s"] > 0


def test_evaluate_with_an_image_protocol_renders_and_scores(tmp_path, capsys):
    """`evaluate` under an image protocol renders like `run`: the GT itself scores a perfect mask IoU and
    a capped PSNR on the reference view at --camera, and a shifted prediction scores worse; the image
    metrics are present (or null with a reason), never silently absent."""
    import json

    import trimesh

    from svrbench.bench.core.camera import Camera

    gt = save(trimesh.creation.box((0.6, 0.4, 0.3)), tmp_path / "gt.ply")
    moved = trimesh.creation.box((0.6, 0.4, 0.3))
    moved.apply_translation((0.15, 0.0, 0.0))
    moved = save(moved, tmp_path / "moved.ply")
    proto = tmp_path / "img.toml"
    proto.write_text('name = "img"\nversion = 1\npaper = "test"\n[metrics]\nnames = ["chamfer_l1"]\n'
                     '[image]\nrigs = ["reference"]\nsize = 48\nspp = 4\nmetrics = ["psnr", "mask_iou", "lpips"]\n')
    cam = tmp_path / "cam.json"
    cam.write_text(json.dumps(Camera(20.0, 30.0, 2.0, width=48, height=48).to_dict()))
    out = {}
    for name, pred in (("gt", gt), ("moved", moved)):
        assert main(["evaluate", pred, gt, "--protocol", str(proto), "--camera", str(cam), "--json"]) == 0
        out[name] = json.loads(capsys.readouterr().out)
    perfect, shifted = out["gt"]["metrics"], out["moved"]["metrics"]
    assert perfect["mask_iou"]["reference"] > 0.97 and shifted["mask_iou"]["reference"] < perfect["mask_iou"]["reference"] - 0.05
    assert perfect["psnr"]["reference"] > shifted["psnr"]["reference"] + 5
    assert "lpips" in perfect and (perfect["lpips"] is not None or "lpips" in out["gt"]["skipped"])
    assert perfect["chamfer_l1"] < 1e-2 and perfect["fscore"] is None  # geometry keys all present
    # without --camera: the default reference camera, same metrics present
    assert main(["evaluate", gt, gt, "--protocol", str(proto), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["metrics"]["mask_iou"]["reference"] > 0.97


def test_trace_steps_are_scored_on_the_protocols_geometry_metrics(tmp_path):
    """An anytime trace (meshes written along the way) is scored step by step: a shrinking error, the
    protocol's metrics only, and an unreadable step keeps an error instead of stopping the record."""
    import trimesh

    from svrbench.bench.core.meshio import load_mesh
    from svrbench.bench.eval.cell import evaluate_trace
    from svrbench.bench.eval.protocol import load_protocol

    gt = save(trimesh.creation.icosphere(3, 0.5), tmp_path / "gt.ply")
    steps = []
    for i, r in enumerate((0.8, 0.6, 0.5)):
        p = save(trimesh.creation.icosphere(3, r), tmp_path / f"s{i}.ply")
        steps.append({"mesh_path": p, "elapsed_s": float(i + 1), "label": f"it{i}"})
    steps.append({"mesh_path": str(tmp_path / "missing.ply"), "elapsed_s": 9.0, "label": "lost"})
    proto = load_protocol("onet").with_overrides(samples=5000)
    out = evaluate_trace(steps, "y-up", load_mesh(gt), proto)
    cd = [s["metrics"]["chamfer_l1"] for s in out[:3]]
    assert cd[0] > cd[1] > cd[2] and cd[2] < 0.02  # the last is the GT itself, up to sampling
    # the protocol's metrics but volume IoU (inside tests of every snapshot: left out, stated in TRACE_LEFT_OUT)
    assert "volume_iou" in proto.geometry_metrics
    assert set(out[0]["metrics"]) == set(proto.geometry_metrics) - {"volume_iou"} and out[0]["label"] == "it0"
    assert "metrics" not in out[3] and "missing.ply" in out[3]["error"]


def test_item_id_selects_the_per_object_gt_rotation(tmp_path, capsys):
    """syncdreamer_gso30 rotates the GT by its per-object angle (none for an object not in its table) and
    takes the prediction as given: the GT scored against itself is exact only when no rotation applies."""
    m = make_bumped_box()
    m.apply_translation(-m.bounds.mean(axis=0))
    m.apply_scale(1.0 / m.extents.max())  # already in the protocol's GT normalisation (bbox centred, longest 1)
    gt = save(m, tmp_path / "gt.obj")
    args = (gt, gt, "--protocol", "syncdreamer_gso30", "--metrics", "chamfer_l1")
    _, plain, _ = cli_json(*args, "--item-id", "not_in_the_table", capsys=capsys)
    _, rotated, _ = cli_json(*args, "--item-id", "alarm", capsys=capsys)  # 270 deg in its table
    assert plain["metrics"]["chamfer_l1"] < 0.01 < rotated["metrics"]["chamfer_l1"]
