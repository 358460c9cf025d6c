"""The I/O signature of an ONNX image-to-3D model, as TOML (or a dict), validated at load.

A spec file (paths relative to the spec's folder)::

    id = "my-model"                 # method id shown in records (default "onnx")
    model = "my_model.onnx"         # required
    sha256 = "..."                  # optional: the file must have this hash
    record = "my_model.json"        # optional: training record, its sha256 goes into every record

    [input]
    name = "image"                  # default: the model's first input
    size = 64                       # square input, pixels
    channels = "rgb"                # "rgb" or "rgba" (4th channel = mask)
    mean = [0.5, 0.5, 0.5]          # per channel, applied to values in [0, 1]: (x - mean) / std
    std = [0.5, 0.5, 0.5]
    background = [1.0, 1.0, 1.0]    # colour outside the mask
    fg_ratio = 0.85                 # the object's longer side spans this fraction of the crop

    [output]
    kind = "occupancy"              # occupancy (prob.) | occupancy_logits | sdf | points
    name = "occ"                    # default: the model's first output
    bounds = 0.55                   # grid voxel centres span [-b, b]^3 (grid kinds)
    threshold = 0.5                 # inside: value > threshold (sdf: value < threshold)
    frame = "view-aligned"          # view-aligned | object (see onnx_method)
    elevation = "elevation"         # optional output: predicted camera elevation, degrees
    upsample = 2                    # trilinear upsampling before marching cubes (grid kinds)
    radius_over_side = 1.45         # optional: camera radius / the object's longest side in training;
                                    # absent: the scale comes from the mask's fill (see onnx_method)

Grid outputs are (1, 1, n, n, n) or (1, n, n, n) indexed (x, y, z); points are (1, N, 3) or (N, 3).
Every error is an :class:`InputError` naming the spec file and the key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

from svrbench.bench.core.errors import InputError

KINDS = ("occupancy", "occupancy_logits", "sdf", "points")
FRAMES = ("view-aligned", "object")
CHANNELS = ("rgb", "rgba")
_TOP = ("id", "model", "sha256", "record", "input", "output", "description")
_IN = ("name", "size", "channels", "mean", "std", "background", "fg_ratio")
_OUT = ("kind", "name", "bounds", "threshold", "frame", "elevation", "upsample", "radius_over_side")


@dataclass(frozen=True)
class OnnxSpec:
    """A validated spec; ``model`` and ``record`` are absolute paths."""

    id: str
    model: Path
    input_name: str | None
    size: int
    channels: str
    mean: tuple[float, ...]
    std: tuple[float, ...]
    background: tuple[float, float, float]
    fg_ratio: float
    kind: str
    output_name: str | None
    bounds: float
    threshold: float
    frame: str
    elevation_output: str | None
    upsample: int
    radius_over_side: float | None = None
    sha256: str | None = None
    record: Path | None = None
    description: str = ""
    where: str = "onnx spec"


def _num(d, key, where, lo=-math.inf, hi=math.inf, integer=False, default=None):
    v = d.get(key, default)
    if v is None:
        raise InputError(where, f"missing key {key!r}")
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not (math.isfinite(v) and int(v) == v)):
        raise InputError(where, f"key {key!r} must be {'an integer' if integer else 'a number'}, got {v!r}")
    if not (lo <= v <= hi) or not math.isfinite(v):
        raise InputError(where, f"key {key!r} must be in [{lo}, {hi}], got {v!r}")
    return int(v) if integer else float(v)


def _vec(d, key, where, n, default, positive=False):
    v = d.get(key, default)
    if not isinstance(v, (list, tuple)) or len(v) != n or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v):
        raise InputError(where, f"key {key!r} must be a list of {n} numbers, got {v!r}")
    if positive and min(v) <= 0:
        raise InputError(where, f"key {key!r} must be > 0 in every entry, got {v!r}")
    return tuple(float(x) for x in v)


def _str(d, key, where, choices=None, default=None, required=False):
    v = d.get(key, default)
    if v is None:
        if required:
            raise InputError(where, f"missing key {key!r}")
        return None
    if not isinstance(v, str) or not v:
        raise InputError(where, f"key {key!r} must be a non-empty string, got {v!r}")
    if choices is not None and v not in choices:
        raise InputError(where, f"key {key!r} must be one of {', '.join(choices)}, got {v!r}")
    return v


def _unknown(d, allowed, where):
    bad = sorted(set(d) - set(allowed))
    if bad:
        raise InputError(where, f"unknown key(s) {bad} (allowed: {', '.join(allowed)})")


def parse_spec(d: Mapping, base_dir: str | Path = ".", where: str = "onnx spec") -> OnnxSpec:
    """Validate a spec dict (see the module docstring); relative paths resolve against ``base_dir``."""
    if not isinstance(d, Mapping):
        raise InputError(where, "spec must be a table")
    _unknown(d, _TOP, where)
    base = Path(base_dir)
    model = _str(d, "model", where, required=True)
    inp, out = d.get("input", {}), d.get("output", {})
    for name, t in (("input", inp), ("output", out)):
        if not isinstance(t, Mapping):
            raise InputError(where, f"key {name!r} must be a table")
    _unknown(inp, _IN, f"{where} [input]")
    _unknown(out, _OUT, f"{where} [output]")
    wi, wo = f"{where} [input]", f"{where} [output]"
    channels = _str(inp, "channels", wi, CHANNELS, "rgb")
    nc = len(channels)
    kind = _str(out, "kind", wo, KINDS, required=True)
    default_thr = {"occupancy": 0.5, "occupancy_logits": 0.0, "sdf": 0.0, "points": 0.0}[kind]
    record = _str(d, "record", where)
    sha = _str(d, "sha256", where)
    if sha is not None and (len(sha) != 64 or any(c not in "0123456789abcdef" for c in sha.lower())):
        raise InputError(where, f"key 'sha256' must be 64 hex digits, got {sha!r}")
    return OnnxSpec(
        id=_str(d, "id", where, default="onnx"), model=(base / model).resolve(),
        input_name=_str(inp, "name", wi), size=_num(inp, "size", wi, 8, 1024, integer=True),
        channels=channels, mean=_vec(inp, "mean", wi, nc, [0.0] * nc), std=_vec(inp, "std", wi, nc, [1.0] * nc, True),
        background=_vec(inp, "background", wi, 3, [1.0, 1.0, 1.0]),
        fg_ratio=_num(inp, "fg_ratio", wi, 0.05, 1.0, default=0.85),
        kind=kind, output_name=_str(out, "name", wo), bounds=_num(out, "bounds", wo, 1e-6, 1e6, default=0.5),
        threshold=_num(out, "threshold", wo, default=default_thr), frame=_str(out, "frame", wo, FRAMES, "view-aligned"),
        elevation_output=_str(out, "elevation", wo), upsample=_num(out, "upsample", wo, 1, 8, integer=True, default=2),
        radius_over_side=None if out.get("radius_over_side") is None else _num(out, "radius_over_side", wo, 1e-3, 1e3),
        sha256=sha, record=None if record is None else (base / record).resolve(),
        description=str(d.get("description", "")), where=where)


def load_spec(path: str | Path) -> OnnxSpec:
    """Read and validate a spec TOML file."""
    from svrbench.bench.core.jsonio import read_toml

    path = Path(path)
    return parse_spec(read_toml(path), path.parent, where=str(path))
