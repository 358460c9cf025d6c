"""The MeTTA methods: stage-1 init -> SDF fit (Eq. 2) -> radius pre-optimisation -> (views prior, svrbench:
the frame scaled to hold the views' visual hull, ``grid.hull_bound``, and the SDF fitted again) -> joint
optimisation of shape, PBR texture and camera -> UV-textured export (GLB + OBJ/MTL).

Method ids say which prior ran (the init is named in ``meta["init"]`` and the description):

- ``metta``: the real Zero123-XL SDS prior (checkpoint from a user path; absent -> WeightsUnavailable);
- ``metta-views-oracle`` / ``metta-views-degraded``: supervision from GT renders at the sampled
  novel poses (exact / with controlled inconsistency), a stand-in for the diffusion prior; needs the GT;
- ``metta-noprior``: reference-view losses and regularisers only.

Options (all TOML-able): ``preset`` (the hyper-parameter set, ``config.load_hparams``: "cpu" | "official" |
a path), ``init`` (an init kind of
:mod:`.init` or a registered method id) with ``init_options`` (table), ``prior_options`` (table),
``overrides`` ({"section.key": value}), shortcuts ``iterations``, ``tet_res``, ``render_res``,
``time_budget_s``, ``device`` ("auto" | "cpu" | "cuda"), ``export_obj`` (bool), ``threads`` (torch
CPU threads; on a shared 2-core machine 1 thread was ~10x faster than 2, OpenMP spin contention).
The output mesh (``mesh/mesh.glb``) is in the world frame of the view's camera, at its distance: the
adaptation learns the camera's radius together with the shape (stage 1 and the joint stage), and only their
ratio is fixed by the image, so the export scales the mesh about the camera target by r_view / r_learned
(``meta["metric_scale"]``; every projection through the learned camera is unchanged). ``Reconstruction.camera``
is the learned camera at the view's radius (the pose the exported mesh is seen from), ``meta["camera"]`` the
learned one as optimised. ``meta`` also records per object: the
init (source, viewpoint), the fit (MSE, sign agreement), stage-1 radius, the frame (``frame``: the views' hull
reach in the init's frame, or None, and the factor the frame was scaled by), iterations run, seconds
per iteration, loss trace, wall time per stage (``timings``) and peak memory (RSS, MB, over this task where
the platform can reset the mark: ``peak_rss_scope`` "task", else "process").
"""

from __future__ import annotations

import time
from functools import partial
from pathlib import Path
from typing import Mapping

import numpy as np

from svrbench.bench.core.errors import InputError

from . import priors
from ..base import MethodContext, MethodInfo, Reconstruction, TraceStep
from .config import apply_overrides, load_hparams
from .export import export_textured
from .init import make_init
from .silhouette import hull_reach
from .spec import VERSION
from svrbench.bench.core.camera import Camera
from svrbench.bench.core.errors import MethodFailed
from svrbench.bench.core.keys import versioned
from svrbench.bench.core.memory import peak_rss_mb, reset_peak
from svrbench.bench.core.timing import Stopwatch
from svrbench.methods._output import write_mesh_glb

VARIANTS = {  # id -> (prior name, prior options, needs GT)
    "metta": ("zero123", {}, False),
    "metta-views-oracle": ("views", {"mode": "oracle"}, True),
    "metta-views-degraded": ("views", {"mode": "degraded"}, True),
    "metta-noprior": ("none", {}, False),
}


def settings_version(cfg: Mapping, init) -> str:
    """``VERSION+<12 hex>``: a digest of the resolved hyper-parameter set (after overrides; not its path or
    description) and, for a method init, of that method's own version, so an edited hyper-parameter set or
    retrained init weights change every cache key of the run."""
    settings = {k: ({kk: vv for kk, vv in v.items() if kk not in ("source", "description")} if k == "meta" else v)
                for k, v in cfg.items()}
    return versioned(VERSION, settings, getattr(init, "version", None))


class MettaMethod:
    """See the module docstring."""

    def __init__(self, id: str = "metta-noprior", preset: str = "cpu", init: str = "hull1v",
                 init_options: Mapping[str, object] | None = None, prior_options: Mapping[str, object] | None = None,
                 overrides: Mapping[str, object] | None = None, iterations: int | None = None,
                 tet_res: int | None = None, render_res: int | None = None, time_budget_s: float | None = None,
                 device: str = "auto", export_obj: bool = True, threads: int | None = None):
        if id not in VARIANTS:
            raise InputError("method metta", f"unknown MeTTA variant {id!r}; one of {', '.join(VARIANTS)}")
        self.id = id
        self.prior_name, base_opts, self.prior_needs_gt = VARIANTS[id]
        self.prior_options = {**base_opts, **dict(prior_options or {})}
        ov = dict(overrides or {})
        for key, v in (("optim.iterations", iterations), ("grid.resolution", tet_res),
                       ("optim.render_res", render_res), ("optim.time_budget_s", time_budget_s)):
            if v is not None:
                ov[key] = v
        self.hparams_name = str(preset)
        self.cfg = apply_overrides(load_hparams(self.hparams_name), ov, where=f"method {id!r}")
        self.init_name = str(init)
        self.init = make_init(self.init_name, **dict(init_options or {}))
        if device not in ("auto", "cpu", "cuda"):
            raise InputError(f"method {id!r}", f"device must be auto, cpu or cuda, got {device!r}")
        self.device, self.export_obj = device, bool(export_obj)
        if threads is not None and not (int(threads) == threads and 1 <= int(threads) <= 64):
            raise InputError(f"method {id!r}", f"threads must be an integer in 1..64, got {threads!r}")
        self.threads = None if threads is None else int(threads)

    def info(self) -> MethodInfo:
        needs = ("mask", "camera") + (("gt_mesh",) if self.prior_needs_gt or self.init.needs_gt else ())
        gpu = 1 if self.cfg["meta"].get("device") == "cuda" else 0
        return MethodInfo(id=self.id, version=settings_version(self.cfg, self.init), needs=needs, output_frame="y-up",
                          resources={"gpu": gpu, "ram_gb": 4 if not gpu else 48},
                          description=f"MeTTA test-time adaptation, prior={self.prior_name}, init={self.init_name}, "
                                      f"preset={self.hparams_name}")

    # --- pieces ----------------------------------------------------------------------------------
    def _device(self) -> str:
        import torch

        if self.device == "auto":
            return "cuda" if torch.cuda.is_available() else "cpu"
        return self.device

    def _prior(self, view, ctx: MethodContext, device):
        """The prior object (``priors``/``zero123`` interface) or None for ``none``.

        ``views``: a bank of GT renders (the project rasteriser, unlit albedo) at One-2-3-45's relative
        poses around the *true* reference camera, at the render size (``prior_options.poses``: ``source``,
        its 32 source views (the default), or ``stage1``, its 8 stage-1 views); ``degraded`` adds pose jitter, colour
        shift, blur and erosion (``prior_options``: pose_jitter_deg (3), color_shift (0.1), blur_px (1.0),
        erode_px (1.0), seed; w_rgb, w_mask (1, 1)).
        ``zero123``: ``prior_options["path"]`` = the diffusers-layout checkpoint folder."""
        if self.prior_name == "none":
            return None
        opts = dict(self.prior_options)
        if self.prior_name == "zero123":
            from svrbench.bench.core.errors import WeightsUnavailable

            from .zero123 import Zero123SDS

            path = opts.pop("path", None)
            if not path:
                raise WeightsUnavailable("<zero123 path>", f"{self.id}: set prior_options.path to a Zero123-XL "
                                         "checkpoint folder (diffusers layout); nothing is downloaded")
            return Zero123SDS.from_path(path, device=device, **opts)

        if not ctx.gt_path:
            raise MethodFailed(f"{self.id}: the views prior needs the GT mesh (context.gt_path is not set)")
        kind = opts.pop("mode")
        w = {k: float(opts.pop(k)) for k in ("w_rgb", "w_mask") if k in opts}
        try:
            d_elev, d_azim = priors.default_deltas(float(view.camera.elevation), opts.pop("poses", priors.DEFAULT_POSES))
        except ValueError as e:
            raise InputError(f"method {self.id!r}", f"prior_options: {e}") from None
        deg = None
        if kind == "degraded":
            d = {"pose_jitter_deg": 3.0, "color_shift": 0.1, "blur_px": 1.0, "erode_px": 1.0, "seed": int(ctx.seed)}
            d.update({k: opts.pop(k) for k in list(opts) if k in d})
            deg = priors.Degradation(**d)
        if opts:
            raise InputError(f"method {self.id!r}", f"unknown prior_options {sorted(opts)}")
        size = int(self.cfg["optim"]["render_res"])
        bank = priors.gt_view_bank(priors.raster_view_fn(ctx.gt_path, ctx.gt_frame), view.camera.resized(size),
                                   d_elev, d_azim, deg)
        return priors.ViewsPrior(bank, kind, **w)

    # --- the method --------------------------------------------------------------------------------
    def reconstruct(self, view, workdir: Path, context: MethodContext | None = None) -> Reconstruction:
        import torch

        from .adapt import adapt, load_reference, pre_optimise_radius
        from .fit import OFFICIAL_EXTENT, normalisation

        ctx = context or MethodContext()
        workdir = Path(workdir)
        workdir.mkdir(parents=True, exist_ok=True)
        sw, t_start, per_task = Stopwatch(), time.perf_counter(), reset_peak()
        rss0 = peak_rss_mb()
        if view is None or view.camera is None:
            raise MethodFailed(f"{self.id}: needs the reference camera (view.camera is None)")
        if int(view.camera.width) != int(view.camera.height):
            raise MethodFailed(f"{self.id}: the reference view is {view.camera.width}x{view.camera.height}; "
                               "the adaptation renders square images only")
        dev = self._device()
        if self.threads is not None:
            torch.set_num_threads(self.threads)
        torch.manual_seed(int(ctx.seed))
        cfg = self.cfg

        init = self.init.predict(view, workdir, ctx)
        sw.lap("init")
        norm = normalisation(init.vertices)
        target_n, vcam, scene, fit = _fitted_scene(cfg, init, view, norm, dev, int(ctx.seed))
        sw.lap("fit")
        ref_rgb, ref_mask = load_reference(view, cfg["optim"]["render_res"], dev)
        full_mask = torch.as_tensor(np.asarray(view.mask, np.float32), device=dev)
        radius_pre = pre_optimise_radius(scene, full_mask, cfg, init.viewpoint)
        sw.lap("radius_pre")
        prior = self._prior(view, ctx, dev)
        sw.lap("prior")
        frame = {"hull_reach": None, "rescaled": 1.0}
        bound = float(cfg["grid"].get("hull_bound", 0.0))
        if bound > 0 and isinstance(prior, priors.ViewsPrior):
            frame["hull_reach"] = reach = hull_reach(*prior.silhouettes(priors.Reference(ref_rgb, ref_mask, vcam)),
                                                     half=2.0 * scene.grid.grid.bound)
            if reach > bound:  # the views' hull leaves the lattice's room: the same scene, the frame scaled by 1/s
                s = frame["rescaled"] = reach / bound
                stage1 = (float(vcam.elevation.detach()), float(vcam.azimuth.detach()), float(vcam.radius.detach()) / s)
                norm = normalisation(init.vertices, extent=OFFICIAL_EXTENT / s)
                target_n, vcam, scene, fit = _fitted_scene(cfg, init, view, norm, dev, int(ctx.seed), stage1)
                sw.lap("reframe")

        trace_dir = workdir / "trace"
        snapshots: dict[int, TraceStep] = {}  # by iteration: a foam restart writes them again

        r_view_n = float(view.camera.radius) * norm.scale  # the given camera's distance, normalised units

        def to_world(v_n):
            """Normalised -> world, at the given camera's distance: scaled about the camera target by
            r_view / r_learned, which keeps every projection through the learned camera (module doc)."""
            s = r_view_n / float(vcam.radius.detach())
            return norm.to_world(target_n + s * (np.asarray(v_n, np.float64) - target_n))

        def snapshot(it, v_n, faces):
            p = write_mesh_glb(trace_dir / f"iter_{it:05d}.glb", to_world(v_n), faces)
            snapshots[it] = TraceStep(str(p), time.perf_counter() - t_start, f"iter {it}")
            return str(p)

        cam0 = {"elevation": float(vcam.elevation.detach()), "azimuth": float(vcam.azimuth.detach()),
                "radius": float(vcam.radius.detach()) / norm.scale}
        res = adapt(scene, ref_rgb, ref_mask, getattr(view, "color_space", "srgb"), prior, cfg, snapshot,
                    torch.Generator().manual_seed(int(ctx.seed)), t_start)
        sw.lap("adapt")
        steps = [snapshots[t.iteration] for t in res.trace if t.iteration in snapshots]
        e = cfg["export"]
        if self.export_obj:
            files = export_textured(res.verts, res.faces, scene.texture.texture_at, workdir / "mesh", to_world,
                                    e["tex_res"], e["pad"])
            mesh_path = files["glb"]
        else:
            mesh_path, files = str(write_mesh_glb(workdir / "mesh" / "mesh.glb", to_world(res.verts),
                                                  res.faces)), {}
        sw.lap("export")
        el, az = float(vcam.elevation.detach()), float(vcam.azimuth.detach()) % 360.0
        r_n = float(vcam.radius.detach())
        cam = Camera(el, az, float(view.camera.radius), float(view.camera.fov_deg), int(view.camera.width),
                     int(view.camera.height), tuple(float(t) for t in init.target))
        timings = sw.timings()
        meta = {
            "variant": self.id, "prior": self.prior_name, "prior_options": {k: v for k, v in self.prior_options.items()},
            "init": self.init_name, "init_source": init.source, "init_meta": dict(init.meta),
            "init_viewpoint": init.viewpoint,
            "init_camera": cam0, "camera": {"elevation": el, "azimuth": az, "radius": r_n / norm.scale},
            "metric_scale": r_view_n / r_n,
            "preset": self.hparams_name, "config": cfg, "device": dev,
            "normalisation": {"origin": norm.origin.tolist(), "scale": norm.scale}, "frame": frame,
            "fit": {"mse": fit.mse, "sign_agreement": fit.sign_agreement, "steps": fit.steps},
            "radius_pre": radius_pre, "iterations": res.iterations, "stopped": res.stopped,
            "skipped_steps": res.skipped_steps, "sec_per_iter": res.sec_per_iter, "steps": res.steps,
            "foam_restarts": res.restarts,
            "trace": [{"iteration": t.iteration, "elapsed_s": t.elapsed_s, "losses": t.losses, "weights": t.weights,
                       "camera": {**t.camera, "radius": t.camera["radius"] / norm.scale}, "mesh_path": t.mesh_path}
                      for t in res.trace],
            "faces": int(len(res.faces)), "files": files,
            "peak_rss_mb": peak_rss_mb(), "peak_rss_mb_at_start": rss0,
            "peak_rss_scope": "task" if per_task else "process",
        }
        if dev == "cuda":
            meta["peak_cuda_mb"] = torch.cuda.max_memory_allocated() / 2**20
        return Reconstruction(mesh_path=mesh_path, frame="y-up", timings=timings, camera=cam, trace=tuple(steps),
                              meta=meta)


def _fitted_scene(cfg: dict, init, view, norm, device: str, seed: int, camera: tuple | None = None):
    """The tet scene in the normalised frame ``norm`` with the init's SDF fitted on its lattice, and the
    reference camera at the init's viewpoint or at ``camera`` = (elevation deg, azimuth deg, radius in
    ``norm``'s units). Returns (camera target in ``norm``'s units (3,), camera, scene, fit)."""
    from .adapt import build_scene
    from .fit import fit_sdf
    from .vcam import VirtualCamera

    target_n = norm.to_norm(np.asarray(init.target)).reshape(3)
    el, az, r = camera or (init.elevation, init.azimuth, init.radius * norm.scale)
    vcam = VirtualCamera(el, az, r, float(view.camera.fov_deg), tuple(float(t) for t in target_n))
    scene = build_scene(cfg, vcam, device, seed)
    f = cfg["fit"]
    fit = fit_sdf(scene.geometry, scene.grid.vertices, norm.to_norm(init.vertices), init.faces, f["steps"],
                  f["lr"], f["batch"], f["surface_points"], seed)
    return target_n, vcam, scene, fit


metta = partial(MettaMethod, id="metta")
metta_views_oracle = partial(MettaMethod, id="metta-views-oracle")
metta_views_degraded = partial(MettaMethod, id="metta-views-degraded")
metta_noprior = partial(MettaMethod, id="metta-noprior")
