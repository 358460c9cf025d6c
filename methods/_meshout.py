"""Writing method outputs: a mesh as GLB in the canonical frame, and ``reconstruction.json``."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from .base import MethodInfo, Reconstruction


def write_mesh_glb(path: str | Path, vertices: np.ndarray, faces: np.ndarray) -> Path:
    """Write a triangle mesh ((V,3) float, (F,3) int, canonical frame +Y up) as GLB; returns the path.

    Vertex order and face winding are kept as given (no trimesh processing). GLB stores float32.
    """
    import trimesh

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    mesh = trimesh.Trimesh(v, f, process=False, validate=False)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(trimesh.exchange.gltf.export_glb(trimesh.Scene(mesh), include_normals=False))
    os.replace(tmp, path)
    return path


def reconstruction_dict(info: MethodInfo, rec: Reconstruction, **extra) -> dict:
    """A JSON-ready summary of a reconstruction (paths as given, camera as ``Camera.to_dict``)."""
    return {
        "method": {"id": info.id, "version": info.version, "output_frame": info.output_frame},
        "mesh_path": rec.mesh_path,
        "frame": rec.frame,
        "timings": {k: float(v) for k, v in rec.timings.items()},
        "camera": rec.camera.to_dict() if rec.camera is not None else None,
        "trace": [{"mesh_path": t.mesh_path, "elapsed_s": float(t.elapsed_s), "label": t.label} for t in rec.trace],
        "meta": _jsonable(dict(rec.meta)),
        **_jsonable(extra),
    }


def write_json(path: str | Path, data: dict) -> Path:
    """Write ``data`` as indented JSON atomically (temp file + rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=False) + "\n")
    os.replace(tmp, path)
    return path


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, Path):
        return str(x)
    return x


class Stopwatch:
    """Wall-clock timer: ``sw.lap("stage")`` records seconds since the previous lap; ``sw.timings()``
    returns the laps plus ``total_s`` since construction."""

    def __init__(self):
        self._t0 = self._last = time.perf_counter()
        self._laps: dict[str, float] = {}

    def lap(self, name: str) -> float:
        now = time.perf_counter()
        dt, self._last = now - self._last, now
        self._laps[f"{name}_s"] = self._laps.get(f"{name}_s", 0.0) + dt
        return dt

    def timings(self) -> dict[str, float]:
        return {**self._laps, "total_s": time.perf_counter() - self._t0}
