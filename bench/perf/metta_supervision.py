"""What keeps MeTTA below its own supervision (issue 28, item 3): ``.venv/bin/python bench/perf/metta_supervision.py
ceiling|trace --item ID [--dataset gso --root DIR] [...]``.

``ceiling``: can MeTTA's representation hold a shape as good as the hull at all? For the GT, the
``one2345-oracle`` hull and the hull of MeTTA's own supervision (the 8 views-prior bank masks and the reference
mask, at the render size and, for comparison, at the view's size), in MeTTA's normalised object space (the
base-model init's similarity, ``fit.normalisation``): the exact signed distance at the tet-grid vertices of
``--grids`` extracted by MeTTA's marching tets (no net, no deformation), and, at the preset's grid, the geometry
net fitted to it by ``fit.fit_sdf`` (the preset's steps, and ``--fit-steps-long``); each mesh scored with
``one2345_approx`` (F@0.05, CD-L1) and ``onet`` (CD-L1, F@0.01, F@0.05 added, volume IoU). Also the share of the
mesh outside the grid's bound.

``trace``: one adaptation (default ``metta-views-oracle``, base-model init, CPU preset, time budget off) with, per
iteration, every weighted loss term, the drawn prior view's losses, the camera and the faces; every ``--every``
iterations the prior's loss on all bank views and the reference view (no gradient); the same losses of the GT and
of the ``one2345-oracle`` hull rendered by MeTTA's rasteriser at the bank's cameras (the floor and the hull's
level; mask only for the hull, which has no texture); the anytime-trace meshes scored with ``one2345_approx`` and
their distance from the iteration-0 surface (symmetric mean nearest-vertex distance, in grid spacings); the
distance of the iteration-0 and the final surface to the hull and the GT (surface samples, in MeTTA's frame after
stage 1). ``--set SECTION.KEY=VALUE`` overrides the preset. (Session 13's ``--aa-fix`` patched the antialiasing fault at run
time; MeTTA version 3 ships that fix, so the option is gone.)

Prints one JSON object (and appends it to ``--out``).
"""

from __future__ import annotations

import argparse
import sys
import time
import tomllib
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit  # noqa: E402


def _protocols():
    from svrbench.bench.eval.protocol import PROTOCOL_DIR, parse_protocol  # type: ignore[attr-defined]

    out = {}
    for name in ("one2345_approx", "onet"):
        data = tomllib.loads((Path(PROTOCOL_DIR) / f"{name}.toml").read_text())
        if name == "onet":  # F@0.05 added beside ConvONet's thresholds (the others unchanged)
            data["metrics"]["fscore_thresholds"] = [0.01, 0.05]
        out[name] = parse_protocol(data, f"metta supervision {name}")
    return out


def _assignments(pairs) -> dict:
    """``["KEY=VALUE", ...]`` -> {KEY: VALUE parsed as a TOML value}."""
    return {k: tomllib.loads(f"v = {v}")["v"] for k, _, v in (x.partition("=") for x in pairs)}


def _score(path, item, protocols, which=("one2345_approx", "onet")) -> dict:
    from svrbench.bench.eval.geometry import evaluate_files

    out = {}
    for name in which:
        m = evaluate_files(path, item.gt_path, protocols[name], "y-up", item.gt_frame).metrics
        r = {"f005": round(float(m["fscore"][repr(0.05)]), 2), "cd_l1": round(float(m["chamfer_l1"]), 5)}
        if name == "onet":  # percent, as every fscore
            r.update(f001=round(float(m["fscore"][repr(0.01)]), 2), iou=round(float(m["volume_iou"]), 4),
                     nc=round(float(m["normal_consistency"]), 4))
        out[name] = r
    return out


def _setup(a):
    from svrbench.datasets import load_dataset
    from svrbench.methods.base import MethodContext

    ds = load_dataset(a.dataset, **({"root": a.root} if a.root else {}))
    item = {x.id: x for x in ds.items()}[a.item]
    view = ds.reference_view(item)
    ctx = MethodContext(seed=0, gt_path=item.gt_path, gt_frame=item.gt_frame, options={"item_id": item.id})
    return item, view, ctx


def _hull_oracle(view, ctx, work: Path):
    from svrbench.bench.core.meshio import load_mesh
    from svrbench.methods.registry import get_method

    rec = get_method("one2345-oracle").reconstruct(view, work / "one2345-oracle", ctx)
    m = load_mesh(rec.mesh_path, "y-up")
    return rec.mesh_path, m.vertices, m.faces, rec.meta.get("elevation", {})


def _own_hull(view, ctx, size: int, work: Path, name: str):
    """The visual hull of MeTTA's own supervision: the views prior's bank masks (its default poses, the 32
    source views since session 20) and the reference mask,
    at the true camera resized to ``size`` (as ``MettaMethod._prior`` builds the bank)."""
    import numpy as np

    from svrbench.methods._output import write_mesh_glb
    from svrbench.methods.metta import priors
    from svrbench.methods.one2345.hull import visual_hull
    from svrbench.methods.one2345.poses import relative_camera

    cam = view.camera.resized(size)
    d_elev, d_azim = priors.default_deltas(float(view.camera.elevation))
    render = priors.raster_view_fn(ctx.gt_path, ctx.gt_frame)
    masks, cams = [], []
    for e, az in zip(d_elev, d_azim):
        c = relative_camera(cam, -e, az)
        masks.append(np.asarray(render(c)[1]) > 0.5)
        cams.append(c)
    masks.append(np.asarray(render(cam)[1]) > 0.5)
    cams.append(cam)
    v, f = visual_hull(masks, cams, 96)
    return str(write_mesh_glb(work / f"{name}.glb", v, f)), v, f


def cmd_ceiling(a) -> dict:
    import numpy as np
    import torch

    from svrbench.bench.core.meshio import load_mesh
    from svrbench.methods._output import write_mesh_glb
    from svrbench.methods.metta.adapt import build_scene
    from svrbench.methods.metta.config import apply_overrides, load_hparams
    from svrbench.methods.metta.dmtet import GridTensors, marching_tets
    from svrbench.methods.metta.fit import fit_sdf, normalisation, signed_distance
    from svrbench.methods.metta.init import make_init
    from svrbench.methods.metta.tets import tet_grid
    from svrbench.methods.metta.vcam import VirtualCamera

    item, view, ctx = _setup(a)
    work = Path(a.work) / "ceiling" / item.id
    work.mkdir(parents=True, exist_ok=True)
    prots = _protocols()
    cfg = load_hparams("cpu")
    init = make_init(a.init).predict(view, work, ctx)
    norm = normalisation(init.vertices)
    init_path = write_mesh_glb(work / "init.glb", init.vertices, init.faces)
    gt = load_mesh(item.gt_path, item.gt_frame)
    t0 = time.perf_counter()
    h_path, hv, hf, h_el = _hull_oracle(view, ctx, work)
    targets = {"gt": (item.gt_path, gt.vertices, gt.faces), "one2345-oracle": (h_path, hv, hf)}
    for size in (int(cfg["optim"]["render_res"]), int(view.camera.width)):
        targets[f"hull9@{size}"] = _own_hull(view, ctx, size, work, f"hull9_{size}")
    # MeTTA's frame after stage 1: the radius pre-optimisation fits the init's silhouette by moving the camera, so
    # the scene the views prior describes is the GT scaled about the camera target by k = r_stage1 / r_true
    from svrbench.methods.metta.adapt import pre_optimise_radius

    target_n = norm.to_norm(np.asarray(init.target)).reshape(3)
    r_true = float(init.radius) * norm.scale

    def new_scene(res):
        vcam = VirtualCamera(init.elevation, init.azimuth, r_true, float(view.camera.fov_deg),
                             tuple(float(t) for t in target_n))
        return build_scene(apply_overrides(cfg, {"grid.resolution": res}), vcam, "cpu", 0)

    s1 = new_scene(int(cfg["grid"]["resolution"]))
    fit_sdf(s1.geometry, s1.grid.vertices, norm.to_norm(init.vertices), init.faces, cfg["fit"]["steps"],
            cfg["fit"]["lr"], cfg["fit"]["batch"], cfg["fit"]["surface_points"], 0)
    pre = pre_optimise_radius(s1, torch.as_tensor(np.asarray(view.mask, np.float32)), cfg, init.viewpoint)
    k = float(pre["radius"]) / r_true
    frames = {"init": 1.0, "stage1": k}
    row: dict = {"item": item.id, "dataset": a.dataset, "init": a.init, "hull_elevation": h_el,
                 "true_elevation": float(view.camera.elevation), "init_scores": _score(init_path, item, prots),
                 "stage1_scale": round(k, 4), "targets": {}}
    bound = 0.5 * float(cfg["grid"]["scale"])
    for name, (path, v, f) in targets.items():
        r = {"mesh": _score(path, item, prots) if name != "gt" else None, "frames": {}}
        for fname, kk in frames.items():
            vn = target_n + kk * (norm.to_norm(v) - target_n)

            def world(x, kk=kk):
                return norm.to_world(target_n + (np.asarray(x, np.float64) - target_n) / kk)

            fr_row = {"extent": [round(float(x), 3) for x in (vn.max(0) - vn.min(0))],
                      "outside_bound": round(float((np.abs(vn) > bound).any(1).mean()), 4)}
            for res in a.grids:
                g = tet_grid(res, cfg["grid"]["scale"])
                gtens = GridTensors(g)
                sd = torch.as_tensor(signed_distance(vn, f, g.vertices), dtype=torch.float32)
                vv, ff = marching_tets(gtens.vertices, sd, gtens)
                p = write_mesh_glb(work / f"{name}_{fname}_exact_{res}.glb", world(vv.numpy()), ff.numpy())
                fr_row[f"exact_{res}"] = {"faces": int(len(ff)), **_score(p, item, prots)}
                if fname == "stage1" and (res == int(cfg["grid"]["resolution"]) or res in a.fit_grids):
                    for steps in sorted({int(cfg["fit"]["steps"]), a.fit_steps_long}):
                        scene = new_scene(res)
                        fr = fit_sdf(scene.geometry, scene.grid.vertices, vn, f, steps, cfg["fit"]["lr"],
                                     cfg["fit"]["batch"], cfg["fit"]["surface_points"], 0)
                        with torch.no_grad():
                            _, sv, sf = scene.surface()
                        p = write_mesh_glb(work / f"{name}_{fname}_net_{res}_{steps}.glb", world(sv.numpy()),
                                           sf.numpy())
                        fr_row[f"net_{res}_fit{steps}"] = {"faces": int(len(sf)), "fit_mse": fr.mse,
                                                          "sign_agreement": fr.sign_agreement,
                                                          **_score(p, item, prots)}
            r["frames"][fname] = fr_row
        row["targets"][name] = r
    row["seconds"] = round(time.perf_counter() - t0, 1)
    return row


def cmd_trace(a) -> dict:
    import numpy as np
    import torch
    from scipy.spatial import cKDTree

    from svrbench.bench.core.meshio import load_mesh
    from svrbench.methods.metta import adapt as adapt_mod
    from svrbench.methods.metta.method import MettaMethod
    from svrbench.methods.metta.render import rasterize
    from svrbench.methods.metta.shading import composite
    from svrbench.methods.metta.vcam import VirtualCamera

    item, view, ctx = _setup(a)
    work = Path(a.work) / "trace" / item.id / ("_".join(a.set + a.prior_option) or "preset")
    prots = _protocols()
    ov = {"optim.time_budget_s": 0.0, "optim.trace_every": a.score_every}
    ov.update(_assignments(a.set))
    po = _assignments(a.prior_option)
    m = MettaMethod(id=a.variant, preset="cpu", init=a.init, overrides=ov, prior_options=po, export_obj=False,
                    threads=1)
    h_path, hv, hf, _ = _hull_oracle(view, ctx, work)
    gt = load_mesh(item.gt_path, item.gt_frame)
    rows: list[dict] = []
    refs: dict = {}
    real_adapt = adapt_mod.adapt

    def all_views(verts, faces, vc, prior, ref_rgb, ref_mask, size, scene=None, radius=None):
        """L1 on every bank view and on the reference view: the mask as the loss sees it (soft, antialiased) and
        as pixel coverage ("hard": the one compared; the GT and hull levels are hard only, since MeTTA versions
        before 3 left [0, 1] when a contour reached the image border), and with
        a scene the photo term (composited on the bank's background)."""
        out = {"views_mask": [], "views_mask_hard": [], "views_rgb": []}
        bank = prior.bank
        base = vc if radius is None else VirtualCamera(float(vc.elevation), float(vc.azimuth), radius, vc.fov_deg,
                                                       tuple(float(t) for t in vc.target.tolist()))
        with torch.no_grad():
            for k in range(len(bank.rgb)):
                cam = base(float(bank.d_elev[k]), float(bank.d_azim[k]))
                if scene is not None:
                    rgb, mask, r = scene.render_linear(verts, faces, cam, size)
                    img = composite(rgb, mask, bank.background)
                    out["views_rgb"].append(round(float((img - prior.rgb[k]).abs().mean()), 5))
                    out["views_mask"].append(round(float((mask - prior.mask[k]).abs().mean()), 5))
                else:
                    r = rasterize(verts, faces, cam, size)
                out["views_mask_hard"].append(round(float((r.valid.float() - prior.mask[k]).abs().mean()), 5))
            r = rasterize(verts, faces, base(), size)
            out["ref_mask_hard"] = round(float((r.valid.float() - (ref_mask > 0.5).float()).abs().mean()), 5)
        for key in ("views_mask", "views_mask_hard", "views_rgb"):
            if out[key]:
                out[key + "_mean"] = round(float(np.mean(out[key])), 5)
            else:
                del out[key]
        return out

    def traced_adapt(scene, ref_rgb, ref_mask, color_space, prior, cfg, *args, **kw):
        size = int(cfg["optim"]["render_res"])
        vc = scene.vcam
        state = {}

        def probe(i, terms, weights, current):
            sdf, verts, faces = current
            if rows and i <= rows[-1]["it"] and rows[-1]["attempt"] == state.get("attempt", 0):
                state["attempt"] = state.get("attempt", 0) + 1  # a foam restart went back to iteration 0
            row = {"it": i, "attempt": state.get("attempt", 0), "faces": int(faces.shape[0]),
                   "w": {k: round(float(weights.get(k, 0.0)) * float(v.detach()), 6) for k, v in terms.items()},
                   "cam": [round(float(vc.elevation), 3), round(float(vc.azimuth), 3), round(float(vc.radius), 4)]}
            if prior is not None and prior.diagnostics:
                row["drawn"] = {k: round(v, 5) for k, v in prior.diagnostics.items()}
            if i % a.every == 0 or i == int(cfg["optim"]["iterations"]) - 1:
                row["all"] = all_views(verts.detach(), faces, vc, prior, ref_rgb, ref_mask, size, scene)
            rows.append(row)

        # the floor (GT) and the hull's level, at the *true* camera in normalised space (the bank's cameras)
        refs["levels"] = {}
        for name, (v, f) in {"gt": (gt.vertices, gt.faces), "one2345-oracle": (hv, hf)}.items():
            vn = torch.as_tensor(state_norm["norm"].to_norm(v), dtype=torch.float32)
            ff = torch.as_tensor(np.asarray(f, np.int64))
            refs["levels"][name] = all_views(vn, ff, vc, prior, ref_rgb, ref_mask, size, None,
                                             radius=float(view.camera.radius) * state_norm["norm"].scale)
        refs["target_n"] = [float(t) for t in vc.target.tolist()]
        refs["radius_true_norm"] = float(view.camera.radius) * state_norm["norm"].scale
        refs["radius_after_stage1"] = float(vc.radius)
        refs["spacing"] = float(scene.grid.grid.spacing)
        return real_adapt(scene, ref_rgb, ref_mask, color_space, prior, cfg, *args, probe=probe, **kw)

    # the normalisation MeTTA uses: capture it from fit_sdf's caller by wrapping normalisation
    from svrbench.methods.metta import fit as fit_mod

    state_norm: dict = {}
    real_norm = fit_mod.normalisation

    def cap_norm(v, *x, **k):
        n = real_norm(v, *x, **k)
        state_norm["norm"] = n
        return n

    fit_mod.normalisation = cap_norm
    adapt_mod.adapt = traced_adapt
    t0 = time.perf_counter()
    try:
        rec = m.reconstruct(view, work, ctx)
    finally:
        adapt_mod.adapt = real_adapt
        fit_mod.normalisation = real_norm
    wall = time.perf_counter() - t0
    norm = state_norm["norm"]
    spacing = refs["spacing"]
    scored = []
    v0 = None
    tn = np.asarray(refs["target_n"])
    radius_at = {row["mesh_path"]: row["camera"]["radius"] for row in rec.meta["trace"] if row.get("mesh_path")}

    def to_metta(v, radius_world):
        """An exported mesh (metric since MeTTA version 3: scaled about the target by r_view / r_learned) back in
        MeTTA's normalised frame at the learned radius."""
        return tn + (norm.to_norm(v) - tn) * (radius_world * norm.scale / refs["radius_true_norm"])

    for t in rec.trace:
        mm = load_mesh(t.mesh_path, "y-up")
        vn = to_metta(mm.vertices, radius_at[t.mesh_path])
        if v0 is None:
            v0 = vn
        d = 0.5 * (cKDTree(v0).query(vn)[0].mean() + cKDTree(vn).query(v0)[0].mean()) / spacing
        scored.append({"label": t.label, "elapsed_s": round(t.elapsed_s, 1), "moved_spacings": round(float(d), 3),
                       **_score(t.mesh_path, item, prots, ("one2345_approx",))})
    # how far the surface has to go and how far it went: symmetric mean distance of surface samples, in grid
    # spacings of MeTTA's frame (the GT and the hull scaled about the camera target by r_stage1 / r_true)
    import trimesh

    k = refs["radius_after_stage1"] / refs["radius_true_norm"]

    def samples(v, f, radius_world=None):
        x = to_metta(v, radius_world) if radius_world is not None else tn + k * (norm.to_norm(v) - tn)
        return trimesh.sample.sample_surface(trimesh.Trimesh(x, f, process=False), 20000, seed=0)[0]

    def dist(p, q):
        return round(float(0.5 * (cKDTree(q).query(p)[0].mean() + cKDTree(p).query(q)[0].mean()) / spacing), 3)

    m0 = load_mesh(rec.trace[0].mesh_path, "y-up")
    mf = load_mesh(rec.mesh_path, "y-up")
    p0 = samples(m0.vertices, m0.faces, radius_at[rec.trace[0].mesh_path])
    pf = samples(mf.vertices, mf.faces, rec.meta["camera"]["radius"])
    ph, pg = samples(hv, hf), samples(gt.vertices, gt.faces)
    refs["distance_spacings"] = {"init_to_hull": dist(p0, ph), "final_to_hull": dist(pf, ph),
                                 "init_to_gt": dist(p0, pg), "final_to_gt": dist(pf, pg), "hull_to_gt": dist(ph, pg)}
    out = {"item": item.id, "dataset": a.dataset, "variant": a.variant, "init": a.init, "overrides": ov,
           "prior_options": po, "wall_s": round(wall, 1), "iterations": rec.meta["iterations"],
           "foam_restarts": rec.meta["foam_restarts"],
           "peak_rss_mb": rec.meta["peak_rss_mb"], "radius_pre": rec.meta["radius_pre"],
           "gt_camera": [float(view.camera.elevation), float(view.camera.azimuth)],
           "final": _score(rec.mesh_path, item, prots), "hull": _score(h_path, item, prots), "refs": refs,
           "anytime": scored, "rows": rows}
    return out


def main(argv=None) -> int:
    import torch

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cmd", choices=("ceiling", "trace"))
    ap.add_argument("--item", required=True)
    ap.add_argument("--dataset", default="synthetic")
    ap.add_argument("--root", default=None)
    ap.add_argument("--init", default="occnet-procedural-ours")
    ap.add_argument("--variant", default="metta-views-oracle")
    ap.add_argument("--grids", type=lambda s: [int(x) for x in s.split(",")], default=[32, 48, 64])
    ap.add_argument("--fit-grids", type=lambda s: [int(x) for x in s.split(",")], default=[])
    ap.add_argument("--fit-steps-long", type=int, default=600)
    ap.add_argument("--every", type=int, default=10, help="trace: all-views losses every N iterations")
    ap.add_argument("--score-every", type=int, default=20, help="trace: anytime meshes every N iterations")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    ap.add_argument("--prior-option", action="append", default=[], metavar="KEY=VALUE",
                    help="trace: a prior option (e.g. w_rgb=0)")
    ap.add_argument("--work", default="/tmp/metta-supervision")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    emit(cmd_ceiling(a) if a.cmd == "ceiling" else cmd_trace(a), a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
