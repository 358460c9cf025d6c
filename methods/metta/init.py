"""Stage 1 of MeTTA: an initial mesh and viewpoint (elevation, azimuth, radius) for one view.

Every initialiser returns an :class:`InitialPrediction` in the world (canonical) frame of the
view's camera: vertices (V,3), faces (F,3), elevation/azimuth in degrees (the project's Camera
convention: elevation above the XZ plane, azimuth about +Y from +Z toward +X), radius in world
units, and the look-at target. Kinds (``make_init(name, **options)``):

- ``ellipsoid``: the silhouette-fitted ellipsoid (``methods/ellipsoid.py``); ``viewpoint`` =
  ``"camera"`` (the view's angles, the paper's no-initial-mesh ablation, Fig. 4) or
  ``"canonical"`` (elevation 0, azimuth 0: the official ``--abla_viewpoint``).
- ``hull1v``: the single-view silhouette hull (``methods/hull1v.py``) at the view's camera.
- ``precomputed``: ``<root>/<item_id>.{glb,obj,ply}`` plus ``<root>/<item_id>.json`` holding
  ``elevation_deg``, ``azimuth_deg`` and optionally ``radius``; or, with ``annotation`` = the
  official repo's ``annotation.json`` (angles in radians; its ``-angle`` view matrices put a
  positive elevation above the object, read here as ``elevation_deg = deg(elevation)``,
  ``azimuth_deg = deg(azimuth)``; that azimuth sign is inferred, not verified on data).
- ``gt-perturbed``: the GT viewpoint (the view's camera, which is the GT one for dataset items)
  plus ``d_elev``/``d_azim`` degrees and a relative ``d_radius``; the mesh from ``mesh`` =
  ``hull1v`` (default, built at the *unperturbed* camera), ``ellipsoid`` or ``gt`` (the GT mesh,
  via ``context.gt_path``). For the Table 1 experiment.
- ``method``: any registered method id (``svrbench.methods.registry``), e.g. the learned base
  model ``occnet-procedural-ours``; its mesh (loaded in its declared frame) and its predicted
  ``meta["elevation_deg"]`` / ``meta["azimuth_deg"]`` when present, else the view's angles.

Each prediction says whether its viewpoint is the view's camera (``viewpoint = "given"``: ellipsoid at the
camera, hull1v, a method without predicted angles) or an estimate (``"estimated"``: the canonical ellipsoid,
precomputed, gt-perturbed, a method's predicted angles); stage 1 learns the angles of an estimated one
(``camera.pre_angles``, :func:`svrbench.methods.metta.adapt.pre_optimise_radius`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Mapping, Protocol

import numpy as np

from svrbench.bench.core.errors import InputError

from ..hull1v import carve
from ..registry import default_registry
from svrbench.bench.core.errors import MethodFailed
from svrbench.bench.core.meshio import load_mesh
from svrbench.methods._silhouette import check_view, fit_ellipsoid

KINDS = ("ellipsoid", "hull1v", "precomputed", "gt-perturbed", "method")


@dataclass(frozen=True)
class InitialPrediction:
    """Initial mesh (world frame) and viewpoint (degrees, world units); ``source`` names what made it;
    ``viewpoint``: ``"given"`` (the view's camera angles) or ``"estimated"`` (predicted, read from a file,
    perturbed or assumed: what stage 1's angle calibration is for, ``camera.pre_angles``)."""

    vertices: np.ndarray
    faces: np.ndarray
    elevation: float
    azimuth: float
    radius: float
    target: tuple[float, float, float] = (0.0, 0.0, 0.0)
    source: str = ""
    meta: Mapping[str, object] = field(default_factory=dict)
    viewpoint: str = "given"


class Initialiser(Protocol):
    name: str
    needs_gt: bool

    def predict(self, view, workdir: Path, context) -> InitialPrediction: ...


def _camera(view, who: str):
    return check_view(view, who)


def _pred(v, f, cam, source, elevation=None, azimuth=None, radius=None, viewpoint="given", **meta) -> InitialPrediction:
    v, f = np.asarray(v, np.float64), np.asarray(f, np.int64)
    if len(f) == 0 or len(v) == 0:
        raise MethodFailed(f"metta init {source}: the initial mesh is empty")
    return InitialPrediction(v, f, float(cam.elevation if elevation is None else elevation),
                             float(cam.azimuth if azimuth is None else azimuth),
                             float(cam.radius if radius is None else radius), tuple(cam.target), source, meta,
                             viewpoint)


class EllipsoidInit:
    name, needs_gt = "ellipsoid", False

    def __init__(self, viewpoint: str = "camera", subdivisions: int = 3):
        if viewpoint not in ("camera", "canonical"):
            raise InputError("metta init 'ellipsoid'", f"viewpoint must be camera or canonical, got {viewpoint!r}")
        self.viewpoint, self.subdivisions = viewpoint, int(subdivisions)

    def predict(self, view, workdir, context) -> InitialPrediction:
        import trimesh

        mask, cam = _camera(view, "metta init ellipsoid")
        fit = fit_ellipsoid(mask, cam)
        s = trimesh.creation.icosphere(subdivisions=self.subdivisions)
        v = (np.asarray(s.vertices) * fit.semi) @ fit.axes.T + fit.centre
        el, az = (0.0, 0.0) if self.viewpoint == "canonical" else (None, None)
        return _pred(v, s.faces, cam, f"ellipsoid(viewpoint={self.viewpoint})", el, az,
                     viewpoint="estimated" if self.viewpoint == "canonical" else "given")


class Hull1vInit:
    name, needs_gt = "hull1v", False

    def __init__(self, profile: str = "round", resolution: int = 64, smooth: float = 0.7):
        self.profile, self.resolution, self.smooth = profile, int(resolution), float(smooth)

    def predict(self, view, workdir, context) -> InitialPrediction:
        mask, cam = _camera(view, "metta init hull1v")
        v, f = carve(mask, cam, self.profile, self.resolution, self.smooth)
        return _pred(v, f, cam, f"hull1v(profile={self.profile})")


def _load(path, frame: str = "y-up"):
    m = load_mesh(str(path), frame)
    return np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64)


class PrecomputedInit:
    name, needs_gt = "precomputed", False

    def __init__(self, root: str | None = None, frame: str = "y-up", annotation: str | None = None):
        if not root:
            raise InputError("metta init 'precomputed'", "needs init_root=<folder with <item_id>.{glb,obj,ply} + .json>")
        self.root, self.frame = Path(root), frame
        self.annotation = None
        if annotation:
            try:
                cats = json.loads(Path(annotation).read_text())
                self.annotation = {str(i["id"]): i for c in cats for i in c["instances"]}
            except (OSError, ValueError, KeyError, TypeError) as e:
                raise InputError(annotation, f"not an official MeTTA annotation.json: {e}") from None

    def predict(self, view, workdir, context) -> InitialPrediction:
        _, cam = _camera(view, "metta init precomputed")
        item = str((context.options or {}).get("item_id", "")) if context is not None else ""
        if self.annotation is not None:
            if item not in self.annotation:
                raise MethodFailed(f"metta init precomputed: item {item!r} is not in the annotation file")
            inst = self.annotation[item]
            v, f = _load(self.root / inst["mesh"], self.frame)
            return _pred(v, f, cam, "precomputed(official annotation)", np.degrees(float(inst["elevation"])),
                         np.degrees(float(inst["azimuth"])), None, viewpoint="estimated",
                         mesh=str(self.root / inst["mesh"]))
        mesh = next((self.root / f"{item}{s}" for s in (".glb", ".obj", ".ply") if (self.root / f"{item}{s}").is_file()),
                    None)
        side = self.root / f"{item}.json"
        if mesh is None or not side.is_file():
            raise MethodFailed(f"metta init precomputed: {self.root} lacks {item}.{{glb,obj,ply}} or {item}.json")
        try:
            d = json.loads(side.read_text())
            el, az, r = float(d["elevation_deg"]), float(d["azimuth_deg"]), d.get("radius")
        except (ValueError, KeyError, TypeError) as e:
            raise InputError(side, f"needs elevation_deg and azimuth_deg (numbers): {e}") from None
        v, f = _load(mesh, self.frame)
        return _pred(v, f, cam, "precomputed", el, az, None if r is None else float(r), viewpoint="estimated",
                     mesh=str(mesh))


class GtPerturbedInit:
    name = "gt-perturbed"

    def __init__(self, d_elev: float = 0.0, d_azim: float = 0.0, d_radius: float = 0.0, mesh: str = "hull1v"):
        if mesh not in ("hull1v", "ellipsoid", "gt"):
            raise InputError("metta init 'gt-perturbed'", f"mesh must be hull1v, ellipsoid or gt, got {mesh!r}")
        self.d = (float(d_elev), float(d_azim), float(d_radius))
        self.mesh = mesh
        self.needs_gt = mesh == "gt"

    def predict(self, view, workdir, context) -> InitialPrediction:
        _, cam = _camera(view, "metta init gt-perturbed")
        if self.mesh == "gt":
            if context is None or not context.gt_path:
                raise MethodFailed("metta init gt-perturbed: mesh='gt' needs the GT mesh (context.gt_path)")
            v, f = _load(context.gt_path, context.gt_frame)
        else:
            base = (Hull1vInit() if self.mesh == "hull1v" else EllipsoidInit()).predict(view, workdir, context)
            v, f = base.vertices, base.faces
        de, da, dr = self.d
        el = float(np.clip(cam.elevation + de, -89.0, 89.0))
        return _pred(v, f, cam, f"gt-perturbed(mesh={self.mesh}, d_elev={de}, d_azim={da}, d_radius={dr})",
                     el, cam.azimuth + da, cam.radius * (1.0 + dr), viewpoint="estimated", perturbation_deg=[de, da],
                     d_radius=dr)


class MethodInit:
    name = "method"

    def __init__(self, method_id: str = "", method_options: Mapping[str, object] | None = None):
        if not method_id:
            raise InputError("metta init 'method'", "needs init_method=<a registered method id>")

        self.method_id, self.options = str(method_id), dict(method_options or {})
        default_registry().entry(self.method_id)  # unknown id -> InputError now, not per item
        self.needs_gt = False
        self._method = None

    def method(self):
        """The init method, built on first use and kept (its version and its prediction share one build)."""
        if self._method is None:
            from ..registry import get_method

            self._method = get_method(self.method_id, **self.options)
        return self._method

    @property
    def version(self) -> str:
        """The init method's ``MethodInfo.version``."""
        return str(self.method().info().version)

    def predict(self, view, workdir, context) -> InitialPrediction:
        _, cam = _camera(view, f"metta init {self.method_id}")
        m = self.method()
        if "gt_mesh" in m.info().needs:
            raise MethodFailed(f"metta init: method {self.method_id!r} needs the GT mesh; not allowed as an init")
        wd = Path(workdir) / "init"
        wd.mkdir(parents=True, exist_ok=True)
        ctx = context if context is None else replace(context, gt_path=None)
        rec = m.reconstruct(view, wd, ctx)
        v, f = _load(rec.mesh_path, rec.frame)
        meta = dict(rec.meta or {})
        el, az = meta.get("elevation_deg"), meta.get("azimuth_deg")
        return _pred(v, f, cam, f"method({self.method_id})", None if el is None else float(el),
                     None if az is None else float(az), None, viewpoint="estimated" if el is not None else "given",
                     viewpoint_from="prediction" if el is not None else "view camera")


def make_init(name: str, **options) -> Initialiser:
    """The initialiser ``name`` (one of :data:`KINDS`, or any other registered method id, which
    means ``method`` with that id) built with ``options``."""
    table = {"ellipsoid": EllipsoidInit, "hull1v": Hull1vInit, "precomputed": PrecomputedInit,
             "gt-perturbed": GtPerturbedInit, "method": MethodInit}
    if name not in table:
        return MethodInit(method_id=name, method_options=options or None)
    try:
        return table[name](**options)
    except TypeError as e:
        raise InputError(f"metta init {name!r}", f"bad options {sorted(options)}: {e}") from None
