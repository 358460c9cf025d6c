"""Writing method outputs: a mesh as GLB in the canonical frame; a stopwatch for their timings."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np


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
