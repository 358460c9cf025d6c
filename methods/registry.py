"""The method registry: ids -> lazily imported method factories.

Three sources, in the manner of NerfBaselines and lm-evaluation-harness:

- ``builtin``: the methods shipped here, each declared as data (:class:`~svrbench.methods.base.MethodSpec`:
  id, ``"module:attr"`` target, description, kind / stand-in flag, needs, frame, resources, options) in
  a spec module beside its code (:data:`SPEC_MODULES`), plus the method presets; listing them
  imports no method, and nothing heavy;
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

import importlib
import inspect
from dataclasses import dataclass, field, replace
from typing import Mapping

from svrbench.bench.core.errors import InputError
from svrbench.bench.core.registry import Registry as CoreRegistry, import_target
from svrbench.methods.base import ID_RE, MethodSpec


ENTRY_POINT_GROUP = "svrbench.methods"
SOURCES = ("builtin", "entry-point", "config")

#: the modules declaring the built-ins as data (each a ``SPECS`` tuple of MethodSpec, beside its method's
#: code; they import only :mod:`svrbench.methods.base`). The methods themselves load in get_method().
SPEC_MODULES = ("svrbench.methods.oracle_spec", "svrbench.methods.ellipsoid_spec", "svrbench.methods.hull1v_spec",
                "svrbench.methods.one2345.spec", "svrbench.methods.learned.spec", "svrbench.methods.precomputed_spec",
                "svrbench.methods.external_spec", "svrbench.methods.metta.spec", "svrbench.methods.imported_spec")


def builtin_specs() -> dict[str, MethodSpec]:
    """id -> the built-in's :class:`MethodSpec`, in :data:`SPEC_MODULES` order."""
    out: dict[str, MethodSpec] = {}
    for name in SPEC_MODULES:
        for spec in importlib.import_module(name).SPECS:
            if spec.id in out:
                raise InputError(name, f"method id {spec.id!r} is declared twice")
            out[spec.id] = spec
    return out


SPECS: dict[str, MethodSpec] = builtin_specs()
#: id -> (target, one-line description): the built-ins' specs in the shape earlier releases exposed.
BUILTINS: dict[str, tuple[str, str]] = {i: (s.target, s.description) for i, s in SPECS.items()}


def preset_specs() -> dict[str, MethodSpec]:
    """The method presets (``methods/presets/*.toml``) as built-in specs; a preset whose id is already a
    built-in (its ``adapter``) is not added twice. TOML is read, nothing imported; an invalid preset is
    listed with its error (building it raises that error)."""
    from svrbench.methods.preset_spec import load_preset, preset_ids

    out = {}
    for pid in preset_ids():
        if pid in SPECS:
            continue
        target = f"svrbench.methods.preset_method:PRESETS.{pid}"
        try:
            p = load_preset(pid)
        except InputError as e:
            out[pid] = MethodSpec(pid, target, f"INVALID preset: {e}", "published")
            continue
        out[pid] = MethodSpec(
            pid, target, f"preset: {p.name} (official code{'' if p.runnable else '; import only'})", "published",
            version=f"{p.id}@{p.commit[:12]}", needs=("mask", "camera"), output_frame=p.frame().spec(),
            resources=dict(p.resources), options=dict(PRESET_OPTIONS), placement=p.frame().placement)
    return out


#: the options of every preset method (:class:`svrbench.methods.preset_method.PresetMethod`)
PRESET_OPTIONS = {"repo": "checkout of the official repository (else the user config)",
                  "python": "its environment's interpreter", "ckpt_dir": "where its checkpoints lie",
                  "points": "point outputs scored as points | mesh", "min_opacity": "3DGS opacity filter",
                  "timeout_s": "seconds before the command is killed", "extra_args": "list of extra arguments",
                  "adapter_options": "options of the built-in adapter a preset runs through"}


def preset_builtins() -> dict[str, tuple[str, str]]:
    """:func:`preset_specs` as ``id -> (target, description)``."""
    return {i: (s.target, s.description) for i, s in preset_specs().items()}


@dataclass(frozen=True)
class MethodEntry:
    """One registered method. ``target``: ``"module:attr"`` (or ``"external:<argv0>"`` for config
    commands); ``source``: builtin | entry-point | config; ``spec``: the config dict of an external."""

    id: str
    target: str
    source: str
    description: str = ""
    spec: Mapping[str, object] = field(default_factory=dict)
    method_spec: MethodSpec | None = None  # a built-in's declared data (None for entry points and configs)


def _describe(e: MethodEntry) -> str:
    return f"{e.source} ({e.target})"


class Registry:
    """The methods' :class:`~svrbench.bench.core.registry.Registry` of :class:`MethodEntry` keyed by id,
    with id/target checks, config externals and building. Entry points are read once, on first use."""

    def __init__(self, builtins: Mapping[str, MethodSpec | tuple[str, str]] | None = None, entry_points: bool = True):
        """``builtins``: id -> MethodSpec (or ``(target, description)``); default: the specs and presets."""
        self._reg: CoreRegistry[MethodEntry] = CoreRegistry("method", describe=_describe)
        for mid, b in (({**SPECS, **preset_specs()}) if builtins is None else builtins).items():
            if isinstance(b, MethodSpec):
                self._reg.register(mid, replace(self._entry(mid, b.target, "builtin", b.description), method_spec=b))
            else:
                self.register(mid, b[0], "builtin", b[1])
        if entry_points:
            self._reg.add_entry_points(ENTRY_POINT_GROUP, self._from_entry_point)

    # --- registration ------------------------------------------------------------------------
    @staticmethod
    def _entry(id: str, target: str, source: str, description: str = "",
               spec: Mapping[str, object] | None = None) -> MethodEntry:
        if not isinstance(id, str) or not ID_RE.match(id):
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
