"""Initialise the geometry network by regressing the SDF of the initial mesh (the paper's Eq. 2).

Normalisation (official: the longest bbox side becomes 1.8; the tet grid spans ±1.05): here the
world is mapped by the similarity ``x_n = (x - origin) · s`` with ``s = 1.8 / max bbox extent``
and ``origin`` the reference camera's look-at target, so the learnable camera orbits the
normalised origin at radius ``r · s``. (The official code scales about the bbox centre and does
not re-centre; for a mesh framed by its bbox centre, as ``fit_camera`` frames GT views, the two
coincide.) A similarity keeps the reference camera and the mesh consistent.

Targets: the mesh's signed distance (negative inside; Open3D's ray-parity sign, trimesh as a
fallback) at the tet-grid vertices (as the official code), plus points on the mesh surface
(target 0; the paper's "mesh vertices" P). Official: Adam lr 1e-3, 10 steps of 102,400 random
vertices, MSE; the step count and lr are preset options here (10 steps do not move a freshly
initialised hash grid far; the presets record what they use).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from svrbench.bench.core.threads import import_open3d

OFFICIAL_EXTENT = 1.8


@dataclass(frozen=True)
class Normalisation:
    """``x_n = (x - origin) * scale``; :meth:`to_world` inverts it."""

    origin: np.ndarray
    scale: float

    def to_norm(self, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x, np.float64) - self.origin) * self.scale

    def to_world(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, np.float64) / self.scale + self.origin


def normalisation(vertices: np.ndarray, origin=None, extent: float = OFFICIAL_EXTENT) -> Normalisation:
    """The similarity making the longest bbox side ``extent``, about ``origin`` (default: bbox centre)."""
    v = np.asarray(vertices, np.float64)
    lo, hi = v.min(0), v.max(0)
    ext = float((hi - lo).max())
    if not ext > 0:
        raise ValueError("initial mesh has zero extent")
    o = 0.5 * (lo + hi) if origin is None else np.asarray(origin, np.float64).reshape(3)
    return Normalisation(o, extent / ext)


def signed_distance(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Signed distance (N,) of ``points`` to the mesh, negative inside."""
    try:
        o3d = import_open3d()
        scene = o3d.t.geometry.RaycastingScene()
        mesh = o3d.t.geometry.TriangleMesh()
        mesh.vertex.positions = o3d.core.Tensor(np.asarray(vertices, np.float32))
        mesh.triangle.indices = o3d.core.Tensor(np.asarray(faces, np.int32))
        scene.add_triangles(mesh)
        q = o3d.core.Tensor(np.asarray(points, np.float32))
        return scene.compute_signed_distance(q).numpy().astype(np.float64)
    except ImportError:  # pragma: no cover - open3d is a dependency
        import trimesh

        m = trimesh.Trimesh(vertices, faces, process=False)
        return -trimesh.proximity.signed_distance(m, points)  # trimesh: positive inside


@dataclass(frozen=True)
class FitResult:
    """Final MSE at the grid vertices, fraction of grid vertices whose sign matches the target, steps."""

    mse: float
    sign_agreement: float
    steps: int


def fit_sdf(geometry, grid_vertices: torch.Tensor, vertices_n: np.ndarray, faces: np.ndarray, steps: int = 300,
            lr: float = 1e-2, batch: int = 102400, surface_points: int = 10000, seed: int = 0) -> FitResult:
    """Fit ``geometry`` (a :class:`~.hashgrid.GeometryNet`) so its SDF matches the normalised mesh
    (``vertices_n`` (V,3) already in normalised space, ``faces`` (F,3)) at the grid vertices (N,3)
    and on ``surface_points`` samples of the surface. Adam, MSE; deformations are not trained here
    (their output is left as initialised)."""
    import trimesh

    dev = grid_vertices.device
    target = torch.as_tensor(signed_distance(vertices_n, faces, grid_vertices.cpu().numpy()), dtype=torch.float32,
                             device=dev)
    m = trimesh.Trimesh(vertices_n, faces, process=False)
    rng = np.random.default_rng(seed)
    surf = trimesh.sample.sample_surface(m, surface_points, seed=int(rng.integers(2**31)))[0] if len(faces) else \
        np.zeros((0, 3))
    surf = torch.as_tensor(surf, dtype=torch.float32, device=dev)
    gen = torch.Generator(device="cpu").manual_seed(seed)
    opt = torch.optim.Adam(geometry.parameters(), lr=lr)
    n = grid_vertices.shape[0]
    for _ in range(int(steps)):
        if batch >= n:
            pts, tgt = grid_vertices, target
        else:
            idx = torch.randint(0, n, (batch,), generator=gen).to(dev)
            pts, tgt = grid_vertices[idx], target[idx]
        s, _ = geometry(torch.cat([pts, surf]))
        loss = torch.mean((s[: len(pts)] - tgt) ** 2) + (torch.mean(s[len(pts):] ** 2) if len(surf) else 0.0)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    with torch.no_grad():
        s = torch.cat([geometry(grid_vertices[i:i + 65536])[0] for i in range(0, n, 65536)])
        mse = float(torch.mean((s - target) ** 2))
        agree = float(((s < 0) == (target < 0)).float().mean())
    return FitResult(mse, agree, int(steps))
