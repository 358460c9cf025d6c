"""MeTTA rendering side: rasteriser, shading, virtual camera, priors (fast; CPU)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import trimesh

from svrbench.bench.core.camera import Camera
from svrbench.methods.metta import shading as S
from svrbench.methods.metta.priors import (Degradation, NoPrior, NovelViews, Reference, Rendered, ViewsPrior,
                                            default_deltas, gt_view_bank)
from svrbench.methods.metta.render import antialias, interpolate, rasterize
from svrbench.methods.metta.vcam import VirtualCamera, optimise_radius, relative, wrap180, zero123_embedding
from svrbench.bench.core.errors import WeightsUnavailable

D = torch.float64


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """One torch thread: on a shared 2-core machine two oversubscribe (about 10x slower here)."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _sphere(sub=2):
    m = trimesh.creation.icosphere(subdivisions=sub, radius=0.6)
    return torch.tensor(m.vertices, dtype=D), torch.tensor(m.faces)


def _asym():
    """An asymmetric blob (one watertight mesh): a squashed sphere with two bumps of different size."""
    m = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
    v = np.asarray(m.vertices) * [1.0, 0.7, 0.8]
    for d, h in (((0.6, 0.8, 0.0), 0.5), ((-0.5, -0.2, 0.84), 0.25)):
        d = np.asarray(d) / np.linalg.norm(d)
        u = np.asarray(m.vertices) @ d / 0.5
        v = v + h * np.clip(u, 0, None)[:, None] ** 4 * d
    return torch.tensor(v, dtype=D), torch.tensor(m.faces)


def _fd(f, x, d, eps):
    with torch.no_grad():
        return (f(x + eps * d) - f(x - eps * d)) / (2 * eps)


# --- masks against the project's rasteriser ---------------------------------------------------------

@pytest.mark.parametrize("shape", ["sphere", "box"])
def test_mask_matches_project_rasteriser(shape):
    from svrbench.bench.render.raster import RasterScene

    m = trimesh.creation.icosphere(3, 0.6) if shape == "sphere" else trimesh.creation.box((0.8, 0.5, 1.1))
    scene = RasterScene.from_arrays(m.vertices, m.faces)
    v, f = torch.tensor(m.vertices, dtype=torch.float32), torch.tensor(m.faces)
    for cam in (Camera(20, 30, 3.0, 45, 96, 96), Camera(-35, 200, 2.2, 49.1, 96, 96)):
        ref = scene.render(cam, ("mask",)).mask
        r = rasterize(v, f, cam, 96)
        mine = r.valid.numpy()
        assert (mine & ref).sum() / (mine | ref).sum() >= 0.98
        soft = r.mask.detach().numpy()
        assert soft.min() >= 0 and soft.max() <= 1
        assert abs(soft.sum() - ref.sum()) < 0.02 * ref.sum()


def test_antialiased_mask_stays_in_unit_range_at_the_image_border():
    """A contour leaving the image drops crossings; the blend must stay a convex blend (weights <= 1/2, mask in
    [0, 1]) and agree with the hard coverage away from the contour. Before the fix the dropped crossings shifted
    the edge ends against the rows and a sphere cut by the right border gave weights ~300."""
    v, f = _sphere(3)
    for cam in (Camera(0, 0, 2.0, 45, 64, 64, (0.55, 0.0, 0.0)), Camera(10, 35, 1.6, 45, 64, 64, (0.3, 0.5, 0.0))):
        r = rasterize(v, f, cam, 64)
        valid = r.valid.numpy()
        assert valid[:, 0].any() or valid[:, -1].any() or valid[0].any() or valid[-1].any()  # cut by the border
        w = r.aa_w.detach().numpy()
        assert len(w) > 0 and 0 <= w.min() and w.max() <= 0.5 + 1e-9
        soft = r.mask.detach().numpy()
        assert soft.min() >= 0 and soft.max() <= 1
        assert abs(soft.sum() - valid.sum()) <= 0.02 * valid.sum()


def test_raster_positions_depth_normals_consistent():
    v, f = _sphere(3)
    cam = Camera(10, 40, 2.5, 45, 64, 64)
    r = rasterize(v, f, cam, 64)
    p = r.pos[r.valid]
    assert torch.allclose(p.norm(dim=1), torch.full_like(p[:, 0], 0.6), atol=0.01)  # on the sphere
    n = r.normal[r.valid]
    assert torch.allclose(n.norm(dim=1), torch.ones_like(n[:, 0]), atol=1e-6)
    assert ((n * p / p.norm(dim=1, keepdim=True)).sum(1) > 0.99).all()  # smooth, outward toward the camera
    r_in = rasterize(v, f.flip(1), cam, 64)  # inward winding (as the official DMTet): still toward the camera
    assert torch.allclose(r_in.normal, r.normal, atol=1e-9)
    cpos = torch.tensor(cam.position)
    z_cv = ((p - cpos) @ torch.tensor(cam.c2w_opencv()[:3, 2])).double()
    assert torch.allclose(r.depth[r.valid], z_cv, atol=1e-6)
    # interpolate reproduces pos from vertex positions
    assert torch.allclose(interpolate(v, r)[r.valid], p, atol=1e-9)


def test_raster_degenerate_inputs():
    cam = Camera(10, 0, 2.5, 45, 32, 32)
    v = torch.rand(10, 3, dtype=D, requires_grad=True)
    r = rasterize(v, torch.zeros(0, 3, dtype=torch.long), cam, 32)  # no faces: empty, still differentiable
    r.mask.sum().backward()
    assert not r.valid.any() and float(v.grad.abs().sum()) == 0
    s, f = _sphere(2)
    s = s.clone()
    s[3] = float("nan")  # faces touching a NaN vertex are dropped, nothing else is
    r = rasterize(s, f, cam, 32)
    assert r.valid.sum() > 100 and torch.isfinite(r.mask).all() and torch.isfinite(r.pos).all()
    behind = _sphere(2)[0] + torch.tensor(cam.position * 1.6, dtype=D)  # wholly behind the camera
    assert not rasterize(behind, f, cam, 32).valid.any()


# --- gradients against finite differences ---------------------------------------------------------------

def test_mask_gradient_matches_finite_differences():
    v, f = _sphere(2)
    cam = Camera(15, 25, 2.5, 45, 48, 48)
    g = torch.Generator().manual_seed(0)
    w = torch.rand(48, 48, generator=g, dtype=D)

    def loss(x):
        return (rasterize(x, f, cam, 48).mask * w).sum()

    x = v.clone().requires_grad_(True)
    loss(x).backward()
    for seed in range(3):
        d = torch.randn(v.shape, generator=torch.Generator().manual_seed(seed), dtype=D)
        num = _fd(loss, v, d, 1e-5)
        ana = (x.grad * d).sum()
        assert abs(num) > 1e-3
        assert abs(float(ana - num)) <= 0.02 * abs(float(num)) + 1e-6


def test_shaded_colour_gradient_matches_finite_differences():
    v, f = _sphere(2)
    cam = Camera(20, -30, 2.5, 45, 40, 40)
    w = torch.rand(40, 40, 3, generator=torch.Generator().manual_seed(1), dtype=D)

    def loss(x):
        r = rasterize(x, f, cam, 40)
        kd = torch.tensor([0.7, 0.4, 0.2], dtype=D).expand(40, 40, 3)
        tex = {"kd": kd, "roughness": torch.full((40, 40), 0.5, dtype=D), "metallic": torch.full((40, 40), 0.2, dtype=D)}
        img = S.composite(S.shade(r, tex), r.mask, (1.0, 1.0, 1.0))
        return (img * w).sum()

    x = v.clone().requires_grad_(True)
    loss(x).backward()
    for seed in range(2):
        d = torch.randn(v.shape, generator=torch.Generator().manual_seed(10 + seed), dtype=D)
        num = _fd(loss, v, d, 1e-5)
        ana = (x.grad * d).sum()
        assert abs(float(ana - num)) <= 0.02 * abs(float(num)) + 1e-6


def test_camera_gradient_matches_finite_differences():
    v, f = _asym()
    tgt = rasterize(v, f, Camera(20, 40, 2.6, 45, 48, 48), 48).mask.detach()
    vc = VirtualCamera(24, 35, 2.8, 45, dtype=D)
    (rasterize(v, f, vc, 48).mask - tgt).abs().sum().backward()
    for name in ("elevation", "azimuth", "radius"):
        p = getattr(vc, name)
        eps = 1e-4 if name != "radius" else 1e-6

        def loss(val):
            with torch.no_grad():
                old = p.detach().clone()
                p.copy_(val)
                out = (rasterize(v, f, vc, 48).mask - tgt).abs().sum()
                p.copy_(old)
            return out

        num = (loss(p + eps) - loss(p - eps)) / (2 * eps)
        assert abs(float(num)) > 1e-3
        assert abs(float(p.grad - num)) <= 0.02 * abs(float(num))


# --- virtual camera --------------------------------------------------------------------------------------

def test_virtual_camera_matches_project_camera():
    cam = Camera(-25, 300, 3.2, 45, 64, 64, (0.1, -0.2, 0.05))
    vc = VirtualCamera.from_camera(cam, dtype=D)
    assert np.allclose(vc().w2c.detach().numpy(), cam.w2c_opencv(), atol=1e-12)
    assert np.allclose(vc().position.detach().numpy(), cam.position, atol=1e-12)
    back = vc.to_camera(64)
    assert np.allclose(back.c2w_opencv(), cam.c2w_opencv(), atol=1e-9)


def test_relative_pose_wrap_and_polar_sign():
    ref, nov = Camera(30, 350, 3.0), Camera(10, 20, 3.5)
    # polar = 90 - elevation: 80 - 60 = +20 (the novel camera is lower); 20 - 350 = -330 -> +30
    assert relative(ref, nov) == pytest.approx((20.0, 30.0, 0.5))
    dp, da, dr = relative(VirtualCamera.from_camera(ref, D), VirtualCamera.from_camera(nov, D))
    assert (float(dp.detach()), float(da.detach()), float(dr.detach())) == pytest.approx((20.0, 30.0, 0.5))
    assert float(wrap180(torch.tensor(190.0))) == pytest.approx(-170.0) and wrap180(-190.0) == pytest.approx(170.0)
    T = zero123_embedding(torch.tensor(20.0, dtype=D), torch.tensor(-90.0, dtype=D), 0.0)
    assert T.tolist() == pytest.approx([math.radians(20), -1.0, 0.0, 0.0], abs=1e-12)
    nv = NovelViews.sample(VirtualCamera(30, 10, 3.0), 64, torch.Generator().manual_seed(0))
    assert (nv.rel[:, 0].abs() <= 45).all() and (nv.rel[:, 1] >= -180).all() and (nv.rel[:, 1] < 180).all()
    up = NovelViews.at(VirtualCamera(0, 0, 3.0), [30.0], [200.0])
    assert up.rel[0].tolist() == pytest.approx([-30.0, -160.0, 0.0])
    assert float(up.cams[0].elevation.detach()) == pytest.approx(30.0) and up.cams[0].position[1] > 0


def test_camera_recovery_from_mask():
    v, f = _asym()
    v = v.float()
    size = 48
    tgt = rasterize(v, f, Camera(20, 40, 2.6, 45, size, size), size).mask.detach()
    vc = VirtualCamera(26, 33, 2.6, 45)
    vc.radius.requires_grad_(False)
    opt = torch.optim.Adam([vc.elevation, vc.azimuth], lr=0.6)
    for _ in range(40):
        opt.zero_grad()
        (rasterize(v, f, vc, size).mask - tgt).abs().mean().backward()
        opt.step()
    assert abs(vc.elevation.item() - 20) < 2.0 and abs(vc.azimuth.item() - 40) < 2.0


def test_radius_preoptimisation():
    v, f = _sphere(2)
    tgt = rasterize(v, f, Camera(10, 0, 2.5, 45, 48, 48), 48).mask.detach()
    vc = VirtualCamera(10, 0, 3.1, 45, dtype=D)
    out = optimise_radius(vc, lambda c: rasterize(v, f, c, 48).mask, tgt, iters=60, lr=5e-2, window=20)
    assert abs(out["radius"] - 2.5) < 0.05 and vc.elevation.requires_grad


def test_stage1_angle_calibration_recovers_a_perturbed_viewpoint():
    """Issue 28: the shape frozen, stage 1 with ``angle_lr`` > 0 brings a 12-degree error in
    elevation and azimuth back to the mask's camera (a sign error or a vanishing gradient fails it);
    with ``angle_lr`` 0 the angles do not move (the official default: radius only)."""
    v, f = _asym()
    tgt = rasterize(v, f, Camera(20, 40, 2.6, 45, 48, 48), 48).mask.detach()
    vc = VirtualCamera(32, 52, 2.6, 45, dtype=D)
    out = optimise_radius(vc, lambda c: rasterize(v, f, c, 48).mask, tgt, iters=60, lr=1e-2, window=20, angle_lr=0.5)
    err0, err1 = math.hypot(12, 12), math.hypot(out["elevation"] - 20, out["azimuth"] - 40)
    assert err1 < 0.25 * err0, (out["elevation"], out["azimuth"])
    assert abs(out["radius"] - 2.6) < 0.1
    vc2 = VirtualCamera(32, 52, 2.6, 45, dtype=D)
    out2 = optimise_radius(vc2, lambda c: rasterize(v, f, c, 48).mask, tgt, iters=10, lr=1e-2, window=20)
    assert (vc2.elevation.item(), vc2.azimuth.item()) == (32.0, 52.0) and "elevation" not in out2


# --- GGX ---------------------------------------------------------------------------------------------------

def test_ggx_distribution_is_normalised():
    th = torch.linspace(0, math.pi / 2, 20001, dtype=D)
    for alpha in (0.2, 0.6, 1.0):
        integrand = S.ggx_d(torch.cos(th), torch.tensor(alpha, dtype=D)) * torch.cos(th) * torch.sin(th) * 2 * math.pi
        assert float(torch.trapezoid(integrand, th)) == pytest.approx(1.0, abs=2e-3)


def _one(n, v, kd, r, m, light):
    t = lambda x: torch.tensor(x, dtype=D)  # noqa: E731
    return S.brdf_radiance(t(n)[None], t(v)[None], t(kd)[None], t([r])[None], t([m])[None], light)[0]


def test_ggx_rough_dielectric_is_near_lambertian():
    kd = [0.5, 0.5, 0.5]
    for deg in (0, 30, 60):
        a = math.radians(deg)
        light = S.Light(((math.sin(a), 0.0, math.cos(a)),), ((1.0, 1.0, 1.0),))
        out = _one([0, 0, 1], [0, 0, 1], kd, 1.0, 0.0, light)
        lam = 0.5 * math.cos(a) / math.pi
        assert float(out[0]) / lam == pytest.approx(1.0, abs=0.05)


def test_ggx_metal_specular_tinted_by_base_colour():
    kd = [0.9, 0.5, 0.1]
    light = S.Light(((0.0, 0.0, 1.0),), ((1.0, 1.0, 1.0),))
    out = _one([0, 0, 1], [0, 0, 1], kd, 0.3, 1.0, light)
    assert (out / out[0]).tolist() == pytest.approx([1.0, 0.5 / 0.9, 0.1 / 0.9], rel=1e-9)  # F(0) = kd exactly
    diel = _one([0, 0, 1], [0, 0, 1], kd, 0.3, 0.0, S.Light(((0.6, 0.0, 0.8),), ((1.0, 1.0, 1.0),)))
    metal = _one([0, 0, 1], [0, 0, 1], kd, 0.3, 1.0, S.Light(((0.6, 0.0, 0.8),), ((1.0, 1.0, 1.0),)))
    assert float(metal[0] / metal[2]) < float(diel[0] / diel[2]) * 9  # grazing Fresnel whitens the metal
    assert S.specular_color(torch.tensor(0.6), torch.tensor(0.3)) == pytest.approx(0.7 * 0.04 + 0.3 * 0.6)
    assert S.specular_color(torch.tensor(0.6), torch.tensor(0.0)) == pytest.approx(0.04)


def test_shade_premultiplied_and_composite():
    v, f = _sphere(2)
    r = rasterize(v, f, Camera(0, 0, 2.5, 45, 32, 32), 32)
    tex = {"kd": torch.full((32, 32, 3), 0.5, dtype=D), "roughness": torch.full((32, 32), 0.9, dtype=D),
           "metallic": torch.zeros(32, 32, dtype=D), "normal_pert": torch.tensor([0.0, 0.0, 1.0], dtype=D).expand(32, 32, 3)}
    rgb = S.shade(r, tex)
    assert (rgb[r.mask == 0] == 0).all() and (rgb[r.valid] > 0).all()
    img = S.composite(rgb, r.mask, (1.0, 1.0, 1.0))
    assert torch.allclose(img[0, 0], torch.ones(3, dtype=D))
    assert torch.allclose(antialias(r.valid[..., None].to(D), r)[..., 0], r.mask)


# --- priors ---------------------------------------------------------------------------------------------

def _render_fn(v, f, size):
    kd = torch.tensor([0.6, 0.5, 0.4], dtype=v.dtype).expand(size, size, 3)
    tex = {"kd": kd, "roughness": torch.full((size, size), 0.6, dtype=v.dtype),
           "metallic": torch.zeros(size, size, dtype=v.dtype)}

    def render(cams):
        rs = [rasterize(v, f, c, size) for c in cams]
        return Rendered(torch.stack([S.shade(r, tex) for r in rs]), torch.stack([r.mask for r in rs]))

    return render


def test_none_prior_is_zero():
    p = NoPrior()
    assert len(p.views(VirtualCamera(0, 0, 2), 4).cams) == 0
    assert float(p.loss(None, None, p.views(VirtualCamera(0, 0, 2), 4), 0)) == 0.0


def _disk_view(size=64, radius=20.0, calls=None):
    def render(cam):
        if calls is not None:
            calls.append(cam)
        y, x = np.mgrid[:size, :size] + 0.5
        m = (x - size / 2) ** 2 + (y - size / 2) ** 2 <= radius ** 2
        rgb = np.where(m[..., None], np.array([0.6, 0.4, 0.2], np.float32), 1.0).astype(np.float32)
        return rgb, m

    return render


def test_the_source_poses_are_the_four_nearby_views_of_each_stage1_pose():
    de1, da1 = default_deltas(30.0, "stage1")
    de, da = default_deltas(30.0, "source")
    assert len(de1) == 8 and len(de) == 32 and np.array_equal(default_deltas(30.0)[1], da)  # the default: source
    for k in range(8):  # elevation = -polar: (-10, 0) in polar is 10 deg up
        got = sorted(zip(de[4 * k:4 * k + 4] - de1[k], da[4 * k:4 * k + 4] - da1[k]))
        assert np.allclose(got, sorted([(10, 0), (-10, 0), (0, -10), (0, 10)]))
    with pytest.raises(ValueError, match="poses"):
        default_deltas(30.0, "all")


def test_degraded_views_differ_in_the_controlled_way():
    de, da = default_deltas(30.0, "stage1")
    assert len(de) == 8 and de[0] == 0 and da[1] == 90
    ref = Camera(30, 0, 2.0, 45, 64, 64)
    oracle = gt_view_bank(_disk_view(), ref, de, da)
    calls = []
    deg = Degradation(pose_jitter_deg=2.0, color_shift=0.1, erode_px=3.0, seed=1)
    bad = gt_view_bank(_disk_view(calls=calls), ref, de, da, deg)
    ratio = bad.mask.sum((1, 2)) / oracle.mask.sum((1, 2))
    assert np.allclose(ratio, (17 / 20) ** 2, atol=0.04)  # disk radius 20 eroded by 3 px
    g = bad.meta["gains"]
    assert ((g >= 0.9) & (g <= 1.1)).all() and np.abs(g - 1).max() > 0.01
    inside = bad.mask[0] > 0.5
    assert np.allclose(bad.rgb[0][inside], oracle.rgb[0][inside] * g[0], atol=1e-6)
    err = bad.meta["pose_error_deg"]
    for c, e, a, (je, ja) in zip(calls, de, da, err):
        assert c.elevation == pytest.approx(30 + e + je) and c.azimuth == pytest.approx(a + ja)
    assert 0.5 < np.abs(err).mean() < 4
    blur = gt_view_bank(_disk_view(), ref, de[:1], da[:1], Degradation(blur_px=2.0))
    soft = blur.mask[0]
    assert ((soft > 0.05) & (soft < 0.95)).sum() > 50 and soft.sum() == pytest.approx(oracle.mask[0].sum(), rel=0.02)


def test_views_prior_oracle_is_consistent_and_reaches_the_camera():
    v, f = _asym()
    size = 48
    ref_cam = Camera(20, 30, 2.6, 45, size, size)

    def gt(cam):
        r = rasterize(v, f, cam, size)
        kd = torch.tensor([0.6, 0.5, 0.4], dtype=D).expand(size, size, 3)
        tex = {"kd": kd, "roughness": torch.full((size, size), 0.6, dtype=D), "metallic": torch.zeros(size, size, dtype=D)}
        return S.composite(S.shade(r, tex), r.mask, (1.0, 1.0, 1.0)).detach().numpy(), r.mask.detach().numpy()

    de, da = default_deltas(20.0, "stage1")
    prior = ViewsPrior(gt_view_bank(gt, ref_cam, de, da), "oracle")
    vc = VirtualCamera.from_camera(ref_cam, D)
    views = prior.views(vc, 4, torch.Generator().manual_seed(0))
    ref = Reference(torch.ones(size, size, 3, dtype=D), torch.ones(size, size, dtype=D), vc)
    assert prior.loss(_render_fn(v, f, size), ref, views, 0).item() < 1e-6
    vc2 = VirtualCamera(24, 36, 2.6, 45, dtype=D)
    loss = prior.loss(_render_fn(v, f, size), ref, prior.views(vc2, 4, torch.Generator().manual_seed(0)), 0)
    loss.backward()
    assert loss.item() > 1e-3 and vc2.elevation.grad.abs() > 0 and vc2.azimuth.grad.abs() > 0


# --- zero123 SDS ------------------------------------------------------------------------------------------

def test_zero123_absent_checkpoint_names_the_path(tmp_path):
    from svrbench.methods.metta.zero123 import load_zero123

    missing = tmp_path / "zero123-xl"
    with pytest.raises(WeightsUnavailable, match=str(missing)):
        load_zero123(missing)


def test_zero123_without_diffusers(tmp_path, monkeypatch):
    import sys

    from svrbench.methods.metta.zero123 import load_zero123

    monkeypatch.setitem(sys.modules, "diffusers", None)
    with pytest.raises(WeightsUnavailable, match="diffusers not installed"):
        load_zero123(tmp_path)


def _tiny_zero123(root, dim=16):
    diffusers = pytest.importorskip("diffusers")
    unet = diffusers.UNet2DConditionModel(
        sample_size=8, in_channels=8, out_channels=4, layers_per_block=1, block_out_channels=(8, 16),
        down_block_types=("CrossAttnDownBlock2D", "DownBlock2D"), up_block_types=("UpBlock2D", "CrossAttnUpBlock2D"),
        cross_attention_dim=dim, attention_head_dim=4, norm_num_groups=4)
    vae = diffusers.AutoencoderKL(
        in_channels=3, out_channels=3, latent_channels=4, block_out_channels=(4, 8), layers_per_block=1,
        down_block_types=("DownEncoderBlock2D",) * 2, up_block_types=("UpDecoderBlock2D",) * 2, norm_num_groups=4,
        sample_size=16)
    unet.save_pretrained(root / "unet")
    vae.save_pretrained(root / "vae")
    cc = torch.nn.Linear(dim + 4, dim)
    (root / "cc_projection").mkdir()
    torch.save({f"projection.{k}": t for k, t in cc.state_dict().items()},  # CCProjection's key names
               root / "cc_projection" / "diffusion_pytorch_model.bin")
    return cc


def test_zero123_sds_gradient_reaches_shape_and_camera(tmp_path):
    from svrbench.methods.metta.zero123 import Zero123SDS

    torch.manual_seed(0)
    dim = 16
    cc = _tiny_zero123(tmp_path, dim)
    proj = torch.nn.Linear(3, dim)
    embed = lambda x: proj(x.mean((2, 3)))[:, None]  # noqa: E731  (stand-in for the CLIP image encoder)
    prior = Zero123SDS.from_path(tmp_path, image_encoder=embed, res=16, generator=torch.Generator().manual_seed(0))
    assert torch.equal(prior.parts.cc_projection.weight, cc.weight)
    assert prior.t_bounds(0) == (500, 980) and prior.t_bounds(301) == (20, 980)
    v, f = _sphere(2)
    v, f = v.float().requires_grad_(True), f
    vc = VirtualCamera(15, 0, 2.5, 45)
    ref = Reference(torch.rand(32, 32, 3), torch.ones(32, 32), vc)
    views = prior.views(vc, 2, torch.Generator().manual_seed(0))
    loss = prior.loss(_render_fn(v, f, 32), ref, views, step=0)
    loss.backward()
    assert torch.isfinite(loss) and loss.item() > 0
    assert torch.isfinite(v.grad).all() and float(v.grad.abs().sum()) > 0
    assert vc.elevation.grad is not None and torch.isfinite(vc.elevation.grad)
    assert 500 <= prior.diagnostics["t_mean"] <= 980


def test_nvdiffrast_backend_agrees_with_torch():
    from svrbench.methods.metta import nvdr

    if not nvdr.available():
        pytest.skip("nvdiffrast or a CUDA device is not available")
    v, f = _sphere(3)
    v, f = v.float().cuda(), f.cuda()
    cam = Camera(20, 30, 2.5, 45, 64, 64)
    a = rasterize(v, f, cam, 64)
    x = v.clone().requires_grad_(True)
    b = rasterize(x, f, cam, 64, backend="nvdiffrast")
    assert (a.valid & b.valid).sum() / (a.valid | b.valid).sum() >= 0.98
    both = a.valid & b.valid
    assert torch.allclose(a.pos[both], b.pos[both], atol=1e-3) and torch.allclose(a.depth[both], b.depth[both], atol=1e-3)
    assert torch.allclose(interpolate(x, b)[both], b.pos[both], atol=1e-4)
    tgt = rasterize(v + torch.tensor([0.05, -0.03, 0.0], device="cuda"), f, cam, 64).mask
    grads = []
    for backend in ("torch", "nvdiffrast"):  # silhouette gradients of a translation agree in direction
        t = torch.zeros(3, device="cuda", requires_grad=True)
        ((rasterize(v + t, f, cam, 64, backend=backend).mask - tgt) ** 2).sum().backward()
        grads.append(t.grad)
    assert float(torch.nn.functional.cosine_similarity(grads[0], grads[1], dim=0)) > 0.9
