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
    view = "view"                   # query_logits only: input (B,4) = pifu_data.view_vector of the camera
    points = "points"               # query_logits only: input (B,N,3) query points in the model frame

    [output]
    kind = "occupancy"              # occupancy (prob.) | occupancy_logits | sdf | points | query_logits
                                    # | depth_interval
    name = "occ"                    # default: the model's first output
    bounds = 0.55                   # grid voxel centres span [-b, b]^3 (grid kinds)
    threshold = 0.5                 # inside: value > threshold (sdf: value < threshold)
    frame = "view-aligned"          # view-aligned | object (see onnx_method)
    elevation = "elevation"         # optional output: predicted camera elevation, degrees
    upsample = 2                    # trilinear upsampling before marching cubes (grid kinds)
    grid = 64                       # query_logits / depth_interval: the grid^3 voxel centres over [-b, b]^3
    radius_over_side = 1.45         # optional: camera radius / the object's longest side in training;
                                    # absent: the scale comes from the mask's fill (see onnx_method)

Grid outputs are (1, 1, n, n, n) or (1, n, n, n) indexed (x, y, z); points are (1, N, 3) or (N, 3);
``query_logits`` models take the image, the view vector and query points and return (1, N) logits
(an implicit model: the adapter queries a ``grid``³ lattice in chunks and meshes it as a grid);
``depth_interval`` models take the image and return (1, 2, S, S) near / far depths per crop pixel in
the camera-normalised frame of ``pifu_data`` (``depth_carve`` cuts the silhouette cone to them on a
``grid``³ lattice).
Every error is an :class:`InputError` naming the spec file and the key (:data:`ONNX_SPEC`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

from svrbench.bench.core.schema import ABSENT, REQUIRED, Field, Table, validate

KINDS = ("occupancy", "occupancy_logits", "sdf", "points", "query_logits", "depth_interval")
FRAMES = ("view-aligned", "object")
CHANNELS = ("rgb", "rgba")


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
    view_input: str | None = None
    points_input: str | None = None
    grid: int = 64
    sha256: str | None = None
    record: Path | None = None
    description: str = ""
    where: str = "onnx spec"


def _hex64(v: str) -> str | None:
    ok = len(v) == 64 and all(c in "0123456789abcdef" for c in v.lower())
    return None if ok else f"expected 64 hex digits, got {v!r}"


def _per_channel(values: dict, add) -> None:
    n = len(values["input"]["channels"])
    for key in ("mean", "std"):
        got = values["input"].get(key)
        if got is not None and len(got) != n:
            add(f"input.{key}", f"expected a list of {n} numbers (one per channel), got {list(got)}")


def _query_inputs(values: dict, add) -> None:
    if values["output"]["kind"] == "query_logits":
        for key in ("view", "points"):
            if values["input"].get(key) is None:
                add(f"input.{key}", "required when output.kind is query_logits (the input's name)")


_STR = {"type": str, "nonempty": True}
#: An ONNX model spec (see the module docstring).
ONNX_SPEC = Table({
    "id": Field(str, "onnx", "method id shown in records", nonempty=True),
    "model": Field(str, REQUIRED, "the .onnx file (relative to the spec's folder)", nonempty=True),
    "sha256": Field(str, ABSENT, "the model file must have this hash", check=_hex64),
    "record": Field(str, ABSENT, "training record; its sha256 goes into every record", nonempty=True),
    "description": Field(str, "", "one line"),
    "input": Field(Table({
        "name": Field(doc="default: the model's first input", **_STR),
        "size": Field(int, REQUIRED, "square input (px)", range=(8, 1024)),
        "channels": Field(str, "rgb", "rgba: the 4th channel is the mask", choices=CHANNELS),
        "mean": Field(tuple, ABSENT, "per channel, on values in [0, 1]: (x - mean) / std (default 0)", items=float),
        "std": Field(tuple, ABSENT, "per channel (default 1)", items=float, range=(0, None), open="low"),
        "background": Field(tuple, (1.0, 1.0, 1.0), "colour outside the mask", items=float, length=3),
        "fg_ratio": Field(float, 0.85, "the object's longer side spans this fraction of the crop", range=(0.05, 1)),
        "view": Field(doc="query_logits: the (B,4) view-vector input (pifu_data.view_vector)", **_STR),
        "points": Field(doc="query_logits: the (B,N,3) query-point input", **_STR),
    }, "The model's input."), {}),
    "output": Field(Table({
        "kind": Field(str, REQUIRED, "occupancy (probability) | occupancy_logits | sdf | points | query_logits | "
                      "depth_interval",
                      choices=KINDS),
        "name": Field(doc="default: the model's first output", **_STR),
        "bounds": Field(float, 0.5, "grid voxel centres span [-b, b]^3 (grid kinds)", range=(1e-6, 1e6)),
        "threshold": Field(float, ABSENT, "inside: value > threshold (sdf: <); default 0.5 for occupancy, else 0"),
        "frame": Field(str, "view-aligned", "see onnx_method", choices=FRAMES),
        "elevation": Field(doc="optional output: predicted camera elevation (degrees)", **_STR),
        "upsample": Field(int, 2, "trilinear upsampling before marching cubes (grid kinds)", range=(1, 8)),
        "grid": Field(int, 64, "query_logits / depth_interval: the lattice side over [-bounds, bounds]^3",
                      range=(4, 256)),
        "radius_over_side": Field(float, ABSENT, "camera radius / the object's longest side in training (absent: "
                                  "the scale comes from the mask's fill)", range=(1e-3, 1e3)),
    }, "The model's output."), REQUIRED),
}, "An ONNX image-to-3D model (`methods/learned/weights/*.toml`).", checks=(_per_channel, _query_inputs))


def parse_spec(d: Mapping, base_dir: str | Path = ".", where: str = "onnx spec") -> OnnxSpec:
    """Validate a spec dict (:data:`ONNX_SPEC`); relative paths resolve against ``base_dir``."""
    v = validate(ONNX_SPEC, d, where)
    base, inp, out = Path(base_dir), v["input"], v["output"]
    nc = len(inp["channels"])
    default_thr = {"occupancy": 0.5, "occupancy_logits": 0.0, "sdf": 0.0, "points": 0.0, "query_logits": 0.0,
                   "depth_interval": 0.0}[out["kind"]]
    return OnnxSpec(
        id=v["id"], model=(base / v["model"]).resolve(), input_name=inp.get("name"), size=inp["size"],
        channels=inp["channels"], mean=tuple(inp.get("mean", (0.0,) * nc)), std=tuple(inp.get("std", (1.0,) * nc)),
        background=tuple(inp["background"]), fg_ratio=inp["fg_ratio"], kind=out["kind"], output_name=out.get("name"),
        bounds=out["bounds"], threshold=out.get("threshold", default_thr), frame=out["frame"],
        elevation_output=out.get("elevation"), upsample=out["upsample"], radius_over_side=out.get("radius_over_side"),
        view_input=inp.get("view"), points_input=inp.get("points"), grid=out["grid"],
        sha256=v.get("sha256"), record=None if "record" not in v else (base / v["record"]).resolve(),
        description=v["description"], where=where)


def load_spec(path: str | Path) -> OnnxSpec:
    """Read and validate a spec TOML file."""
    from svrbench.bench.core.jsonio import read_toml

    path = Path(path)
    return parse_spec(read_toml(path), path.parent, where=str(path))
