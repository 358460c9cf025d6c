"""MeTTA method assembly: end to end on a tiny budget, stiff/extreme cases, inits, registry,
the official-repo adapter with a fake command."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
import torch

from svrbench.bench.core.errors import InputError, MethodFailed
from svrbench.methods.metta.spec import VERSION

torch.set_num_threads(1)  # see test_metta_shape.py

TINY = {"grid.resolution": 12, "geometry.enc_levels": 4, "geometry.enc_log2_table": 12, "geometry.enc_max_res": 32,
        "geometry.max_deform": 0.04, "texture.enc_levels": 4, "texture.enc_log2_table": 12,
        "texture.enc_max_res": 32, "fit.steps": 60, "fit.batch": 4096, "fit.surface_points": 1000,
        "camera.pre_iters": 4, "camera.pre_res": 32, "camera.pre_window": 2, "optim.iterations": 6,
        "optim.render_res": 32, "optim.trace_every": 2, "export.tex_res": 64}


def _view(mesh, el=20.0, az=30.0, size=48):
    """A synthetic item's reference view: the mesh rasterised (renderer helper's rasteriser, no
    gradients), Lambert-shaded red, on white; camera framed by fit_camera."""
    from svrbench.bench.core.camera import fit_camera
    from svrbench.bench.core.view import View
    from svrbench.methods.metta.render import rasterize

    cam = fit_camera(np.asarray(mesh.vertices), el, az, width=size)
    with torch.no_grad():
        r = rasterize(torch.as_tensor(mesh.vertices, dtype=torch.float32), torch.as_tensor(mesh.faces), cam, size)
    valid = r.valid.numpy()
    lam = np.clip(r.normal.numpy() @ np.array([0.3, 0.8, 0.5]) / np.linalg.norm([0.3, 0.8, 0.5]), 0, 1)
    rgb = np.ones((size, size, 3), np.float32)
    rgb[valid] = (0.2 + 0.7 * lam[valid, None]) * np.array([0.8, 0.3, 0.2], np.float32)
    return View(rgb, valid, cam)


@pytest.fixture(scope="module")
def sphere_item(tmp_path_factory):
    import trimesh

    from svrbench.methods._output import write_mesh_glb

    m = trimesh.creation.icosphere(3, radius=0.3)
    m.apply_scale((1.0, 0.8, 1.2))
    path = write_mesh_glb(tmp_path_factory.mktemp("gt") / "ellipsoid.glb", m.vertices, m.faces)
    return m, _view(m), str(path)


def _run(view, tmp_path, variant="metta-noprior", gt=None, **kw):
    from svrbench.methods.base import MethodContext
    from svrbench.methods.metta.method import MettaMethod

    overrides = {**TINY, **kw.pop("overrides", {})}
    m = MettaMethod(id=variant, preset="cpu", overrides=overrides, device="cpu", **kw)
    return m.reconstruct(view, tmp_path, MethodContext(seed=0, gt_path=gt, options={"item_id": "obj"}))


def _finite_result(rec):
    import trimesh

    g = trimesh.load(rec.mesh_path, force="mesh")
    assert len(g.faces) > 0 and np.isfinite(g.vertices).all()
    for row in rec.meta["trace"]:
        assert all(np.isfinite(v) for v in row["losses"].values())
    assert all(np.isfinite([rec.camera.elevation, rec.camera.azimuth, rec.camera.radius]))


def test_end_to_end_noprior_tiny_budget(sphere_item, tmp_path):
    import trimesh

    mesh, view, _ = sphere_item
    rec = _run(view, tmp_path, init="hull1v")
    _finite_result(rec)
    g = trimesh.load(rec.mesh_path, force="mesh")
    assert type(g.visual.material).__name__ == "PBRMaterial" and (tmp_path / "mesh" / "mesh.obj").is_file()
    # the adapted mesh lies where the object is (world frame of the view's camera)
    assert np.abs(g.bounds - mesh.bounds).max() < 0.15
    m = rec.meta
    assert m["init"] == "hull1v" and m["prior"] == "none" and m["iterations"] == 6
    assert "hull" not in m["trace"][0]["losses"]  # the lattice silhouette term reads the views prior's masks
    assert m["fit"]["sign_agreement"] > 0.9 and m["radius_pre"]["iters"] >= 1
    assert m["peak_rss_mb"] > 0 and m["sec_per_iter"] > 0
    assert [t.label for t in rec.trace] == ["iter 0", "iter 2", "iter 4", "iter 5"]
    assert all((tmp_path / "trace").glob("iter_*.glb"))
    assert {"init_s", "fit_s", "radius_pre_s", "adapt_s", "export_s", "total_s"} <= set(rec.timings)
    json.dumps(m)  # the record is JSON-able


def test_export_is_metric_at_the_view_cameras_distance(sphere_item, tmp_path):
    """An init 1.4x too large (about the camera target) makes stage 1 move the camera out ~1.4x to fit the mask;
    the export rescales about the target by r_view / r_learned, so the mesh comes out at the object's size (not
    1.4x) and seen from the reported camera (the view's radius) it projects as the learned camera saw it."""
    import trimesh

    from svrbench.methods._output import write_mesh_glb

    mesh, view, _ = sphere_item
    tgt = np.asarray(view.camera.target, np.float64)
    big = tgt + 1.4 * (np.asarray(mesh.vertices) - tgt)
    root = tmp_path / "init"
    write_mesh_glb(root / "obj.glb", big, mesh.faces)
    (root / "obj.json").write_text(json.dumps({"elevation_deg": view.camera.elevation,
                                               "azimuth_deg": view.camera.azimuth}))
    rec = _run(view, tmp_path / "run", init="precomputed", init_options={"root": str(root), "frame": "y-up"},
               overrides={"camera.pre_iters": 40})
    m = rec.meta
    assert 1.25 < m["camera"]["radius"] / view.camera.radius < 1.55  # stage 1 absorbed the init's scale
    assert m["metric_scale"] == pytest.approx(view.camera.radius / m["camera"]["radius"], rel=1e-9)
    g = trimesh.load(rec.mesh_path, force="mesh")
    ext, ext_gt = np.ptp(g.vertices, 0), np.ptp(mesh.vertices, 0)
    assert np.abs(ext / ext_gt - 1).max() < 0.15  # the object's size; unscaled it would be ~1.4x
    assert rec.camera.radius == pytest.approx(view.camera.radius)


STIFF = {
    "laplacian_x1e4": dict(overrides={"losses.laplacian": 2e8, "losses.laplacian_start": 0.0}),
    "regulariser_x10": dict(overrides={"losses.sdf_mult": 20.0}),
    "learning_rates_x10": dict(overrides={"optim.geo_lr": 0.1, "optim.tex_lr": 0.1, "camera.lr_deg": 1.0}),
    "elevation_+80": dict(init="gt-perturbed", init_options={"d_elev": 60.0}),
    "elevation_-80": dict(init="gt-perturbed", init_options={"d_elev": -100.0}),
}


@pytest.mark.parametrize("case", list(STIFF))
def test_stiff_cases_converge_or_fail_cleanly(sphere_item, tmp_path, case):
    _, view, _ = sphere_item
    kw = {"export_obj": False, **STIFF[case]}
    kw["overrides"] = {**kw.get("overrides", {}), "optim.iterations": 4}
    try:
        rec = _run(view, tmp_path, **kw)
    except MethodFailed as e:
        assert str(e).startswith("metta") and len(str(e)) > 20
        return
    _finite_result(rec)
    if case.startswith("elevation"):  # an estimated viewpoint: stage 1 calibrates it toward the view's, off the pole
        start = max(-89.0, min(89.0, view.camera.elevation + STIFF[case]["init_options"]["d_elev"]))
        el = rec.meta["init_camera"]["elevation"]
        assert abs(start) == pytest.approx(80.0) and rec.meta["radius_pre"]["angles"] and abs(el) <= 89.0
        assert abs(el - view.camera.elevation) <= abs(start - view.camera.elevation) + 1e-6


def test_thin_structure(tmp_path):
    import trimesh

    legs = [trimesh.creation.cylinder(0.015, 0.6, sections=8) for _ in range(2)]
    legs[0].apply_translation((-0.15, 0, 0))
    legs[1].apply_translation((0.15, 0, 0))
    top = trimesh.creation.box((0.4, 0.04, 0.1))
    top.apply_translation((0, 0.3, 0))
    chair = trimesh.util.concatenate(legs + [top])
    view = _view(chair, el=10.0, az=0.0)
    try:
        rec = _run(view, tmp_path, init="hull1v", export_obj=False)
    except MethodFailed as e:
        assert "metta" in str(e)
        return
    _finite_result(rec)


def test_nan_prior_fails_with_reason(sphere_item, tmp_path, monkeypatch):
    from svrbench.methods.metta import method as mm
    from svrbench.methods.metta.priors import NovelViews

    class NanPrior:
        id, diagnostics = "nan", {}

        def views(self, ref_cam, n, generator=None):
            return NovelViews.at(ref_cam, [10.0], [90.0])

        def loss(self, render_fn, ref, cams, step):
            return render_fn(cams.cams).rgb.sum() * float("nan")

    monkeypatch.setattr(mm.MettaMethod, "_prior", lambda self, view, ctx, dev: NanPrior())
    _, view, _ = sphere_item
    with pytest.raises(MethodFailed, match="prior.*not finite"):
        _run(view, tmp_path, export_obj=False)


def test_no_zero_crossing_is_surface_lost(sphere_item):
    from svrbench.methods.metta.adapt import adapt, build_scene, pre_optimise_radius
    from svrbench.methods.metta.config import apply_overrides, load_hparams
    from svrbench.methods.metta.vcam import VirtualCamera

    cfg = apply_overrides(load_hparams("cpu"), TINY)
    scene = build_scene(cfg, VirtualCamera(20.0, 30.0, 3.0, 49.1))
    with torch.no_grad():
        scene.geometry.head[-1].bias[0] = 1.0  # SDF ~ +1 everywhere: nothing inside
    with pytest.raises(MethodFailed, match="surface lost|no zero crossing"):
        pre_optimise_radius(scene, torch.ones(32, 32), cfg)
    with pytest.raises(MethodFailed, match="surface lost"):
        adapt(scene, torch.ones(32, 32, 3), torch.ones(32, 32), "srgb", None, cfg)


def test_stage1_learns_the_angles_of_an_estimated_viewpoint_only():
    """camera.pre_angles = "estimated" (the CPU preset): a given camera keeps its angles in stage 1, an estimated
    one is calibrated; "always" calibrates both; an unknown value is refused naming the key."""
    from svrbench.methods.metta.adapt import build_scene, pre_optimise_radius
    from svrbench.methods.metta.config import apply_overrides, load_hparams
    from svrbench.methods.metta.vcam import VirtualCamera

    target = torch.zeros(32, 32)
    target[6:20, 14:30] = 1.0  # off-centre: the angles have a gradient
    moved = {}
    for mode, viewpoint in (("estimated", "given"), ("estimated", "estimated"), ("always", "given")):
        cfg = apply_overrides(load_hparams("cpu"), {**TINY, "camera.pre_angles": mode, "camera.pre_iters": 5})
        scene = build_scene(cfg, VirtualCamera(20.0, 30.0, 3.0, 49.1))
        out = pre_optimise_radius(scene, target, cfg, viewpoint)
        cam = (float(scene.vcam.elevation.detach()), float(scene.vcam.azimuth.detach()))
        moved[mode, viewpoint] = (out["angles"], cam != (20.0, 30.0))
    assert moved == {("estimated", "given"): (False, False), ("estimated", "estimated"): (True, True),
                     ("always", "given"): (True, True)}
    assert load_hparams("cpu")["camera"]["pre_angles"] == "estimated" and load_hparams("cpu")["camera"]["pre_lr_deg"] > 0
    with pytest.raises(InputError, match="camera.pre_angles"):
        apply_overrides(load_hparams("cpu"), {"camera.pre_angles": "sometimes"})


def test_views_oracle_runs_and_needs_gt(sphere_item, tmp_path):
    from svrbench.methods.metta.config import load_hparams
    from svrbench.methods.registry import get_method

    _, view, gt = sphere_item
    assert "gt_mesh" in get_method("metta-views-oracle").info().needs
    try:
        from svrbench.bench.render.raster import RasterScene  # noqa: F401  (pyrender/OSMesa)

        rec = _run(view, tmp_path, variant="metta-views-degraded", gt=gt, export_obj=False,
                   overrides={"optim.iterations": 3, "grid.hull_bound": 0.0})  # the init's frame (next test)
    except ImportError as e:
        pytest.skip(f"GT rasteriser unavailable: {e}")
    _finite_result(rec)
    assert "prior" in rec.meta["trace"][0]["losses"]
    # the views stand-in's loss is weighted prior x views_prior (the CPU preset: 1 x 100); Zero123's SDS keeps prior
    assert rec.meta["trace"][0]["weights"]["prior"] == pytest.approx(100.0)
    # ... and its masks constrain the SDF lattice (silhouette.py; the CPU preset's losses.views_hull, with the fill)
    assert rec.meta["trace"][0]["weights"]["hull"] == pytest.approx(1000.0)
    assert load_hparams("cpu")["losses"]["views_hull_fill"] == pytest.approx(1.0)
    assert rec.meta["trace"][0]["losses"]["hull"] > 0.0  # the init (hull1v's inflation) is not the GT's hull
    with pytest.raises(MethodFailed, match="GT mesh"):
        _run(view, tmp_path / "b", variant="metta-views-oracle", export_obj=False)
    with pytest.raises(InputError, match="poses"):
        _run(view, tmp_path / "c", variant="metta-views-oracle", gt=gt, export_obj=False,
             prior_options={"poses": "all"})


def test_the_frame_is_scaled_to_hold_the_views_hull_and_the_world_is_unchanged(sphere_item, tmp_path):
    """The ellipsoid's views' hull reaches past ``grid.hull_bound`` of the init's frame (the init, hull1v's
    inflation, is short along the view axis): the frame is scaled by reach / bound before the SDF fit, and the
    stage-1 camera carried over, so the world camera and the exported init stay where they were."""
    import trimesh
    from scipy.spatial import cKDTree

    _, view, gt = sphere_item
    try:
        from svrbench.bench.render.raster import RasterScene  # noqa: F401  (pyrender/OSMesa)
    except ImportError as e:
        pytest.skip(f"GT rasteriser unavailable: {e}")
    rec = {b: _run(view, tmp_path / str(b), variant="metta-views-oracle", gt=gt, export_obj=False,
                   overrides={"optim.iterations": 1, "grid.hull_bound": b}) for b in (0.9, 0.0)}
    framed, kept = rec[0.9].meta, rec[0.0].meta
    assert kept["frame"] == {"hull_reach": None, "rescaled": 1.0}
    s = framed["frame"]["rescaled"]
    assert framed["frame"]["hull_reach"] > 0.9 and s == pytest.approx(framed["frame"]["hull_reach"] / 0.9)
    assert framed["normalisation"]["scale"] == pytest.approx(kept["normalisation"]["scale"] / s, rel=1e-9)
    assert framed["camera"]["radius"] == pytest.approx(kept["camera"]["radius"], rel=1e-6)  # world units
    a, b = (np.asarray(trimesh.load(m["trace"][0]["mesh_path"], force="mesh").vertices) for m in (framed, kept))
    gap = 0.5 * (cKDTree(b).query(a)[0].mean() + cKDTree(a).query(b)[0].mean())
    assert gap < 0.03  # the same init fitted on two lattices (about 0.017 here; the object is about 0.6 across)


def test_inits(sphere_item, tmp_path):
    from svrbench.methods.base import MethodContext
    from svrbench.methods.metta.init import make_init

    mesh, view, gt = sphere_item
    ctx = MethodContext(gt_path=gt, options={"item_id": "obj"})
    p = make_init("gt-perturbed", d_elev=5.0, d_azim=-10.0, d_radius=0.1, mesh="gt").predict(view, tmp_path, ctx)
    assert (p.elevation, p.azimuth) == pytest.approx((view.camera.elevation + 5, view.camera.azimuth - 10))
    assert p.radius == pytest.approx(view.camera.radius * 1.1) and len(p.faces) == len(mesh.faces)
    e = make_init("ellipsoid", viewpoint="canonical").predict(view, tmp_path, ctx)
    assert (e.elevation, e.azimuth) == (0.0, 0.0) and np.abs(e.vertices.mean(0)).max() < 0.1
    h = make_init("hull1v").predict(view, tmp_path, ctx)
    (tmp_path / "pre").mkdir()
    from svrbench.methods._output import write_mesh_glb

    write_mesh_glb(tmp_path / "pre" / "obj.glb", h.vertices, h.faces)
    (tmp_path / "pre" / "obj.json").write_text(json.dumps({"elevation_deg": 12.5, "azimuth_deg": 40.0}))
    q = make_init("precomputed", root=str(tmp_path / "pre")).predict(view, tmp_path, ctx)
    assert (q.elevation, q.azimuth, q.radius) == (12.5, 40.0, view.camera.radius)
    assert (p.viewpoint, e.viewpoint, h.viewpoint, q.viewpoint) == ("estimated", "estimated", "given", "estimated")
    assert make_init("ellipsoid").predict(view, tmp_path, ctx).viewpoint == "given"
    r = make_init("hull1v", profile="slab").predict(view, tmp_path, ctx)  # noqa: F841
    g = make_init("ellipsoid", subdivisions=2)  # noqa: F841
    # any registered method id as the init; its predicted elevation used when it reports one
    mi = make_init("method", method_id="ellipsoid").predict(view, tmp_path, ctx)
    assert mi.source == "method(ellipsoid)" and mi.elevation == view.camera.elevation
    from svrbench.bench.core.errors import InputError

    with pytest.raises(InputError):
        make_init("no-such-method-id")


def test_registry_and_options():
    from svrbench.bench.core.errors import InputError
    from svrbench.methods.registry import get_method, list_methods

    ids = {e.id for e in list_methods()}
    assert {"metta", "metta-views-oracle", "metta-views-degraded", "metta-noprior", "metta-official"} <= ids
    m = get_method("metta-noprior", init="ellipsoid", iterations=10)
    assert m.info().id == "metta-noprior" and "init=ellipsoid" in m.info().description
    assert m.cfg["optim"]["iterations"] == 10 and "gt_mesh" not in m.info().needs
    assert get_method("metta", preset="official").cfg["grid"]["resolution"] == 128
    with pytest.raises(InputError):
        get_method("metta-noprior", no_such_option=1)
    with pytest.raises(InputError, match="unknown key"):
        get_method("metta-noprior", overrides={"optim.nope": 1})
    with pytest.raises(InputError, match="key 'optim.iterations': expected an integer, got str 'many'"):
        get_method("metta-noprior", overrides={"optim.iterations": "many"})


def test_version_follows_the_resolved_preset_not_its_path(tmp_path):
    """The version (part of every cache key) changes with a preset file's values and with overrides,
    not with the file's path or description, and names a method init's own version."""
    from svrbench.methods.metta.config import HPARAMS_DIR
    from svrbench.methods.registry import get_method

    text = (HPARAMS_DIR / "cpu.toml").read_text()
    copy = tmp_path / "copy.toml"
    copy.write_text(text.replace('description = "', 'description = "a copy: '))
    edited = tmp_path / "edited.toml"
    assert "geo_lr = 1e-2 " in text
    edited.write_text(text.replace("geo_lr = 1e-2 ", "geo_lr = 3e-3 "))

    def version(**kw):
        return get_method("metta-noprior", init="ellipsoid", **kw).info().version

    shipped = version()
    assert shipped.startswith(f"{VERSION}+") and len(shipped) == len(VERSION) + 13
    assert version(preset=str(copy)) == shipped
    assert version(preset=str(edited)) != shipped
    assert version(preset=str(edited)) == version(overrides={"optim.geo_lr": 3e-3})
    m = get_method("metta-noprior", init="method", init_options={"method_id": "ellipsoid"})
    assert m.init.version == get_method("ellipsoid").info().version
    assert m.info().version != shipped


def test_zero123_without_weights_is_weights_unavailable(sphere_item, tmp_path):
    from svrbench.bench.core.errors import WeightsUnavailable

    _, view, _ = sphere_item
    with pytest.raises(WeightsUnavailable):
        _run(view, tmp_path, variant="metta", export_obj=False)


def test_official_adapter_fake_command(sphere_item, tmp_path):
    from svrbench.bench.core.errors import InputError
    from svrbench.methods.metta.official import MettaOfficialMethod
    from svrbench.bench.core.errors import WeightsUnavailable

    _, view, _ = sphere_item
    repo = tmp_path / "MeTTA"
    (repo / "configs").mkdir(parents=True)
    (repo / "configs" / "main.json").write_text("{}")
    (repo / "main.py").write_text(
        "import argparse, os, sys\n"
        "p = argparse.ArgumentParser(); p.add_argument('--config'); p.add_argument('--image');"
        " p.add_argument('--out_dir'); a, _ = p.parse_known_args()\n"
        "assert os.path.isfile(a.image), a.image\n"
        "d = os.path.join('work_dirs', a.out_dir, 'dmtet_mesh'); os.makedirs(d, exist_ok=True)\n"
        "open(os.path.join(d, 'mesh.obj'), 'w').write('v 0 0 0\\nv 1 0 0\\nv 0 1 0\\nf 1 2 3\\n')\n")
    with pytest.raises(WeightsUnavailable, match="zero123-xl.ckpt"):
        MettaOfficialMethod(repo=str(repo), python=sys.executable)
    z = repo / "pretrained" / "zero123"
    z.mkdir(parents=True)
    (z / "zero123-xl.ckpt").write_bytes(b"fake")
    (z / "sd-objaverse-finetune-c_concat-256.yaml").write_text("fake: 1\n")
    m = MettaOfficialMethod(repo=str(repo), python=sys.executable)
    rec = m.reconstruct(view, tmp_path / "work")
    assert rec.mesh_path.endswith("official/dmtet_mesh/mesh.obj")
    assert "--lambda_mesh_laplacian" in rec.meta["argv"] and rec.meta["ckpt"].endswith("zero123-xl.ckpt")
    with pytest.raises(InputError, match="main.py"):
        MettaOfficialMethod(repo=str(tmp_path))


def test_a_surface_turned_to_foam_fails_with_a_reason(sphere_item, tmp_path, monkeypatch):
    """More faces than max_face_growth x the first iteration's and FOAM_FRACTION of the tets: the item
    fails ('surface exploded') instead of exporting foam; 0 turns the guard off."""
    from svrbench.methods.metta import adapt

    _, view, _ = sphere_item
    monkeypatch.setattr(adapt, "FOAM_FRACTION", 0.0)
    with pytest.raises(MethodFailed, match=r"surface exploded at iteration 0 \(\d+ faces, 1\.0x"):
        _run(view, tmp_path / "a", export_obj=False, overrides={"optim.max_face_growth": 0.5})
    rec = _run(view, tmp_path / "b", export_obj=False, overrides={"optim.max_face_growth": 0.0})
    _finite_result(rec)


def test_foam_restarts_the_adaptation_with_a_smaller_step(sphere_item, tmp_path, monkeypatch):
    """A surface that turns to foam at iteration 12 restarts the adaptation from iteration 0 with a
    smaller geometry step. With the step unchanged (factor 1) the replay is exact: the nets, camera,
    optimisers and the prior's random stream are restored, so the result equals a run that never
    foamed; with foam_retries 0 the item fails as before."""
    from svrbench.methods.metta import adapt

    mesh, view, gt = sphere_item
    orig = adapt.Scene.surface
    calls = {"n": 0, "at": None}

    def surface(self):
        sdf, v, f = orig(self)
        calls["n"] += 1
        if calls["n"] == calls["at"]:
            f = f.repeat(40, 1) if calls["kind"] == "foam" else f[:0]  # 40x the faces: foam; none: lost
        return sdf, v, f

    real_adapt = adapt.adapt

    def counting_adapt(*a, **kw):  # counts the surfaces of the adaptation loop only
        calls["n"] = 0
        return real_adapt(*a, **kw)

    monkeypatch.setattr(adapt.Scene, "surface", surface)
    monkeypatch.setattr(adapt, "adapt", counting_adapt)
    ov = {"optim.iterations": 16, "optim.time_budget_s": 0.0}

    def run(name, foam_at, kind="foam", **more):
        calls["at"], calls["kind"] = foam_at, kind
        return _run(view, tmp_path / name, "metta-views-oracle", gt=gt, export_obj=False, overrides={**ov, **more})

    clean = run("clean", None)
    assert clean.meta["foam_restarts"] == [] and clean.meta["steps"] == 16
    exact = run("exact", 13, **{"optim.foam_lr_factor": 1.0})  # the 13th surface is iteration 12's
    assert exact.meta["foam_restarts"] == [{"iteration": 12, "faces": exact.meta["foam_restarts"][0]["faces"],
                                            "reason": "foam", "geo_lr": clean.meta["config"]["optim"]["geo_lr"]}]
    assert exact.meta["iterations"] == 16 and exact.meta["steps"] == 16 + 12
    import trimesh

    a, b = (trimesh.load(r.mesh_path, force="mesh") for r in (clean, exact))
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)
    assert [t["iteration"] for t in exact.meta["trace"]] == [t["iteration"] for t in clean.meta["trace"]]
    assert [t.label for t in exact.trace] == [t.label for t in clean.trace]  # each snapshot once
    assert exact.camera.elevation == clean.camera.elevation
    smaller = run("smaller", 13)
    rec = smaller.meta["foam_restarts"][0]
    assert rec["geo_lr"] == pytest.approx(0.3 * clean.meta["config"]["optim"]["geo_lr"])
    _finite_result(smaller)
    with pytest.raises(MethodFailed, match=r"surface exploded at iteration 12 \(\d+ faces, [\d.]+x the first"):
        run("off", 13, **{"optim.foam_retries": 0})
    # a surface lost after a step (the SDF's sign the same everywhere) restarts the same way
    lost = run("lost", 13, "lost", **{"optim.foam_lr_factor": 1.0})
    assert [(r["iteration"], r["faces"], r["reason"]) for r in lost.meta["foam_restarts"]] == [(12, 0, "lost")]
    assert np.array_equal(trimesh.load(lost.mesh_path, force="mesh").vertices, a.vertices)
    with pytest.raises(MethodFailed, match=r"surface lost at iteration 12 \(the SDF has no zero crossing"):
        run("lost-off", 13, "lost", **{"optim.foam_retries": 0})


@pytest.mark.parametrize("factor", [1.0, 0.1])
def test_geometry_head_takes_its_own_step(factor):
    """Issue 28's foam cause: Adam moves every weight of the geometry head (the MLP every grid vertex
    shares) by about the step whatever its gradient, shifting the SDF everywhere. With
    ``optim.geo_head_lr_factor`` the head's first step is that factor of the hash table's (Adam's first
    step is exactly the learning rate per entry), and 1 keeps the single official step."""
    import trimesh

    from svrbench.methods.metta.adapt import adapt, build_scene
    from svrbench.methods.metta.config import apply_overrides, load_hparams
    from svrbench.methods.metta.fit import fit_sdf
    from svrbench.methods.metta.vcam import VirtualCamera

    lr = 0.05
    cfg = apply_overrides(load_hparams("cpu"), {**TINY, "optim.iterations": 1, "optim.geo_lr_no_prior": lr,
                                               "optim.geo_head_lr_factor": factor, "optim.weight_decay": 0.0,
                                               "optim.geo_schedule": 1.0})
    scene = build_scene(cfg, VirtualCamera(20.0, 30.0, 3.0, 45.0))
    m = trimesh.creation.icosphere(2, radius=0.6)
    fit_sdf(scene.geometry, scene.grid.vertices, np.asarray(m.vertices), np.asarray(m.faces), 30, 1e-2, 4096, 500, 0)
    head0 = [p.detach().clone() for p in scene.geometry.head.parameters()]
    table0 = scene.geometry.encoding.embeddings.detach().clone()
    ref = torch.zeros(32, 32)
    ref[8:24, 8:24] = 1.0
    adapt(scene, torch.ones(32, 32, 3) * 0.5, ref, "srgb", None, cfg)
    head_step = max(float((p.detach() - q).abs().max()) for p, q in zip(scene.geometry.head.parameters(), head0))
    table_step = float((scene.geometry.encoding.embeddings.detach() - table0).abs().max())
    assert table_step == pytest.approx(lr, rel=1e-3)
    assert head_step == pytest.approx(lr * factor, rel=1e-3)


class _SilentPrior:
    """A prior that looks at nothing (zero loss): only whether there is one."""

    def views(self, vc, n, generator=None):
        return None

    def loss(self, render_fn, ref, cams, step):
        return torch.zeros(())


@pytest.mark.parametrize("no_prior_lr, prior", [(None, None), (0.02, None), (0.02, _SilentPrior())])
def test_without_a_prior_the_geometry_takes_the_no_prior_step(no_prior_lr, prior):
    """``optim.geo_lr_no_prior`` is the geometry's step when no prior looks at the shape (absent: ``geo_lr``);
    with a prior it is ``geo_lr``. Adam's first step moves a hash-table entry by exactly the learning rate, so
    the step taken says which."""
    import trimesh

    from svrbench.methods.metta.adapt import adapt, build_scene
    from svrbench.methods.metta.config import apply_overrides, load_hparams
    from svrbench.methods.metta.fit import fit_sdf
    from svrbench.methods.metta.vcam import VirtualCamera

    ov = {**TINY, "optim.iterations": 1, "optim.geo_lr": 0.05, "optim.weight_decay": 0.0, "optim.geo_schedule": 1.0,
          "optim.geo_head_lr_factor": 1.0}
    cfg = load_hparams("cpu")
    cfg["optim"].pop("geo_lr_no_prior", None)
    cfg = apply_overrides(cfg, ov if no_prior_lr is None else {**ov, "optim.geo_lr_no_prior": no_prior_lr})
    scene = build_scene(cfg, VirtualCamera(20.0, 30.0, 3.0, 45.0))
    m = trimesh.creation.icosphere(2, radius=0.6)
    fit_sdf(scene.geometry, scene.grid.vertices, np.asarray(m.vertices), np.asarray(m.faces), 30, 1e-2, 4096, 500, 0)
    table0 = scene.geometry.encoding.embeddings.detach().clone()
    ref = torch.zeros(32, 32)
    ref[8:24, 8:24] = 1.0
    adapt(scene, torch.ones(32, 32, 3) * 0.5, ref, "srgb", prior, cfg)
    step = float((scene.geometry.encoding.embeddings.detach() - table0).abs().max())
    assert step == pytest.approx(0.05 if no_prior_lr is None or prior is not None else no_prior_lr, rel=1e-3)

