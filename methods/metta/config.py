"""MeTTA hyper-parameter sets ("hparams"; the method's ``preset`` option names one): TOML data in
``presets/<name>.toml`` (or a path), validated at load. Not method presets (``methods/presets/``, a
published method's official code) nor shipped protocols (``bench/eval/protocols/``).

Sections and keys (types checked; unknown keys are an error): see ``SCHEMA``, declared as :data:`HPARAMS`. ``load_hparams``
returns a plain nested dict; ``apply_overrides`` sets ``"section.key"`` values (also validated).
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Mapping

from svrbench.bench.core.errors import InputError
from svrbench.bench.core.jsonio import read_toml
from svrbench.bench.core.registry import suggest
from svrbench.bench.core.schema import ABSENT, REQUIRED, Field, Table, validate

HPARAMS_DIR = Path(__file__).parent / "presets"  # the shipped sets (the folder keeps its name)

_ENC = {"levels": int, "features": int, "log2_table": int, "base_res": int, "max_res": int, "backend": str}
SCHEMA: dict[str, dict[str, type]] = {
    "meta": {"description": str, "device": str},
    "grid": {"resolution": int, "scale": float, "hull_bound": float},
    "geometry": {**{f"enc_{k}": t for k, t in _ENC.items()}, "hidden": int, "layers": int, "max_deform": float},
    "texture": {**{f"enc_{k}": t for k, t in _ENC.items()}, "hidden": int, "layers": int},
    "fit": {"steps": int, "lr": float, "batch": int, "surface_points": int},
    "camera": {"pre_iters": int, "pre_lr": float, "pre_window": int, "pre_res": int, "pre_lr_deg": float,
               "pre_angles": str, "lr_deg": float, "learn_radius": bool, "radius_lr": float},
    "optim": {"iterations": int, "geo_lr": float, "geo_lr_no_prior": float, "geo_head_lr_factor": float, "tex_lr": float, "geo_schedule": float, "geo_lr_drop": float,
              "grad_clip": float, "render_res": int, "novel_views": int, "trace_every": int, "time_budget_s": float,
              "max_bad_steps": int, "max_face_growth": float, "foam_retries": int, "foam_lr_factor": float,
              "weight_decay": float},
    "losses": {"photo": float, "mask": float, "prior": float, "views_prior": float, "views_hull": float,
               "views_hull_margin": float, "views_hull_fill": float, "sdf_start": float, "sdf_end": float,
               "sdf_ramp": float, "sdf_mult": float, "laplacian": float, "laplacian_start": float,
               "laplacian_kind": str},
    "export": {"tex_res": int, "pad": int},
}


PRE_ANGLES = ("always", "estimated")  # camera.pre_angles: which inits' viewpoints stage 1 calibrates (pre_lr_deg > 0)
LOSS_CHOICES = {"laplacian_kind": ("uniform", "cotangent")}  # the string-valued loss keys and their values
CHOICES = {("camera", "pre_angles"): PRE_ANGLES, **{("losses", k): v for k, v in LOSS_CHOICES.items()}}


def _section(name: str, keys: dict[str, type]) -> Field:
    num = {"range": (0, None)}

    def field(k, t):
        extra = {"choices": CHOICES[name, k]} if (name, k) in CHOICES else num if t in (int, float) else {}
        return Field(t, ABSENT, **extra)

    return Field(Table({k: field(k, t) for k, t in keys.items()}, f"`[{name}]`"),
                 REQUIRED if name != "meta" else ABSENT)


#: A hyper-parameter set file: every section but ``meta`` required; numbers finite and >= 0.
HPARAMS = Table({name: _section(name, keys) for name, keys in SCHEMA.items()},
                "A MeTTA hyper-parameter set (`methods/metta/presets/*.toml`).")
_OVERRIDES = Table({k: Field(f.type, ABSENT) for k, f in HPARAMS.fields.items()})


def load_hparams(name_or_path: str) -> dict:
    """The hyper-parameter set ``name`` (``presets/<name>.toml``) or a TOML file path, validated."""
    p = Path(name_or_path)
    if not p.suffix:
        p = HPARAMS_DIR / f"{name_or_path}.toml"
        if not p.is_file():
            known = [q.stem for q in HPARAMS_DIR.glob("*.toml")]
            raise InputError(p, f"no such MeTTA hyper-parameter set{suggest(name_or_path, known, '(shipped)')}")
    out = validate(HPARAMS, read_toml(p), str(p))
    out.setdefault("meta", {})["source"] = str(p)
    return out


def apply_overrides(cfg: dict, overrides: Mapping[str, object], where="metta options") -> dict:
    """A copy of ``cfg`` with ``{"section.key": value}`` set (validated)."""
    cfg = copy.deepcopy(cfg)
    for dotted, v in overrides.items():
        section, _, key = str(dotted).partition(".")
        cfg.setdefault(section, {})[key] = validate(_OVERRIDES, {section: {key: v}}, where)[section][key]
    return cfg


def encoding(section: Mapping[str, object]) -> dict:
    """The ``enc_*`` keys of a section as keyword arguments of ``hashgrid.make_encoding``."""
    return {k[4:]: v for k, v in section.items() if k.startswith("enc_")}
