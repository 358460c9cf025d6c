"""MeTTA's camera self-calibration, diagnosed (issue 28, item 1):
``.venv/bin/python bench/perf/metta_calibration.py {grad,profile,frozen,run} --item ID [--d DEG]``.

One object a process, the views-degraded prior, the ``gt-perturbed`` init (hull1v's mesh at the GT
camera, the camera's elevation and azimuth both moved by ``--d`` degrees), CPU preset, one torch thread:

- ``grad``: at the fitted init shape, the gradient of each weighted loss term (photo, mask, the views
  prior over all its bank views) with respect to (elevation, azimuth), analytic against a central finite
  difference (``--h`` degrees); ``toward_truth`` > 0 means a gradient step moves the camera toward the GT.
- ``profile``: each term along the line from the GT camera (t = 0) to the perturbed one (t = 1).
- ``frozen``: the adaptation with the camera frozen for ``--iters`` iterations: how far the reference
  terms fall by deforming the shape alone, and the camera gradient that is left.
- ``run``: the adaptation as configured (``--set`` overrides), per iteration the camera, its error and
  each term's camera gradient (the same per-term split as ``grad``), plus the geometry's face count.

Stage 1 runs as the method runs it: since session 16 the CPU preset calibrates the angles of an estimated viewpoint
(gt-perturbed is one), so ``grad``, ``profile`` and ``frozen`` start near the GT camera; ``--set camera.pre_lr_deg=0``
keeps the full perturbation for stage 2 (the session 11 diagnosis).

Prints one JSON object (and appends it to ``--out``).
"""

from __future__ import annotations

import argparse
import math
import sys
import tomllib
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit  # noqa: E402

TERMS = ("photo", "mask", "prior")


def setup(item: str, dataset: str, root, d: float, overrides: dict, variant="metta-views-degraded", init_mesh="hull1v"):
    """(scene, ref_rgb, ref_mask, prior, cfg, true (el, az), norm, view) as ``MettaMethod.reconstruct``
    builds them up to the joint optimisation."""
    import numpy as np
    import torch

    from svrbench.datasets import load_dataset
    from svrbench.methods.base import MethodContext
    from svrbench.methods.metta.adapt import build_scene, load_reference, pre_optimise_radius
    from svrbench.methods.metta.fit import fit_sdf, normalisation
    from svrbench.methods.metta.method import MettaMethod
    from svrbench.methods.metta.vcam import VirtualCamera

    ds = load_dataset(dataset, **({"root": root} if root else {}))
    it = {x.id: x for x in ds.items()}[item]
    view = ds.reference_view(it)
    m = MettaMethod(id=variant, preset="cpu", init="gt-perturbed", overrides=overrides,
                    init_options={"d_elev": d, "d_azim": d, "mesh": init_mesh})
    ctx = MethodContext(seed=0, gt_path=it.gt_path, gt_frame=it.gt_frame, options={"item_id": it.id})
    torch.manual_seed(0)
    cfg = m.cfg
    work = Path("/tmp/metta-calibration") / item
    init = m.init.predict(view, work, ctx)
    norm = normalisation(init.vertices)
    target_n = norm.to_norm(np.asarray(init.target)).reshape(3)
    vcam = VirtualCamera(init.elevation, init.azimuth, init.radius * norm.scale, float(view.camera.fov_deg),
                         tuple(float(t) for t in target_n))
    scene = build_scene(cfg, vcam, "cpu", 0)
    f = cfg["fit"]
    fit_sdf(scene.geometry, scene.grid.vertices, norm.to_norm(init.vertices), init.faces, f["steps"], f["lr"],
            f["batch"], f["surface_points"], 0)
    ref_rgb, ref_mask = load_reference(view, cfg["optim"]["render_res"], "cpu")
    pre_optimise_radius(scene, torch.as_tensor(np.asarray(view.mask, np.float32)), cfg, init.viewpoint)
    prior = m._prior(view, ctx, "cpu")
    return scene, ref_rgb, ref_mask, prior, cfg, (float(view.camera.elevation), float(view.camera.azimuth)), view


def term_values(scene, ref_rgb, ref_mask, prior, cfg, surface=None) -> dict:
    """Weighted photo, mask and prior (all bank views) at the scene's current camera (tensors)."""
    import torch

    from svrbench.methods.metta.losses import mask_l1, photo_l1
    from svrbench.methods.metta.priors import NovelViews, Rendered

    size = int(cfg["optim"]["render_res"])
    w = cfg["losses"]
    if surface is None:
        with torch.no_grad():
            _, verts, faces = scene.surface()
    else:
        _, verts, faces = surface
    vc = scene.vcam
    out = scene.render(verts, faces, vc(), size, "srgb")
    vals = {"photo": w["photo"] * photo_l1(out["rgb"], ref_rgb), "mask": w["mask"] * mask_l1(out["mask"], ref_mask)}
    if prior is not None:
        bank = prior.bank
        cams = NovelViews.at(vc, bank.d_elev, bank.d_azim, list(range(len(bank.d_elev))))

        def render_fn(cs):
            outs = [scene.render_linear(verts, faces, c, size) for c in cs]
            return Rendered(torch.stack([x[0] for x in outs]), torch.stack([x[1] for x in outs]))

        vals["prior"] = w["prior"] * prior.loss(render_fn, None, cams, 0)
    return vals


def camera_grads(vals: dict, vc) -> dict:
    """{term: [d/d elevation, d/d azimuth]} (per degree) of each tensor in ``vals``."""
    import torch

    out = {}
    for k, v in vals.items():
        g = torch.autograd.grad(v, [vc.elevation, vc.azimuth], retain_graph=True, allow_unused=True)
        out[k] = [0.0 if x is None else float(x) for x in g]
    return out


def toward(grad, cam, true) -> float:
    """Cosine between the descent direction -grad and the direction to the GT camera (el, az)."""
    to = [true[0] - cam[0], ((true[1] - cam[1] + 180) % 360) - 180]
    dot = -(grad[0] * to[0] + grad[1] * to[1])
    n = math.hypot(*grad) * math.hypot(*to)
    return dot / n if n > 0 else 0.0


def view_error(cam, true) -> float:
    return math.hypot(cam[0] - true[0], ((cam[1] - true[1] + 180) % 360) - 180)


def cmd_grad(a, s):
    import torch

    scene, ref_rgb, ref_mask, prior, cfg, true, _ = s
    vc = scene.vcam
    cam = [float(vc.elevation), float(vc.azimuth)]
    g = camera_grads(term_values(scene, ref_rgb, ref_mask, prior, cfg), vc)
    fd = {}
    for k in TERMS:
        fd[k] = []
    for i, p in enumerate((vc.elevation, vc.azimuth)):
        vals = []
        for sgn in (1, -1):
            with torch.no_grad():
                p.add_(sgn * a.h)
                vals.append({k: float(v) for k, v in term_values(scene, ref_rgb, ref_mask, prior, cfg).items()})
                p.sub_(sgn * a.h)
        for k in vals[0]:
            fd[k].append((vals[0][k] - vals[1][k]) / (2 * a.h))
    return {"camera": cam, "true": list(true), "analytic": g, "finite_difference": {k: v for k, v in fd.items() if v},
            "toward_truth": {k: toward(v, cam, true) for k, v in g.items()},
            "toward_truth_fd": {k: toward(v, cam, true) for k, v in fd.items() if v}}


def cmd_profile(a, s):
    import torch

    scene, ref_rgb, ref_mask, prior, cfg, true, _ = s
    vc = scene.vcam
    e0, a0 = float(vc.elevation), float(vc.azimuth)
    rows = []
    for t in (-0.5, -0.25, 0.0, 0.25, 0.5, 0.75, 1.0, 1.25):
        with torch.no_grad():
            vc.elevation.fill_(true[0] + t * (e0 - true[0]))
            vc.azimuth.fill_(true[1] + t * (a0 - true[1]))
            rows.append({"t": t, **{k: round(float(v), 5) for k, v in
                                    term_values(scene, ref_rgb, ref_mask, prior, cfg).items()}})
    return {"profile": rows}


def _traced_run(a, s, lr_deg=None):
    import torch

    from svrbench.methods.metta.adapt import adapt

    scene, ref_rgb, ref_mask, prior, cfg, true, _ = s
    if lr_deg is not None:
        cfg["camera"]["lr_deg"] = lr_deg
    vc = scene.vcam
    rows = []

    def probe(it, terms, weights, current):
        sdf, verts, faces = current
        wt = {k: weights[k] * v for k, v in terms.items() if k in TERMS and weights.get(k, 0) > 0}
        g = camera_grads(wt, vc) if it % a.every == 0 else {}
        cam = [float(vc.elevation), float(vc.azimuth)]
        rows.append({"it": it, "camera": [round(c, 3) for c in cam], "error": round(view_error(cam, true), 3),
                     "terms": {k: round(float(v), 5) for k, v in wt.items()}, "faces": int(faces.shape[0]),
                     "grads": {k: [round(x, 5) for x in v] for k, v in g.items()},
                     "toward": {k: round(toward(v, cam, true), 3) for k, v in g.items()}})

    res = adapt(scene, ref_rgb, ref_mask, "srgb", prior, cfg, None, torch.Generator().manual_seed(0), probe=probe)
    cam = [float(vc.elevation), float(vc.azimuth)]
    return {"rows": rows, "final_camera": cam, "final_error": view_error(cam, true), "iterations": res.iterations,
            "restarts": res.restarts}


def cmd_frozen(a, s):
    out = _traced_run(a, s, lr_deg=0.0)
    scene, ref_rgb, ref_mask, prior, cfg, true, _ = s
    import torch

    vc = scene.vcam
    g = camera_grads(term_values(scene, ref_rgb, ref_mask, prior, cfg), vc)
    with torch.no_grad():  # the adapted shape seen from the GT camera
        e, az = float(vc.elevation), float(vc.azimuth)
        vc.elevation.fill_(true[0])
        vc.azimuth.fill_(true[1])
        at_true = {k: float(v) for k, v in term_values(scene, ref_rgb, ref_mask, prior, cfg).items()}
        vc.elevation.fill_(e)
        vc.azimuth.fill_(az)
    out["after"] = {"grads": g, "toward": {k: toward(v, [e, az], true) for k, v in g.items()},
                    "terms_at_true_camera": at_true}
    return out


def main(argv=None) -> int:
    import torch

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("grad", "profile", "frozen", "run"))
    ap.add_argument("--item", required=True)
    ap.add_argument("--dataset", default="synthetic")
    ap.add_argument("--root", default=None)
    ap.add_argument("--d", type=float, default=10.0, help="perturbation of elevation and azimuth, degrees")
    ap.add_argument("--h", type=float, default=0.25, help="finite-difference step, degrees")
    ap.add_argument("--iters", type=int, default=None, help="optim.iterations")
    ap.add_argument("--every", type=int, default=1, help="per-term camera gradients every N iterations (frozen, run)")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    overrides = {k: tomllib.loads(f"v = {v}")["v"] for k, _, v in (x.partition("=") for x in a.set)}
    overrides.setdefault("optim.time_budget_s", 0.0)
    if a.iters:
        overrides["optim.iterations"] = a.iters
    s = setup(a.item, a.dataset, a.root, a.d, overrides)
    out = {"what": a.what, "item": a.item, "d": a.d, "overrides": overrides,
           **{"grad": cmd_grad, "profile": cmd_profile, "frozen": cmd_frozen, "run": _traced_run}[a.what](a, s)}
    emit(out, a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
