"""The method registry: ids -> lazily imported method factories.

Three sources, in the manner of NerfBaselines and lm-evaluation-harness:

- ``builtin``: the methods shipped here, registered as ``"module:attr"`` strings (listing them
  imports nothing beyond this module);
- ``entry-point``: third-party packages declaring ``[project.entry-points."svrbench.methods"]
  my-method = "my_pkg.svr:MyMethod"`` (read with :func:`importlib.metadata.entry_points`; the
  target is imported only by :func:`get_method`);
- ``config``: external commands declared in a run config (``[[methods]] id=..., command=[...]``),
  added with :func:`register_external`.

The ids live in one :class:`svrbench.bench.core.registry.Registry` (the project's one look-up rule):
an id registered twice raises :class:`InputError`; an unknown id raises :class:`InputError` with a
did-you-mean suggestion. A target ``"module:attr"`` names a class or factory called with the
method's options as keyword arguments; it must return an object with ``info()`` and
``reconstruct(view, workdir, context)``.
"""

from __future__ import annotations

import inspect
import re
from dataclasses import dataclass, field
from typing import Mapping

from svrbench.bench.core.errors import InputError
from svrbench.bench.core.registry import Registry as CoreRegistry, import_target


ENTRY_POINT_GROUP = "svrbench.methods"
SOURCES = ("builtin", "entry-point", "config")
_ID_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]*$")

# id -> (target, one-line description). Nothing here is imported until get_method().
BUILTINS: dict[str, tuple[str, str]] = {
    "oracle": ("svrbench.methods.oracle:OracleMethod",
               "the GT mesh, optionally transformed / noised / decimated (validates alignment and metrics)"),
    "ellipsoid": ("svrbench.methods.ellipsoid:EllipsoidMethod",
                  "ellipsoid fitted to the reference silhouette and camera (MeTTA's no-initial-mesh ablation)"),
    "hull1v": ("svrbench.methods.hull1v:Hull1VMethod",
               "single-view silhouette cone carved by an inflation depth prior (lower-bound baseline)"),
    "one2345-oracle": ("svrbench.methods.one2345.method:One2345OracleMethod",
                       "One-2-3-45's poses and elevation estimator on GT views, visual-hull reconstruction (stand-in)"),
    "occnet-procedural-ours": ("svrbench.methods.learned.onnx_method:ProceduralOccNet",
                               "ours, not a paper's model: CNN -> 32^3 occupancy trained on procedural shapes (ONNX)"),
    "onnx": ("svrbench.methods.learned.onnx_method:OnnxMethod",
             "any ONNX image-to-3D model declared by a TOML spec (crop, normalisation, grid/points output)"),
    "precomputed": ("svrbench.methods.precomputed:PrecomputedMethod",
                    "reads <root>/<item_id>.{glb,obj,ply} made elsewhere"),
    "external": ("svrbench.methods.external:ExternalMethod",
                 "runs a command template (argv list) that writes a mesh"),
    "metta": ("svrbench.methods.metta.method:metta",
              "MeTTA test-time adaptation with the Zero123-XL SDS prior (checkpoint from a user path)"),
    "metta-views-oracle": ("svrbench.methods.metta.method:metta_views_oracle",
                           "MeTTA with GT renders at the novel poses as the prior (oracle stand-in)"),
    "metta-views-degraded": ("svrbench.methods.metta.method:metta_views_degraded",
                             "MeTTA with degraded GT renders as the prior (stand-in for a diffusion model)"),
    "metta-noprior": ("svrbench.methods.metta.method:metta_noprior",
                      "MeTTA with reference-view losses and regularisers only (no prior)"),
    "metta-official": ("svrbench.methods.metta.official:MettaOfficialMethod",
                       "the official MeTTA main.py as an external command (checkpoints checked first)"),
    "imported": ("svrbench.methods.imported:ImportedMethod",
                 "outputs of a preset's method made elsewhere (svrbench import), with the preset's frame"),
}


def preset_builtins() -> dict[str, tuple[str, str]]:
    """The method presets (``methods/presets/*.toml``) as builtin entries ``id -> (target, description)``;
    a preset whose id is already a builtin (its ``adapter``) is not added twice. TOML is read, nothing
    imported; an invalid preset is listed with its error (building it raises that error)."""
    from svrbench.methods.preset_spec import load_preset, preset_ids

    out = {}
    for pid in preset_ids():
        if pid in BUILTINS:
            continue
        try:
            p = load_preset(pid)
            desc = f"preset: {p.name} (official code{'' if p.runnable else '; import only'})"
        except InputError as e:
            desc = f"INVALID preset: {e}"
        out[pid] = (f"svrbench.methods.preset_method:PRESETS.{pid}", desc)
    return out


@dataclass(frozen=True)
class MethodEntry:
    """One registered method. ``target``: ``"module:attr"`` (or ``"external:<argv0>"`` for config
    commands); ``source``: builtin | entry-point | config; ``spec``: the config dict of an external."""

    id: str
    target: str
    source: str
    description: str = ""
    spec: Mapping[str, object] = field(default_factory=dict)


def _describe(e: MethodEntry) -> str:
    return f"{e.source} ({e.target})"


class Registry:
    """The methods' :class:`~svrbench.bench.core.registry.Registry` of :class:`MethodEntry` keyed by id,
    with id/target checks, config externals and building. Entry points are read once, on first use."""

    def __init__(self, builtins: Mapping[str, tuple[str, str]] | None = None, entry_points: bool = True):
        self._reg: CoreRegistry[MethodEntry] = CoreRegistry("method", describe=_describe)
        for mid, (target, desc) in (({**BUILTINS, **preset_builtins()}) if builtins is None else builtins).items():
            self.register(mid, target, "builtin", desc)
        if entry_points:
            self._reg.add_entry_points(ENTRY_POINT_GROUP, self._from_entry_point)

    # --- registration ------------------------------------------------------------------------
    @staticmethod
    def _entry(id: str, target: str, source: str, description: str = "",
               spec: Mapping[str, object] | None = None) -> MethodEntry:
        if not isinstance(id, str) or not _ID_RE.match(id):
            raise InputError("method registry", f"bad method id {id!r}: use letters, digits, '_', '-', '.'")
        if source not in SOURCES:
            raise InputError("method registry", f"unknown source {source!r}; one of {', '.join(SOURCES)}")
        if source != "config" and (not isinstance(target, str) or ":" not in target):
            raise InputError(f"method {id!r}", f"target {target!r} must be 'module:attr'")
        return MethodEntry(id, target, source, description, dict(spec or {}))

    def register(self, id: str, target: str, source: str = "builtin", description: str = "",
                 spec: Mapping[str, object] | None = None) -> MethodEntry:
        entry = self._entry(id, target, source, description, spec)
        self._reg.register(id, entry)
        return entry

    def register_external(self, id: str, spec: Mapping[str, object]) -> MethodEntry:
        """Register a config-declared external command; ``spec`` holds at least ``command`` (argv list)."""
        from svrbench.methods.external import validate_spec  # light: stdlib only

        spec = validate_spec(dict(spec), where=f"methods.{id}")
        argv0 = str(spec["command"][0])
        return self.register(id, f"external:{argv0}", "config", str(spec.get("description", "")), spec)

    def _from_entry_point(self, ep) -> MethodEntry:
        dist = getattr(ep, "dist", None)
        desc = f"from package {dist.name}" if dist is not None and getattr(dist, "name", None) else ""
        return self._entry(ep.name, ep.value, "entry-point", desc)

    # --- look-up -------------------------------------------------------------------------------
    def entries(self) -> list[MethodEntry]:
        return sorted(self._reg.values(), key=lambda e: (SOURCES.index(e.source), e.id))

    def entry(self, id: str) -> MethodEntry:
        """The entry of ``id``; InputError with a did-you-mean when unknown."""
        return self._reg.get(id)

    def get(self, id: str, **options):
        """Build the method ``id`` with ``options`` (keyword arguments of its factory)."""
        e = self.entry(id)
        if e.source == "config":
            from svrbench.methods.external import ExternalMethod

            return ExternalMethod(**{**e.spec, **options, "id": e.id})
        factory = import_target(e.target, f"method {e.id!r} ({e.source})")
        try:
            inspect.signature(factory).bind(**options)
        except TypeError as err:  # unknown / missing option (a factory's own TypeErrors propagate)
            raise InputError(f"method {id!r}", f"bad options {sorted(options)}: {err}") from None
        except ValueError:  # no signature (some builtins): let the call decide
            pass
        method = factory(**options)
        if not (callable(getattr(method, "info", None)) and callable(getattr(method, "reconstruct", None))):
            raise InputError(f"method {id!r}", f"{e.target} did not return a method (needs info() and reconstruct())")
        return method


_DEFAULT: Registry | None = None


def default_registry() -> Registry:
    """The process-wide registry (built-ins + entry points + whatever configs registered)."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = Registry()
    return _DEFAULT


def reset_default_registry() -> None:
    """Forget config registrations and re-read entry points on next use (tests, new configs)."""
    global _DEFAULT
    _DEFAULT = None


def list_methods() -> list[MethodEntry]:
    return default_registry().entries()


def get_method(id: str, **options):
    return default_registry().get(id, **options)


def register_external(id: str, spec: Mapping[str, object]) -> MethodEntry:
    return default_registry().register_external(id, spec)
