"""MeTTA's test-time adaptation: SDF fit, radius pre-optimisation, joint optimisation.

All of it runs in the normalised object space of :mod:`.fit` (init mesh longest side 1.8 about
its bbox centre; the camera target and radius mapped by the same similarity). Per iteration:
geometry net at the tet vertices -> marching tets -> render the reference view at the learnable
camera (texture net at the visible surface points, GGX shading, white background) -> L_photo,
L_mask, prior(render_fn, ...), SDF edge BCE, Laplacian -> AdamW steps for geometry, texture and
camera (official groups and learning rates; gradient norm clipped per group).

Guards (the item fails with :class:`MethodFailed` and a reason instead of crashing or writing NaN):
a loss term that is not finite skips that step; ``max_bad_steps`` consecutive ones fail the item
(naming the term); non-finite parameters after a step fail it; a surface not seen by the reference
camera fails it ("surface lost"). An extracted surface with no faces after a step (the SDF's sign
the same everywhere: once, at the first step, on a coarse views grid, session 18), or one with more than
``max_face_growth`` times the first iteration's faces and more than :data:`FOAM_FRACTION` of the grid's
tets (foam: the SDF's sign changes in most tets; seen with the degraded-views prior on 3 of 29
synthetic objects, 100-196k faces on the 32 grid) restarts the adaptation up to
``foam_retries`` times (svrbench, not official): the nets, the camera, the optimisers and the
prior's random state go back to where iteration 0 found them and the geometry step is multiplied by
``foam_lr_factor``. (Going back only 10-20 iterations was tried: the surface kept growing floaters
at the smaller step.) A run that never loses its surface or turns to foam is unchanged. Past the retries
the item fails ("surface lost" / "surface exploded"); ``restarts`` names each one's reason.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np
import torch

from .config import encoding
from .dmtet import GridTensors, laplacian_loss, marching_tets, sdf_edge_reg
from .hashgrid import GeometryNet, TextureNet
from .losses import LossWeights, assemble, mask_l1, photo_l1
from .silhouette import lattice_silhouette_loss
from .tets import tet_grid
from svrbench.bench.core.errors import MethodFailed
from svrbench.bench.core.progress import Progress

FOAM_FRACTION = 0.3  # faces per tet above which a surface is foam (the largest sane one seen, a mug: 0.26)


def srgb_to_linear(x: torch.Tensor) -> torch.Tensor:
    x = x.clamp(0.0, 1.0)
    return torch.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def srgb(x: torch.Tensor) -> torch.Tensor:
    """Linear -> sRGB (differentiable; clamped to [0,1])."""
    x = x.clamp(0.0, 1.0)
    return torch.where(x <= 0.0031308, 12.92 * x, 1.055 * x.clamp_min(1e-8) ** (1 / 2.4) - 0.055)


@dataclass
class Scene:
    """The learnable state: geometry/texture nets, the grid tensors, the virtual camera."""

    grid: GridTensors
    geometry: GeometryNet
    texture: TextureNet
    vcam: torch.nn.Module
    light: object = None

    def surface(self):
        """(sdf (N,), verts (K,3), faces (F,3)) of the current geometry."""
        sdf, deform = self.geometry(self.grid.vertices)
        verts, faces = marching_tets(self.grid.vertices + deform, sdf, self.grid)
        return sdf, verts, faces

    def render_linear(self, verts, faces, cam, size: int):
        """(premultiplied linear rgb (H,W,3), soft coverage (H,W), raster)."""
        from .render import rasterize
        from .shading import DEFAULT_LIGHT, shade

        r = rasterize(verts, faces, cam, size)
        tex = {k: torch.zeros((size, size) + ((3,) if k in ("kd", "normal_pert") else ()), dtype=verts.dtype,
                              device=verts.device) for k in ("kd", "roughness", "metallic", "normal_pert")}
        tex["normal_pert"][..., 2] = 1.0
        if bool(r.valid.any()):
            t = self.texture.texture_at(r.pos[r.valid])
            for k in tex:
                tex[k] = _scatter(tex[k], r.valid, t[k])
        rgb = shade(r, tex, None, self.light if self.light is not None else DEFAULT_LIGHT)
        return rgb, r.mask, r

    def render(self, verts, faces, cam, size: int, color_space: str = "srgb"):
        """{"rgb": (H,W,3) on white in ``color_space``, "mask": (H,W) soft coverage, "raster"}."""
        from .shading import composite

        rgb, mask, r = self.render_linear(verts, faces, cam, size)
        rgb = composite(rgb, mask, (1.0, 1.0, 1.0))
        if color_space == "srgb":
            rgb = srgb(rgb)
        return {"rgb": rgb, "mask": mask, "raster": r}


def _scatter(base: torch.Tensor, valid: torch.Tensor, vals: torch.Tensor) -> torch.Tensor:
    out = base.clone()
    out[valid] = vals.to(base.dtype)
    return out


def build_scene(cfg: dict, vcam, device="cpu", seed: int = 0) -> Scene:
    torch.manual_seed(seed)
    g = tet_grid(cfg["grid"]["resolution"], cfg["grid"]["scale"])
    gt = GridTensors(g, device)
    bound = g.bound
    geo_c, tex_c = cfg["geometry"], cfg["texture"]
    geo = GeometryNet(bound, geo_c["max_deform"], encoding(geo_c), geo_c["hidden"], geo_c["layers"], device).to(device)
    tex = TextureNet(bound, encoding(tex_c), tex_c["hidden"], tex_c["layers"], device).to(device)
    return Scene(gt, geo, tex, vcam.to(device))


@dataclass
class TraceRow:
    iteration: int
    elapsed_s: float
    losses: dict
    weights: dict
    camera: dict
    mesh_path: str = ""


@dataclass
class AdaptResult:
    verts: np.ndarray
    faces: np.ndarray
    trace: list = field(default_factory=list)
    iterations: int = 0
    stopped: str = "completed"
    skipped_steps: int = 0
    radius_pre: dict = field(default_factory=dict)
    sec_per_iter: float = 0.0
    restarts: list = field(default_factory=list)  # one dict per foam restart (iteration, faces, the new geometry step)
    steps: int = 0  # optimisation steps taken, the ones before a restart included


def _save(modules: dict, generator) -> dict:
    """A copy of the modules' and optimisers' state dicts and the generator's state."""
    state = {k: copy.deepcopy(m.state_dict()) for k, m in modules.items()}
    if generator is not None:
        state["generator"] = generator.get_state()
    return state


def _restore(state: dict, modules: dict, generator) -> None:
    for k, m in modules.items():
        m.load_state_dict(state[k])
    if generator is not None:
        generator.set_state(state["generator"])


def pre_optimise_radius(scene: Scene, ref_mask: torch.Tensor, cfg: dict, viewpoint: str = "given") -> dict:
    """Stage 1 (official ``train_cam.py``): radius (and, with ``camera.pre_lr_deg`` > 0, elevation and
    azimuth: the official ``optim_location`` branch), L1 mask loss, geometry frozen. The angles are learned
    for every init (``camera.pre_angles = "always"``, the default) or only where the init's ``viewpoint`` is
    ``"estimated"`` (``"estimated"``: a given camera is trusted; stage 1 would otherwise turn a correct camera
    toward a wrong init shape's silhouette, 15.6 degrees on average on the base model's inits of 14 GSO objects,
    docs/experiments/metta.md). The result says whether they were (``angles``)."""
    from .render import rasterize
    from .vcam import optimise_radius

    c = cfg["camera"]
    if c["pre_iters"] == 0:
        return {"radius": float(scene.vcam.radius.detach()), "iters": 0, "losses": [], "angles": False}
    with torch.no_grad():
        _, verts, faces = scene.surface()
    if faces.shape[0] == 0:
        raise MethodFailed("metta: the fitted SDF has no zero crossing (surface lost before stage 1)")
    res = c["pre_res"]
    target = torch.nn.functional.interpolate(ref_mask[None, None].float(), size=(res, res), mode="area")[0, 0]
    angles = c.get("pre_angles", "always") == "always" or viewpoint == "estimated"
    out = optimise_radius(scene.vcam, lambda cam: rasterize(verts, faces, cam, res).mask, (target > 0.5).float(),
                          iters=c["pre_iters"], lr=c["pre_lr"], window=c["pre_window"],
                          angle_lr=float(c.get("pre_lr_deg", 0.0)) if angles else 0.0)
    if not all(math.isfinite(out.get(k, 0.0)) for k in ("radius", "elevation", "azimuth")):
        raise MethodFailed("metta: the camera pre-optimisation diverged (non-finite radius or angle)")
    return {k: out[k] for k in ("radius", "elevation", "azimuth") if k in out} | {
        "iters": out["iters"], "first_loss": out["losses"][0], "last_loss": out["losses"][-1],
        "angles": "elevation" in out}


def adapt(scene: Scene, ref_rgb: torch.Tensor, ref_mask: torch.Tensor, color_space: str, prior,
          cfg: dict, snapshot: Callable[[int, np.ndarray, np.ndarray], str] | None = None,
          generator: torch.Generator | None = None, t_origin: float | None = None,
          probe: Callable[[int, dict, dict, tuple], None] | None = None) -> AdaptResult:
    """Stage 2, the joint optimisation (module docstring). ``ref_rgb`` (H,W,3) and ``ref_mask``
    (H,W) at ``optim.render_res``; ``snapshot(it, verts_n, faces)`` writes a trace mesh, returns its path.
    ``optim.time_budget_s`` (0 = none) is counted from ``t_origin`` (``time.perf_counter()`` at the
    method's start; default: now), so the whole object, not only this loop, stays within it.
    ``probe(it, terms, weights, (sdf, verts, faces))`` (diagnostics, ``bench/perf``): called each
    iteration before the backward pass with the unweighted loss tensors (their graphs alive) and weights."""
    o, c = cfg["optim"], cfg["camera"]
    w = LossWeights.from_mapping(cfg["losses"])
    from .priors import ViewsPrior

    hull = isinstance(prior, ViewsPrior)  # the GT-views stand-in: its own weight on top, its masks on the lattice
    if hull:  # Zero123's SDS keeps prior and has no masks
        w = replace(w, prior=w.prior * w.views_prior)
    # Without a prior only the reference view moves the geometry, and the full step lets its terms, which a
    # deformation can satisfy, overwrite the unobserved shape (``optim.geo_lr_no_prior``, svrbench, not official;
    # absent: ``geo_lr``): docs/experiments/metta.md, session 17.
    geo_lr = float(o.get("geo_lr_no_prior", o["geo_lr"])) if prior is None else float(o["geo_lr"])
    n_iter, size = int(o["iterations"]), int(o["render_res"])
    wd = o["weight_decay"]
    # The geometry head (the MLP shared by every grid vertex) may take a smaller step than the hash table
    # (``optim.geo_head_lr_factor``, svrbench, not official; 1 = one step for both, the official AdamW group):
    # Adam moves every head weight by about its step whatever the gradient, which shifts the SDF everywhere.
    head_f = float(o.get("geo_head_lr_factor", 1.0))
    opt_geo = torch.optim.AdamW([{"params": list(scene.geometry.encoding.parameters()), "scale": 1.0},
                                 {"params": list(scene.geometry.head.parameters()), "scale": head_f}],
                                lr=geo_lr, weight_decay=wd)
    for g in opt_geo.param_groups:
        g["lr"] = geo_lr * g["scale"]
    opt_tex = torch.optim.AdamW(scene.texture.parameters(), lr=o["tex_lr"], weight_decay=wd)
    vc = scene.vcam
    cam_groups = [{"params": [vc.elevation, vc.azimuth], "lr": c["lr_deg"]}]
    vc.elevation.requires_grad_(True)
    vc.azimuth.requires_grad_(True)
    vc.radius.requires_grad_(bool(c["learn_radius"]))
    if c["learn_radius"]:
        cam_groups.append({"params": [vc.radius], "lr": c["radius_lr"]})
    # No weight decay on the camera: AdamW's decay pulls angles in degrees toward 0 (0.01 x lr x 330 deg
    # per step at lr 0.1); the official decays radians at lr 1e-4, which is negligible.
    opt_cam = torch.optim.AdamW(cam_groups, weight_decay=0.0)
    drop_at = int(o["geo_schedule"] * n_iter)
    groups = [list(scene.geometry.parameters()), list(scene.texture.parameters()), [vc.elevation, vc.azimuth, vc.radius]]

    def render_fn(cams):  # the priors' interface: premultiplied linear colour and alpha, batched
        from .priors import Rendered

        _, v, f = current
        outs = [scene.render_linear(v, f, cam, size) for cam in cams]
        return Rendered(torch.stack([x[0] for x in outs]), torch.stack([x[1] for x in outs]))

    reference = None
    if prior is not None:
        from .priors import Reference

        lin = srgb_to_linear(ref_rgb) if color_space == "srgb" else ref_rgb
        reference = Reference(lin, ref_mask, vc)

    res = AdaptResult(np.zeros((0, 3)), np.zeros((0, 3), np.int64))
    t0, bad = time.perf_counter(), 0
    t_origin = t0 if t_origin is None else t_origin
    budget = float(o["time_budget_s"])

    growth, faces0 = float(o["max_face_growth"]), None
    retries, lr_factor, geo_scale = int(o["foam_retries"]), float(o["foam_lr_factor"]), 1.0
    modules = {"geometry": scene.geometry, "texture": scene.texture, "vcam": vc, "opt_geo": opt_geo,
               "opt_tex": opt_tex, "opt_cam": opt_cam}
    start = _save(modules, generator) if retries > 0 else None
    it, steps = 0, 0
    with Progress(n_iter, "metta adapt", unit="it", every=0) as bar:  # a bar on a TTY, else one line
        while it < n_iter:
            if it == drop_at:
                for g in opt_geo.param_groups:
                    g["lr"] = geo_lr * g["scale"] * geo_scale * o["geo_lr_drop"]
            current = scene.surface()
            sdf, verts, faces = current
            lost = faces.shape[0] == 0
            faces0 = faces0 or int(faces.shape[0])
            foam = growth > 0 and faces.shape[0] > max(growth * faces0, FOAM_FRACTION * scene.grid.tets.shape[0])
            if lost or foam:
                what = ("the SDF has no zero crossing in the grid" if lost else
                        f"{faces.shape[0]} faces, {faces.shape[0] / faces0:.1f}x the first iteration's {faces0}: "
                        "the SDF turned to foam")
                if len(res.restarts) >= retries or steps == 0:
                    tried = f"; after {len(res.restarts)} restarts with smaller steps" if res.restarts else ""
                    raise MethodFailed(f"metta: surface {'lost' if lost else 'exploded'} at iteration {it} "
                                       f"({what}{tried})")
                _restore(start, modules, generator)
                geo_scale *= lr_factor
                for g in opt_geo.param_groups:
                    g["lr"] = geo_lr * g["scale"] * geo_scale
                res.restarts.append({"iteration": it, "faces": int(faces.shape[0]), "reason": "lost" if lost else "foam",
                                     "geo_lr": float(opt_geo.param_groups[0]["lr"])})
                res.trace, it, bad = [], 0, 0
                continue
            out = scene.render(verts, faces, vc(), size, color_space)
            if not bool(out["raster"].valid.any()):
                raise MethodFailed(f"metta: surface lost at iteration {it} (nothing visible from the reference camera)")
            terms = {"photo": photo_l1(out["rgb"], ref_rgb), "mask": mask_l1(out["mask"], ref_mask),
                     "sdf": sdf_edge_reg(sdf, scene.grid.edges)}
            if w.laplacian_weight(it, n_iter) > 0:
                terms["laplacian"] = laplacian_loss(verts, faces, w.laplacian_kind)
            if hull and w.views_hull > 0:  # the views' masks on the SDF lattice (silhouette.py; svrbench)
                terms["hull"] = lattice_silhouette_loss(sdf, scene.grid.vertices, *prior.silhouettes(reference),
                                                        res=scene.grid.grid.resolution, margin=w.views_hull_margin,
                                                        fill=w.views_hull_fill)
            if prior is not None and w.prior > 0:
                cams = prior.views(vc, int(o["novel_views"]), generator)
                terms["prior"] = prior.loss(render_fn, reference, cams, it)
            total, vals, weights = assemble(terms, w, it, n_iter)
            for o_ in (opt_geo, opt_tex, opt_cam):
                o_.zero_grad(set_to_none=True)
            nonfinite = [k for k, v in vals.items() if not math.isfinite(v)]
            if nonfinite or not torch.isfinite(total):
                bad += 1
                res.skipped_steps += 1
                if bad >= int(o["max_bad_steps"]):
                    raise MethodFailed(f"metta: loss term(s) {', '.join(nonfinite) or 'total'} not finite for {bad} "
                                       f"consecutive iterations (last at iteration {it})")
                it, steps = it + 1, steps + 1
                bar.step(str(it), n=max(it - bar.done, 0))  # replayed iterations count once
                continue
            bad = 0
            if probe is not None:
                probe(it, terms, weights, current)
            total.backward()
            for g in groups:
                gs = [p for p in g if p.grad is not None]
                if gs:
                    for p in gs:  # a non-finite gradient entry is zeroed, as the official nan_to_num on SDS grads
                        torch.nan_to_num_(p.grad, nan=0.0, posinf=0.0, neginf=0.0)
                    torch.nn.utils.clip_grad_norm_(gs, o["grad_clip"])
            opt_geo.step()
            opt_tex.step()
            opt_cam.step()
            with torch.no_grad():
                vc.elevation.clamp_(-89.0, 89.0)
                vc.radius.clamp_(min=1e-2)
            if not all(bool(torch.isfinite(p).all()) for g in groups for p in g):
                raise MethodFailed(f"metta: parameters became non-finite at iteration {it}")
            elapsed = time.perf_counter() - t0
            over = budget > 0 and time.perf_counter() - t_origin > budget
            last = it == n_iter - 1 or over
            if it % max(int(o["trace_every"]), 1) == 0 or last:
                row = TraceRow(it, elapsed, vals, {k: float(v) for k, v in weights.items()},
                               {k: float(getattr(vc, k).detach()) for k in ("elevation", "azimuth", "radius")})
                if snapshot is not None:
                    row.mesh_path = snapshot(it, verts.detach().cpu().numpy(), faces.cpu().numpy())
                res.trace.append(row)
            it, steps = it + 1, steps + 1
            bar.step(str(it), n=max(it - bar.done, 0))
            if over and it < n_iter:
                res.stopped = f"time budget {budget:.0f} s reached after {it} iterations"
                break
    res.iterations, res.steps = it, steps
    res.sec_per_iter = (time.perf_counter() - t0) / max(steps, 1)
    with torch.no_grad():
        _, verts, faces = scene.surface()
    if faces.shape[0] == 0:
        raise MethodFailed("metta: surface lost after the last step (no zero crossing)")
    res.verts, res.faces = verts.cpu().numpy().astype(np.float64), faces.cpu().numpy()
    return res


def load_reference(view, size: int, device="cpu"):
    """(rgb (size,size,3), mask (size,size) float 0/1) of a View, area-resized; rgb as stored."""
    rgb = torch.as_tensor(np.asarray(view.rgb, np.float32), device=device).permute(2, 0, 1)[None]
    m = torch.as_tensor(np.asarray(view.mask, np.float32), device=device)[None, None]
    rgb = torch.nn.functional.interpolate(rgb, size=(size, size), mode="area")[0].permute(1, 2, 0)
    m = torch.nn.functional.interpolate(m, size=(size, size), mode="area")[0, 0]
    return rgb.contiguous(), (m > 0.5).float()


__all__ = ["Scene", "build_scene", "pre_optimise_radius", "adapt", "load_reference", "srgb", "AdaptResult"]
