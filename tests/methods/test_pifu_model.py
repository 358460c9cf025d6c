"""The pixel-aligned implicit model (pifu-procedural-ours): projection, data, training, export, the
shipped file and its method."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from svrbench.bench.core.camera import Camera, fit_camera
from svrbench.methods.learned import pifu_data as P

WEIGHTS = Path(__file__).resolve().parents[2] / "methods" / "learned" / "weights"
SHIPPED = "pifu-procedural-ours"


# --- projection ----------------------------------------------------------------------------------
def test_a_hand_placed_point_lands_on_the_pixel_the_camera_says():
    """Camera at elevation 0, azimuth 90 (on +X, looking toward -X), radius 2, 100x100 image, fov 90
    (focal 50 px). The world point target + (0, 0.5, -1): in front of the target by 0 along the view axis
    (depth 0 relative to the target), 0.5 up and 1 to the camera's right (-Z is the right at azimuth 90)
    -> pixel u = 50 + 50 * 1 / 2 = 75, v = 50 - 50 * 0.5 / 2 = 37.5. The full-image mask is a centred
    40 px square, so the crop (fg_ratio 0.8) is the centred 50 px square: crop u = (75 - 50) / 25 = 1,
    v = (37.5 - 50) / 25 = -0.5."""
    cam = Camera(0.0, 90.0, 2.0, 90.0, 100, 100, (1.0, 2.0, 3.0))
    uv_px, z = cam.project(np.array([[1.0, 2.5, 2.0]]))
    assert np.allclose(uv_px, [[75.0, 37.5]]) and np.allclose(z, 2.0)
    mask = np.zeros((100, 100), bool)
    mask[30:70, 30:70] = True
    view = P.view_vector(cam, mask, 0.8)
    assert np.allclose(view, [0.0, 2.0, 0.0, 0.0])
    pm = P.to_model_frame(np.array([[1.0, 2.5, 2.0]]), cam)
    assert np.allclose(pm, [[1.0 * P.CAM_DIST / 2, 0.5 * P.CAM_DIST / 2, 0.0]])  # camera right = model +x
    uv, depth = P.camera_projection(pm, view)
    assert np.allclose(uv, [[1.0, -0.5]]) and np.allclose(depth, 0.0)


def test_numpy_and_torch_projections_agree_with_camera_project():
    torch = pytest.importorskip("torch", reason="torch is not installed (pip install '.[torch]')")
    from svrbench.methods.learned.pifu_model import project

    rng = np.random.default_rng(0)
    v = rng.normal(size=(50, 3)) * [0.3, 0.5, 0.2] + [0.1, 0.4, -0.2]
    for el, az in ((30.0, 40.0), (-8.0, 250.0)):
        cam = fit_camera(v, el, az, 49.1, 128, 96)
        mask = np.zeros((96, 128), bool)
        mask[20:70, 35:90] = True
        view = P.view_vector(cam, mask, 0.85)
        cu, cv, side = P.crop_box(mask, 0.85)
        px, _ = cam.project(v)
        ref = (px - [cu, cv]) / (side / 2)
        pm = P.to_model_frame(v, cam)
        uv, _ = P.camera_projection(pm, view)
        assert np.abs(uv - ref).max() < 1e-6  # the view vector is float32
        tuv, _ = project(torch.tensor(pm[None], dtype=torch.float32), torch.tensor(view[None]))
        assert np.abs(tuv[0].numpy() - ref).max() < 1e-4


# --- data ----------------------------------------------------------------------------------------
def test_samples_share_the_base_views_and_label_points_correctly():
    from svrbench.methods.learned import data as D

    cfg = P.PifuDataConfig(base=D.DataConfig(n_shapes=2, input_size=16), n_points=400)
    s = P.make_sample(cfg, 1)
    assert np.array_equal(s["x"], D.make_sample(cfg.base, 1)["x"])  # same view as the grid model's data
    assert s["points"].shape == (400, 3) and s["inside"].shape == (400,)
    assert 0.05 < s["inside"].mean() < 0.8
    # the labels agree with the closed mesh in the model frame (a second, independent inside test)
    import trimesh

    v, f, _, rng = D.build_shape(0, 1)
    D._albedo(rng, v)
    el, az = float(rng.uniform(-10, 45)), float(rng.uniform(0, 360))
    cam = fit_camera(v, el, az, 49.1, 128, 128)
    mesh = trimesh.Trimesh(P.to_model_frame(v, cam), f, process=False)
    pts = s["points"].astype(np.float64)
    far = np.abs(trimesh.proximity.signed_distance(mesh, pts)) > 2e-3  # float16 rounding aside
    assert (mesh.contains(pts[far]) == s["inside"][far]).mean() > 0.99


# --- the network ---------------------------------------------------------------------------------
def _tiny(torch):
    from svrbench.methods.learned.pifu_model import PixelAlignedOcc

    torch.manual_seed(0)
    return PixelAlignedOcc(16, width=4, feat=8, hidden=16, latent=16)


def test_tiny_network_learns_and_torch_matches_onnx(tmp_path):
    torch = pytest.importorskip("torch", reason="torch is not installed (pip install '.[torch]')")
    pytest.importorskip("onnx", reason="onnx is not installed")
    import onnxruntime as ort

    from svrbench.methods.learned.pifu_model import export_onnx

    model = _tiny(torch)
    rng = np.random.default_rng(0)
    x = torch.from_numpy(rng.uniform(-1, 1, (2, 4, 16, 16)).astype(np.float32))
    view = torch.tensor([[20.0, 2.4, 0.05, -0.1], [-5.0, 2.0, 0.0, 0.2]])
    pts = torch.from_numpy(rng.uniform(-0.6, 0.6, (2, 300, 3)).astype(np.float32))
    y = (pts.norm(dim=-1) < 0.35).float()  # a ball
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    losses = []
    for _ in range(60):
        loss = torch.nn.functional.binary_cross_entropy_with_logits(model(x, view, pts), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.6 * losses[0]
    model.eval()
    export_onnx(model, tmp_path / "m.onnx", 16)
    with torch.no_grad():
        ref = model(x, view, pts).numpy()
    sess = ort.InferenceSession(str(tmp_path / "m.onnx"), providers=["CPUExecutionProvider"])
    got = sess.run(None, {"image": x.numpy(), "view": view.numpy(), "points": pts.numpy()})[0]
    assert got.shape == (2, 300) and np.abs(ref - got).max() <= 1e-4
    # a different number of points (dynamic axis)
    got5 = sess.run(None, {"image": x.numpy()[:1], "view": view.numpy()[:1], "points": pts.numpy()[:1, :5]})[0]
    assert np.abs(got5 - ref[:1, :5]).max() <= 1e-4


def test_training_end_to_end_writes_a_loadable_spec(tmp_path):
    pytest.importorskip("torch", reason="torch is not installed (pip install '.[torch]')")
    pytest.importorskip("onnx", reason="onnx is not installed")
    from svrbench.methods.learned import data as D
    from svrbench.methods.learned.onnx_method import OnnxMethod
    from svrbench.methods.learned.pifu_train import PifuTrainConfig, train

    cfg = PifuTrainConfig(id="tiny-pifu", data=P.PifuDataConfig(base=D.DataConfig(n_shapes=6, input_size=16),
                                                                n_points=256),
                          held_out=2, epochs=2, batch=2, points=64, width=4, feat=8, hidden=16, grid=8)
    rec = train(cfg, tmp_path / "w", cache_dir=tmp_path / "cache", log=lambda s: None)
    assert rec["onnx_vs_torch_max_abs_diff"] <= 1e-4 and len(rec["loss_curve"]) == 2
    m = OnnxMethod(tmp_path / "w" / "tiny-pifu.toml")
    assert m.spec.kind == "query_logits" and m.spec.grid == 8 and m.spec.radius_over_side == P.CAM_DIST
    rgb = np.ones((32, 32, 3), np.float32)
    mask = np.zeros((32, 32), bool)
    mask[8:24, 10:22] = True
    out, el = m.predict(rgb, mask, Camera(15.0, 0.0, 2.0, 49.1, 32, 32))
    assert out.shape == (8, 8, 8) and el is None and np.isfinite(out).all()


# --- the shipped model ---------------------------------------------------------------------------
def _record():
    path = WEIGHTS / f"{SHIPPED}.json"
    if not path.exists():
        pytest.skip(f"{path} is not shipped (run `make train-pifu`)")
    return json.loads(path.read_text())


def test_torch_and_onnxruntime_agree_on_the_shipped_model():
    torch = pytest.importorskip("torch", reason="torch is not installed (pip install '.[torch]')")
    pytest.importorskip("onnx", reason="onnx is not installed")
    import onnxruntime as ort

    from svrbench.methods.learned.model import load_onnx_weights
    from svrbench.methods.learned.pifu_model import PixelAlignedOcc

    rec = _record()
    c = rec["config"]
    model = load_onnx_weights(PixelAlignedOcc(c["data"]["base"]["input_size"], c["width"], c["feat"], c["hidden"]),
                              WEIGHTS / rec["onnx"]["file"])
    rng = np.random.default_rng(1)
    s = c["data"]["base"]["input_size"]
    x = rng.uniform(-1, 1, (2, 4, s, s)).astype(np.float32)
    view = np.array([[25.0, 2.6, 0.02, -0.05], [0.0, 2.3, -0.1, 0.1]], np.float32)
    pts = rng.uniform(-0.6, 0.6, (2, 500, 3)).astype(np.float32)
    with torch.no_grad():
        ref = model(torch.from_numpy(x), torch.from_numpy(view), torch.from_numpy(pts)).numpy()
    got = ort.InferenceSession(str(WEIGHTS / rec["onnx"]["file"]), providers=["CPUExecutionProvider"]).run(
        None, {"image": x, "view": view, "points": pts})[0]
    assert np.abs(ref - got).max() <= 1e-4 and ref.std() > 0.1  # not a constant field


def test_recolour_changes_only_the_masked_rgb_and_is_seeded():
    torch = pytest.importorskip("torch", reason="torch is not installed (pip install '.[torch]')")
    from svrbench.methods.learned.pifu_train import recolour

    x = torch.full((3, 4, 8, 8), -1.0)
    x[:, :3] = 0.2
    x[:, 3, 2:6, 2:6] = 1.0  # mask channel (normalised): a 4x4 square
    a = recolour(x.clone(), torch.Generator().manual_seed(0), 1.0)
    b = recolour(x.clone(), torch.Generator().manual_seed(0), 1.0)
    assert torch.equal(a, b) and torch.equal(a[:, 3], x[:, 3])
    outside = (x[:, 3:4] < 0).expand(-1, 3, -1, -1)
    assert torch.equal(a[:, :3][outside], x[:, :3][outside])
    assert (a[:, :3][~outside] != 0.2).float().mean() > 0.9
    assert torch.equal(recolour(x.clone(), torch.Generator().manual_seed(0), 0.0), x)


def test_shipped_method_reconstructs_an_in_distribution_view(tmp_path):
    """A sofa from a third seed stream (neither training nor benchmark), rasterised like the training
    inputs: a closed mesh in the canonical frame at the input camera -- its silhouette re-rendered there
    overlaps the input mask, and the same mesh turned 90 deg about the target's vertical does not."""
    import trimesh

    from svrbench.bench.core.frames import to_canonical
    from svrbench.bench.core.view import View
    from svrbench.bench.render.raster import RasterScene
    from svrbench.datasets.synthetic._shapes import CATEGORIES
    from svrbench.methods.learned import data as D
    from svrbench.methods.registry import get_method

    rec_json = _record()
    method = get_method(SHIPPED)
    assert method.info().id == SHIPPED and method.info().output_frame == "y-up"
    solid, _ = CATEGORIES["sofa"][0](np.random.default_rng(12345), 0)
    m = solid.to_mesh()
    v, f = to_canonical(np.asarray(m.vert_properties)[:, :3], np.asarray(m.tri_verts), "z-up")
    v = v - np.array([(v[:, 0].min() + v[:, 0].max()) / 2, v[:, 1].min(), (v[:, 2].min() + v[:, 2].max()) / 2])
    for k, (el, az) in enumerate(((25.0, 30.0), (10.0, 200.0))):
        cam = fit_camera(v, el, az, 49.1, 128, 128)
        rgba = D.render_input(v, f, np.tile([0.6, 0.4, 0.25], (len(v), 1)), cam, np.random.default_rng(k))
        mask = rgba[..., 3] > 127
        rec = method.reconstruct(View(rgb=rgba[..., :3] / 255.0, mask=mask, camera=cam), tmp_path / str(k))
        assert rec.frame == "y-up" and rec.meta["model_sha256"] == rec_json["onnx"]["sha256"]
        mesh = trimesh.load(rec.mesh_path, force="mesh")
        assert len(mesh.faces) > 100 and mesh.is_watertight
        ious = []
        for turn in (0.0, 90.0):
            a = math.radians(turn)
            R = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
            t = np.asarray(cam.target)
            pred = RasterScene.from_arrays((mesh.vertices - t) @ R.T + t, mesh.faces).render(cam, ("mask",)).mask
            ious.append((pred & mask).sum() / (pred | mask).sum())
        assert ious[0] > 0.75 and ious[0] > ious[1] + 0.1, ious


def test_absent_weights_raise_a_clear_error(tmp_path):
    from svrbench.bench.core.errors import WeightsUnavailable
    from svrbench.methods.learned.onnx_method import PixelAlignedProcedural

    with pytest.raises(WeightsUnavailable, match="make train-pifu"):
        PixelAlignedProcedural(spec=str(tmp_path / "missing.toml"))
    spec = tmp_path / "s.toml"
    spec.write_text((WEIGHTS / "occnet-procedural-ours.toml").read_text().replace(
        'model = "occnet-procedural-ours.onnx"', 'model = "absent.onnx"'))
    with pytest.raises(WeightsUnavailable, match="absent.onnx"):
        PixelAlignedProcedural(spec=str(spec))


def test_query_spec_needs_its_inputs():
    from svrbench.bench.core.errors import InputError
    from svrbench.methods.learned.onnx_spec import parse_spec

    d = {"model": "m.onnx", "input": {"size": 64}, "output": {"kind": "query_logits"}}
    with pytest.raises(InputError, match="input.view"):
        parse_spec(d)
    d["input"].update(view="view", points="points")
    s = parse_spec(d)
    assert s.grid == 64 and s.threshold == 0.0 and s.view_input == "view"
