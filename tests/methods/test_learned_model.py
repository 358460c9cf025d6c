"""The learned occupancy model: data, training, export, the shipped file, and its method."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from svrbench.methods.learned import data as D

WEIGHTS = Path(__file__).resolve().parents[2] / "methods" / "learned" / "weights"
SHIPPED = "occnet-procedural-ours"


def _record():
    path = WEIGHTS / f"{SHIPPED}.json"
    if not path.exists():
        pytest.fail(f"shipped training record {path} is missing (run `make train-base`)")
    return json.loads(path.read_text())


# --- data ----------------------------------------------------------------------------------------
def test_training_data_is_deterministic_for_a_seed():
    cfg = D.DataConfig(n_shapes=3, input_size=16, grid=8)
    a, _ = D.generate(cfg)
    b, _ = D.generate(cfg)
    assert D.data_hash(a) == D.data_hash(b)
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    c, _ = D.generate(D.DataConfig(n_shapes=3, input_size=16, grid=8, seed=1))
    assert D.data_hash(c) != D.data_hash(a)
    # targets are non-trivial and the elevation stays in the configured range
    assert 0 < a["occ"].mean() < 8 * 0.5
    assert ((a["elevation"] >= -10) & (a["elevation"] <= 45)).all()
    assert a["rgba"].shape == (3, 128, 128, 4) and a["x"].shape == (3, 16, 16, 4)


def test_training_shapes_are_disjoint_from_the_benchmark():
    bench = D.benchmark_signatures(0)
    assert len(bench) == 29 and len({b["geometry_sha256"] for b in bench}) == 29
    # a benchmark object matches itself (the comparison can fire) ...
    assert D.same_shape(bench[0], dict(bench[0]))
    # ... and no training shape of the shipped split (its first 300 draws, or all when cached) is one
    cfg = D.DataConfig(**{**_record()["config"]["data"], "elevation_deg": tuple(_record()["config"]["data"]["elevation_deg"])})
    meta_path = D.data_dir(cfg) / "meta.json"
    if meta_path.exists():
        shapes = json.loads(meta_path.read_text())["shapes"]
    else:
        shapes = [D.build_shape(cfg.seed, i, cfg.category_fraction)[2] for i in range(300)]
    cats = [s for s in shapes if s["kind"] == "category"]
    assert len(cats) > 0.4 * len(shapes)  # the categories are there, with their own dimensions
    clashes = [(s, b) for s in cats for b in bench if D.same_shape(s, b)]
    assert not clashes
    hashes = {s["geometry_sha256"] for s in shapes}
    assert len(hashes) == len(shapes) and not hashes & {b["geometry_sha256"] for b in bench}
    # seed streams: the training stream is not the benchmark's stable_seed stream
    from svrbench.bench.render.reference import stable_seed

    assert stable_seed("chair/0", 0).random() != D.shape_rng(0, 0).random()


# --- training ------------------------------------------------------------------------------------
def test_a_few_training_steps_reduce_the_loss():
    torch = pytest.importorskip("torch", reason="torch is not installed (pip install '.[torch]')")
    from svrbench.methods.learned.model import OccNet2D3D
    from svrbench.methods.learned.train import _batch, loss_fn

    cfg = D.DataConfig(n_shapes=6, input_size=16, grid=8)
    arrays, _ = D.generate(cfg)
    torch.manual_seed(0)
    model = OccNet2D3D(16, 8, width=8, latent=32, dec_channels=16)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    x, y, e = _batch(arrays, np.arange(6), 8)
    losses = []
    for _ in range(30):
        logits, elev = model(x)
        loss, _ = loss_fn(logits, elev, y, e, 0.1)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.7 * losses[0]


def test_training_is_deterministic_for_a_seed(tmp_path):
    pytest.importorskip("torch", reason="torch is not installed (pip install '.[torch]')")
    pytest.importorskip("onnx", reason="onnx is not installed")
    from svrbench.methods.learned.train import TrainConfig, train

    cfg = TrainConfig(id="tiny", data=D.DataConfig(n_shapes=10, input_size=16, grid=8), held_out=3, epochs=2,
                      batch=4, width=8, latent=32, dec_channels=16)
    recs = [train(cfg, tmp_path / k, cache_dir=tmp_path / "cache", log=lambda s: None) for k in "ab"]
    assert recs[0]["onnx"]["sha256"] == recs[1]["onnx"]["sha256"]
    assert [r["loss"] for r in recs[0]["loss_curve"]] == [r["loss"] for r in recs[1]["loss_curve"]]
    assert (tmp_path / "a" / "tiny.toml").read_text().count(recs[0]["onnx"]["sha256"]) == 1


# --- the shipped model ---------------------------------------------------------------------------
def test_torch_and_onnxruntime_agree_on_the_shipped_model():
    torch = pytest.importorskip("torch", reason="torch is not installed (pip install '.[torch]')")
    pytest.importorskip("onnx", reason="onnx is not installed")
    import onnxruntime as ort

    from svrbench.methods.learned.model import OccNet2D3D, load_onnx_weights

    rec = _record()
    c = rec["config"]
    model = OccNet2D3D(c["data"]["input_size"], c["data"]["grid"], c["width"], c["latent"], c["dec_channels"])
    load_onnx_weights(model, WEIGHTS / rec["onnx"]["file"])
    x = torch.from_numpy(np.random.default_rng(0).uniform(-1, 1, (2, 4, c["data"]["input_size"], c["data"]["input_size"]))
                         .astype(np.float32))
    with torch.no_grad():
        ref = [t.numpy() for t in model(x)]
    got = ort.InferenceSession(str(WEIGHTS / rec["onnx"]["file"]), providers=["CPUExecutionProvider"]).run(
        None, {"image": x.numpy()})
    assert max(float(np.abs(a - b).max()) for a, b in zip(ref, got)) <= 1e-4


def reconstruct_item(method, tmp_path, views=((25.0, 30.0), (15.0, 120.0), (35.0, 250.0)), category="sofa"):
    """A ``category`` object from a third seed stream (neither the training nor the benchmark one), rasterised like
    the training inputs at ``views`` (elevation, azimuth); per view: (reconstruction, silhouette IoU of
    the mesh re-rendered at the input camera vs the input mask, the same with the mesh turned 90° about
    the target's vertical axis, |elevation error|)."""
    import trimesh

    from svrbench.bench.core.camera import fit_camera
    from svrbench.bench.render.raster import RasterScene
    from svrbench.datasets.synthetic._shapes import CATEGORIES
    from svrbench.bench.core.frames import to_canonical
    from svrbench.bench.core.view import View

    solid, _ = CATEGORIES[category][0](np.random.default_rng(12345), 0)
    m = solid.to_mesh()
    v, f = to_canonical(np.asarray(m.vert_properties)[:, :3], np.asarray(m.tri_verts), "z-up")
    v = v - np.array([(v[:, 0].min() + v[:, 0].max()) / 2, v[:, 1].min(), (v[:, 2].min() + v[:, 2].max()) / 2])
    out = []
    for k, (el, az) in enumerate(views):
        cam = fit_camera(v, el, az, 49.1, 128, 128)
        rgba = D.render_input(v, f, np.tile([0.6, 0.4, 0.25], (len(v), 1)), cam, np.random.default_rng(k))
        mask = rgba[..., 3] > 127
        rec = method.reconstruct(View(rgb=rgba[..., :3] / 255.0, mask=mask, camera=cam), tmp_path / str(k))
        mesh = trimesh.load(rec.mesh_path, force="mesh")
        ious = []
        for turn in (0.0, 90.0):
            a = np.radians(turn)
            R = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
            t = np.asarray(cam.target)
            pred = RasterScene.from_arrays((mesh.vertices - t) @ R.T + t, mesh.faces).render(cam, ("mask",)).mask
            ious.append((pred & mask).sum() / (pred | mask).sum())
        out.append((rec, mesh, ious[0], ious[1], abs(rec.meta["elevation_pred_deg"] - el)))
    return out


def test_shipped_method_reconstructs_an_in_distribution_view(tmp_path):
    """Non-empty mesh, in the canonical frame at the input camera (its silhouette re-rendered there
    overlaps the input mask: a wrong azimuth rotation or scale would not), elevation close."""
    from svrbench.methods.registry import get_method

    method = get_method(SHIPPED)
    assert method.info().id == SHIPPED and method.info().output_frame == "y-up"
    rows = reconstruct_item(method, tmp_path)
    for rec, mesh, iou, iou_turned, el_err in rows:
        assert len(mesh.faces) > 100
        assert rec.meta["training_record_sha256"] and rec.meta["model_sha256"] == _record()["onnx"]["sha256"]
        assert iou > 0.6 and iou > iou_turned + 0.1, (iou, iou_turned)
    assert np.mean([r[4] for r in rows]) < 10.0
