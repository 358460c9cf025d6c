"""GSO evaluation subsets as id lists (``gso_subsets.toml``, validated at load) and their selection.

A subset is either ``ids`` (folder names that must all be present; SyncDreamer's GSO30) or
``all = true`` with an ``expected`` count (the full 1,030-object release: every folder, and exactly
that many, so a partial download is not reported as the full set).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Mapping

import numpy as np

from svrbench.bench.core.errors import InputError

SUBSETS_FILE = Path(__file__).with_name("gso_subsets.toml")
_KEYS = {"paper", "source", "expected", "ids", "all", "gt_rotate_deg", "input_view"}
_VIEW_KEYS = {"file": str, "elevation_deg": float, "azimuth_deg": float, "distance": float, "focal_px": float,
              "size": int}


@dataclass(frozen=True)
class GSOSubset:
    name: str
    paper: str
    source: str
    expected: int
    ids: tuple[str, ...] = ()
    all: bool = False
    gt_rotate_deg: Mapping[str, float] = field(default_factory=dict)
    input_view: Mapping[str, object] | None = None


def _parse(name: str, d: dict, where: str) -> GSOSubset:
    at = f"{where}: {name}"
    if not isinstance(d, dict):
        raise InputError(at, "must be a table")
    extra = set(d) - _KEYS
    if extra:
        raise InputError(f"{at}.{sorted(extra)[0]}", f"unknown key; known: {', '.join(sorted(_KEYS))}")
    for k in ("paper", "source", "expected"):
        if k not in d:
            raise InputError(f"{at}.{k}", "missing")
    exp, ids, every = d["expected"], d.get("ids", []), d.get("all", False)
    if not isinstance(exp, int) or isinstance(exp, bool) or exp < 1:
        raise InputError(f"{at}.expected", f"must be a positive integer, got {exp!r}")
    if not isinstance(every, bool) or bool(ids) == every:
        raise InputError(at, "give either a non-empty `ids` list or `all = true`")
    if not isinstance(ids, list) or not all(isinstance(i, str) and i for i in ids):
        raise InputError(f"{at}.ids", "must be a list of folder names")
    if len(set(ids)) != len(ids) or (ids and len(ids) != exp):
        raise InputError(f"{at}.ids", f"must be {exp} distinct names, got {len(ids)} ({len(set(ids))} distinct)")
    rot = d.get("gt_rotate_deg", {})
    if not isinstance(rot, dict) or not all(k in ids and isinstance(v, (int, float)) for k, v in rot.items()):
        raise InputError(f"{at}.gt_rotate_deg", "must map ids of the subset to degrees")
    view = d.get("input_view")
    if view is not None:
        if not isinstance(view, dict) or set(view) != set(_VIEW_KEYS):
            raise InputError(f"{at}.input_view", f"must have exactly the keys {', '.join(_VIEW_KEYS)}")
        for k, typ in _VIEW_KEYS.items():
            v = view[k]
            if isinstance(v, bool) or not isinstance(v, (int, float) if typ is float else typ):
                raise InputError(f"{at}.input_view.{k}", f"must be {typ.__name__}, got {v!r}")
    return GSOSubset(name, d["paper"], d["source"], exp, tuple(ids), every, {k: float(v) for k, v in rot.items()},
                     view)


def input_view_camera(vertices: np.ndarray, view: Mapping[str, object], yaw_deg: float):
    """(Camera, Leveling) of a subset's input view for a GT with canonical-frame ``vertices`` (GSO: +Z up
    as shipped): the GT is bbox-centred, scaled to longest side 1 and turned by ``-yaw_deg`` about GSO's
    +Z (eval_mesh.py transform_gt), then seen from (elevation, azimuth from +X about +Z, distance),
    looking at the origin; expressed back in the GT's own canonical coordinates."""
    from svrbench.bench.core.frames import frame_matrix
    from svrbench.datasets.pinhole import leveled_camera

    v = np.asarray(vertices, dtype=np.float64)
    lo, hi = v.min(0), v.max(0)
    centre, scale = 0.5 * (lo + hi), 1.0 / float(np.max(hi - lo))
    fz = frame_matrix("z-up")  # GSO (z-up) -> canonical
    a, e, d = math.radians(float(view["azimuth_deg"])), math.radians(float(view["elevation_deg"])), float(view["distance"])
    pos = d * np.array([math.cos(a) * math.cos(e), math.sin(a) * math.cos(e), math.sin(e)])  # in GSO's z-up world
    fwd = -pos / d
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    r0 = np.stack([right, np.cross(fwd, right), fwd])  # world -> OpenCV (x right, y down, z forward)
    y = math.radians(-yaw_deg)
    rz = np.array([[math.cos(y), -math.sin(y), 0.0], [math.sin(y), math.cos(y), 0.0], [0.0, 0.0, 1.0]])
    r_cv = r0 @ rz @ fz.T  # canonical GT -> camera, up to the scale (projection ignores it)
    t_cv = -r_cv @ centre + (-r0 @ pos) / scale
    size = int(view["size"])
    return leveled_camera(r_cv, t_cv, float(view["focal_px"]), size, size, d / scale)


@lru_cache(maxsize=4)
def load_subsets(path: str | Path = SUBSETS_FILE) -> dict[str, GSOSubset]:
    from svrbench.bench.core.jsonio import read_toml

    data = read_toml(Path(path))
    return {name: _parse(name, d, str(path)) for name, d in data.items()}


def select(subset: str, found: Mapping[str, object], root: Path) -> tuple[GSOSubset, list[str]]:
    """(subset, the ids to load, in the subset's order) from ``found`` (id -> anything, the object folders
    with a mesh); InputError naming ``root`` when ids are missing or the count is not the expected one."""
    from svrbench.bench.core.registry import suggest

    subsets = load_subsets()
    if subset not in subsets:
        raise InputError("dataset gso", f"unknown subset {subset!r}{suggest(subset, subsets)}")
    s = subsets[subset]
    if s.all:
        if len(found) != s.expected:
            raise InputError(root, f"subset {subset} expects all {s.expected} GSO objects, the folder has "
                                   f"{len(found)} with a mesh (leave `subset` unset to load a partial folder)")
        return s, sorted(found)
    missing = [i for i in s.ids if i not in found]
    if missing:
        shown = ", ".join(missing[:8]) + (f" and {len(missing) - 8} more" if len(missing) > 8 else "")
        raise InputError(root, f"subset {subset} needs {s.expected} objects; {len(missing)} missing: {shown}")
    return s, list(s.ids)


__all__ = ["GSOSubset", "SUBSETS_FILE", "load_subsets", "select", "input_view_camera"]
