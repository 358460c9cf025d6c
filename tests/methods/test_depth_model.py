"""The two-depth silhouette model (depthhull-procedural-ours): rays and labels, the carve, the network and
its export, training end to end, the shipped file and its method."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from svrbench.bench.core.camera import Camera, fit_camera
from svrbench.methods.learned import depth_data as DD
from svrbench.methods.learned import pifu_data as P

WEIGHTS = Path(__file__).resolve().parents[2] / "methods" / "learned" / "weights"
SHIPPED = "depthhull-procedural-ours"


def _sphere(radius=0.3, centre=(0.0, 0.3, 0.0)):
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=4, radius=radius)
    return np.asarray(m.vertices) + np.asarray(centre), np.asarray(m.faces)


def _view_of(v, f, el, az, size=128):
    from svrbench.bench.render.raster import RasterScene

    cam = fit_camera(v, el, az, 49.1, size, size)
    mask = RasterScene.from_arrays(v, f).render(cam, ("mask",)).mask
    return cam, mask


# --- rays and labels -----------------------------------------------------------------------------
def test_a_sphere_gets_its_analytic_near_and_far_depths():
    """A sphere of radius r at the origin of the model frame: every crop ray's near / far depth is the
    analytic intersection's (|o + t d| = r, depth t - D), within the mesh's facetting, and the rays that
    hit are exactly those the quadratic says meet the sphere."""
    import trimesh

    r, s = 0.4, 32
    m = trimesh.creation.icosphere(subdivisions=5, radius=r)
    view = np.array([20.0, 2.0, 0.05, -0.1], np.float32)
    depth, hit = DD.near_far(np.asarray(m.vertices), np.asarray(m.faces), view, s)
    o, d = DD.crop_rays(view, s)
    a, b, c = (d * d).sum(1), 2 * (d @ o), o @ o - r * r
    disc = b * b - 4 * a * c
    meets = disc > 0
    root = np.sqrt(np.where(meets, disc, 0.0))
    t_near, t_far = (-b - root) / (2 * a), (-b + root) / (2 * a)
    h = hit.ravel()
    assert meets.sum() > 100 and np.array_equal(h, meets)
    inner = h & (t_far - t_near > 0.45 * r * np.sqrt(a))  # not grazing: the facets' error is smallest there
    for k, t_k in ((0, t_near), (1, t_far)):
        err = np.abs(depth[k].ravel() - (t_k - P.CAM_DIST))
        assert err[inner].max() < 1e-3 and err[h].max() < 5e-3
    # the crop ray of pixel (i, j) projects to that pixel's centre (pifu_data's camera)
    t = (np.arange(s) + 0.5) / s * 2 - 1
    uv, dz = P.camera_projection(o + 0.7 * d, view)
    assert np.allclose(uv[:, 0], np.tile(t, s)) and np.allclose(uv[:, 1], np.repeat(t, s))
    assert np.allclose(dz, 0.7 - P.CAM_DIST)


def test_samples_share_the_base_views():
    from svrbench.methods.learned import data as D

    cfg = DD.DepthDataConfig(base=D.DataConfig(n_shapes=2, input_size=16))
    s = DD.make_sample(cfg, 1)
    assert np.array_equal(s["x"], D.make_sample(cfg.base, 1)["x"])  # the same view as the other models' data
    assert s["depth"].shape == (2, 16, 16) and s["hit"].shape == (16, 16)
    mask = s["x"][..., 3] > 127
    assert (s["hit"] & mask).sum() >= 0.9 * mask.sum()  # the crop's mask is where the rays hit
    assert np.all(s["depth"][1][s["hit"]] >= s["depth"][0][s["hit"]])


# --- the carve -----------------------------------------------------------------------------------
def test_carving_the_true_depths_gives_back_a_convex_shape():
    """The near / far depths of a sphere (its true ones, from ``near_far``) carve the sphere again: the
    volume within 4 % and every surface vertex within a voxel and a half of the sphere."""
    from svrbench.methods._output import occupancy_mesh
    from svrbench.methods.learned.depth_carve import carve
    from svrbench.methods.learned.preprocess import crop_to_input

    v, f = _sphere()
    cam, mask = _view_of(v, f, 25.0, 40.0)
    view = P.view_vector(cam, mask, 0.85)
    vm = P.to_model_frame(v, cam)
    depth, _ = DD.near_far(vm, f, view, 64)
    _, crop_mask = crop_to_input(np.ones(mask.shape + (3,)), mask, 64, 0.85)
    grid, bounds = 96, 0.7
    occ = carve(depth, crop_mask, view, mask, 0.85, grid, bounds)
    step = 2 * bounds / grid
    r = np.linalg.norm(vm - vm.mean(0), axis=1).mean()
    assert abs(occ.sum() * step ** 3 / (4 / 3 * np.pi * r ** 3) - 1) < 0.04
    mv, _ = occupancy_mesh(occ, -bounds + step / 2, step, 0.7, "test")
    assert np.abs(np.linalg.norm(mv - vm.mean(0), axis=1) - r).max() < 1.5 * step


def test_pixels_outside_the_crop_mask_take_their_nearest_mask_pixels_depths():
    from svrbench.methods.learned.depth_carve import bilinear, fill_outside

    d = np.zeros((2, 4, 4))
    d[:, 1:3, 1:3] = [[[1, 2], [3, 4]], [[5, 6], [7, 8]]]
    m = np.zeros((4, 4), bool)
    m[1:3, 1:3] = True
    g = fill_outside(d, m)
    assert g[0, 0, 0] == 1 and g[0, 3, 3] == 4 and g[1, 0, 3] == 6 and np.array_equal(g[:, 1:3, 1:3], d[:, 1:3, 1:3])
    # bilinear at pixel centres is the value there; half-way between two centres, their mean
    c = (np.arange(4) + 0.5) / 4 * 2 - 1
    assert np.allclose(bilinear(g, np.array([[c[1], c[2]]])), [[3], [7]])
    assert np.allclose(bilinear(g, np.array([[(c[1] + c[2]) / 2, c[1]]])), [[1.5], [5.5]])


# --- the network ---------------------------------------------------------------------------------
def test_tiny_network_learns_keeps_far_behind_near_and_torch_matches_onnx(tmp_path):
    torch = pytest.importorskip("torch", reason="torch is not installed (pip install '.[torch]')")
    pytest.importorskip("onnx", reason="onnx is not installed")
    import onnxruntime as ort

    from svrbench.methods.learned.depth_model import TwoDepthNet, export_onnx
    from svrbench.methods.learned.depth_train import masked_l1

    torch.manual_seed(0)
    model = TwoDepthNet(16, width=4, latent=16)
    rng = np.random.default_rng(0)
    x = torch.from_numpy(rng.uniform(-1, 1, (2, 4, 16, 16)).astype(np.float32))
    target = torch.stack([torch.full((16, 16), -0.2), torch.full((16, 16), 0.1)])[None].repeat(2, 1, 1, 1)
    hit = torch.ones(2, 1, 16, 16)
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    losses = []
    for _ in range(60):
        loss = masked_l1(model(x), target, hit)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.3 * losses[0]
    model.eval()
    with torch.no_grad():
        ref = model(x).numpy()
    assert np.all(ref[:, 1] >= ref[:, 0])
    export_onnx(model, tmp_path / "m.onnx", 16)
    got = ort.InferenceSession(str(tmp_path / "m.onnx"), providers=["CPUExecutionProvider"]).run(
        None, {"image": x.numpy()})[0]
    assert got.shape == (2, 2, 16, 16) and np.abs(ref - got).max() <= 1e-4


def test_a_mask_only_network_ignores_colour_and_its_onnx_too(tmp_path):
    torch = pytest.importorskip("torch", reason="torch is not installed (pip install '.[torch]')")
    pytest.importorskip("onnx", reason="onnx is not installed")
    import onnxruntime as ort

    from svrbench.methods.learned.depth_model import TwoDepthNet, export_onnx

    torch.manual_seed(0)
    x = torch.from_numpy(np.random.default_rng(1).uniform(-1, 1, (1, 4, 16, 16)).astype(np.float32))
    recoloured = x.clone()
    recoloured[:, :3] = -recoloured[:, :3]
    remasked = x.clone()
    remasked[:, 3] = -remasked[:, 3]
    for mask_only in (False, True):
        model = TwoDepthNet(16, width=4, latent=16, mask_only=mask_only).eval()
        with torch.no_grad():
            a, b, c = model(x), model(recoloured), model(remasked)
        assert (torch.equal(a, b)) == mask_only  # colour changes the output unless the network is mask-only
        assert not torch.equal(a, c)  # the mask always does
    export_onnx(model, tmp_path / "m.onnx", 16)
    sess = ort.InferenceSession(str(tmp_path / "m.onnx"), providers=["CPUExecutionProvider"])
    ga, gb = (sess.run(None, {"image": t.numpy()})[0] for t in (x, recoloured))
    assert np.array_equal(ga, gb) and np.abs(ga - a.numpy()).max() <= 1e-5


def test_unlit_augmentation_flattens_the_colour_inside_the_mask_only():
    torch = pytest.importorskip("torch", reason="torch is not installed (pip install '.[torch]')")
    from svrbench.methods.learned.depth_train import unlit

    x = torch.from_numpy(np.random.default_rng(2).uniform(-1, 1, (3, 4, 8, 8)).astype(np.float32))
    x[:, 3] = -1.0
    x[:, 3, 2:6, 1:5] = 1.0  # the mask: a 4 x 4 square
    inside = x[0, 3] > 0
    before = x.clone()
    unlit(x, torch.Generator().manual_seed(0), 1.0)
    for i in range(3):
        for ch in range(3):
            assert torch.allclose(x[i, ch][inside], before[i, ch][inside].mean().expand(16), atol=1e-6)
        assert torch.equal(x[i, :, ~inside], before[i, :, ~inside]) and torch.equal(x[i, 3], before[i, 3])
    y = before.clone()
    unlit(y, torch.Generator().manual_seed(0), 0.0)
    assert torch.equal(y, before)


def test_training_end_to_end_writes_a_loadable_spec(tmp_path):
    pytest.importorskip("torch", reason="torch is not installed (pip install '.[torch]')")
    pytest.importorskip("onnx", reason="onnx is not installed")
    from svrbench.methods.learned import data as D
    from svrbench.methods.learned.depth_train import DepthTrainConfig, train
    from svrbench.methods.learned.onnx_method import OnnxMethod

    cfg = DepthTrainConfig(id="tiny-depth", data=DD.DepthDataConfig(base=D.DataConfig(n_shapes=6, input_size=16)),
                           held_out=2, epochs=2, batch=2, width=4, grid=12)
    rec = train(cfg, tmp_path / "w", cache_dir=tmp_path / "cache", log=lambda s: None)
    assert rec["onnx_vs_torch_max_abs_diff"] <= 1e-4 and len(rec["loss_curve"]) == 2
    assert rec["held_out"]["n"] == 2 and rec["held_out"]["near_mae"] > 0
    m = OnnxMethod(tmp_path / "w" / "tiny-depth.toml")
    assert m.spec.kind == "depth_interval" and m.spec.grid == 12 and m.spec.radius_over_side == P.CAM_DIST
    v, f = _sphere()
    cam, mask = _view_of(v, f, 15.0, 0.0, 32)
    out, el = m.predict(np.ones((32, 32, 3), np.float32), mask, cam)
    assert out.shape == (12, 12, 12) and el is None and set(np.unique(out)) <= {0.0, 1.0}


def test_a_perfect_depth_prediction_is_placed_on_the_shape(tmp_path):
    """The adapter fed the true near / far depths of a sphere (a stand-in session) writes a mesh on the sphere
    in the canonical frame: placement (azimuth turn, camera-radius scale, target) and carve together."""
    import trimesh

    from svrbench.bench.core.view import View
    from svrbench.methods.learned.onnx_method import OnnxMethod
    from svrbench.methods.learned.preprocess import crop_to_input

    spec = {"id": "truth", "model": "m.onnx", "input": {"size": 64, "channels": "rgba"},
            "output": {"kind": "depth_interval", "bounds": 0.7, "grid": 96, "radius_over_side": P.CAM_DIST}}
    v, f = _sphere(0.25, (0.1, 0.4, -0.2))
    cam, mask = _view_of(v, f, 30.0, 130.0)
    vm = P.to_model_frame(v, cam)
    depth, _ = DD.near_far(vm, f, P.view_vector(cam, mask, 0.85), 64)

    class Truth:
        def run(self, names, feed):
            return [depth[None].astype(np.float32)]

    m = OnnxMethod.__new__(OnnxMethod)
    from svrbench.methods.learned.onnx_spec import parse_spec

    m.spec, m.fill, m.record = parse_spec(spec, tmp_path), None, None
    m._sess, m._in, m._out, m.model_sha256 = Truth(), "image", "depth", "0" * 64
    rgb = np.ones(mask.shape + (3,), np.float32)
    assert crop_to_input(rgb, mask, 64, 0.85)[1].any()
    rec = m.reconstruct(View(rgb=rgb, mask=mask, camera=cam), tmp_path / "out")
    mesh = trimesh.load(rec.mesh_path, force="mesh")
    r = np.linalg.norm(v - v.mean(0), axis=1).mean()
    d = np.abs(np.linalg.norm(mesh.vertices - v.mean(0), axis=1) - r)
    step_world = 1.4 / 96 * cam.radius / P.CAM_DIST
    assert d.max() < 1.5 * step_world, (d.max(), step_world)


def test_depth_spec_checks_the_output_shape(tmp_path):
    from svrbench.bench.core.errors import InputError
    from svrbench.methods.learned.onnx_method import OnnxMethod
    from svrbench.methods.learned.onnx_spec import parse_spec

    class Wrong:
        def run(self, names, feed):
            return [np.zeros((1, 1, 64, 64), np.float32)]

    m = OnnxMethod.__new__(OnnxMethod)
    m.spec = parse_spec({"model": "bad.onnx", "input": {"size": 64, "channels": "rgba"},
                         "output": {"kind": "depth_interval"}}, tmp_path)
    m._sess, m._in, m._out, m.fill = Wrong(), "image", "depth", None
    mask = np.zeros((64, 64), bool)
    mask[20:40, 25:45] = True
    with pytest.raises(InputError, match=r"bad\.onnx.*depth output has shape \(1, 1, 64, 64\)"):
        m.predict(np.ones((64, 64, 3), np.float32), mask, Camera(20.0, 0.0, 2.0, 49.1, 64, 64))


# --- the shipped model ---------------------------------------------------------------------------
def _record():
    path = WEIGHTS / f"{SHIPPED}.json"
    if not path.exists():
        pytest.skip(f"{path} is not shipped (run `make train-depth`)")
    return json.loads(path.read_text())


def test_shipped_method_reconstructs_an_unseen_sphere(tmp_path):
    """A grey sphere (not a training shape): a closed mesh whose silhouette at the input camera is the mask
    (the carve keeps the cone) and whose depth extent is within 35 % of the sphere's diameter."""
    import trimesh

    from svrbench.bench.core.view import View
    from svrbench.bench.render.raster import RasterScene
    from svrbench.methods.learned import data as D
    from svrbench.methods.registry import get_method

    rec_json = _record()
    method = get_method(SHIPPED)
    v, f = _sphere()
    cam, _ = _view_of(v, f, 20.0, 60.0)
    rgba = D.render_input(v, f, np.tile([0.6, 0.6, 0.6], (len(v), 1)), cam, np.random.default_rng(0))
    mask = rgba[..., 3] > 127
    rec = method.reconstruct(View(rgb=rgba[..., :3] / 255.0, mask=mask, camera=cam), tmp_path / "s")
    assert rec.meta["model_sha256"] == rec_json["onnx"]["sha256"]
    mesh = trimesh.load(rec.mesh_path, force="mesh")
    assert mesh.is_watertight
    pred = RasterScene.from_arrays(mesh.vertices, mesh.faces).render(cam, ("mask",)).mask
    assert (pred & mask).sum() / (pred | mask).sum() > 0.9
    fwd = np.asarray(cam.target) - cam.c2w_opencv()[:3, 3]
    fwd /= np.linalg.norm(fwd)
    extent = np.ptp(mesh.vertices @ fwd)
    assert abs(extent / 0.6 - 1) < 0.35, extent


def test_absent_weights_raise_a_clear_error(tmp_path):
    from svrbench.bench.core.errors import WeightsUnavailable
    from svrbench.methods.learned.onnx_method import TwoDepthProcedural

    with pytest.raises(WeightsUnavailable, match="make train-depth"):
        TwoDepthProcedural(spec=str(tmp_path / "missing.toml"))
