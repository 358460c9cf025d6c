"""Shared fixtures. Tests needing ../shared/data skip with a stated reason when it is absent."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("SVRBENCH_SHARED_DATA", ROOT.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not (SHARED_DATA / "manifest.json").exists():
        pytest.skip(f"../shared/data is absent ({SHARED_DATA}): real-mesh tests need it")
    return SHARED_DATA


@pytest.fixture(scope="session")
def synthetic_raster(tmp_path_factory):
    """The synthetic set (seed 0) with rasterised reference views (fast; GLBs and GT cameras are what
    matter), generated once per session; skips when no GL context is available."""
    from svrbench.datasets import synthetic
    from svrbench.datasets.views import render_reference_view

    cache = tmp_path_factory.mktemp("synthetic-raster")
    try:
        synthetic.generate_synthetic(synthetic.synthetic_dir(0, cache), seed=0, view_fn=render_reference_view)
    except Exception as e:  # no GL context on this machine
        pytest.skip(f"rasteriser unavailable: {type(e).__name__}: {e}")
    return synthetic.load_synthetic(0, cache)


# --- shared mesh builders (trimesh, fresh objects each call) -----------------------------------------
def make_sphere(radius: float = 1.0, subdivisions: int = 3):
    """Icosphere centred at the origin."""
    import trimesh

    return trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)


def make_box(extents=(1.0, 1.0, 1.0), bounds=None):
    """Axis-aligned box centred at the origin (or spanning ``bounds`` (2,3))."""
    import trimesh

    return trimesh.creation.box(bounds=bounds) if bounds is not None else trimesh.creation.box(extents=extents)


def make_asym_mesh():
    """A compound with no rotational or mirror symmetry (box + two spheres + a cylinder), ~1 unit across."""
    import trimesh

    return trimesh.util.concatenate([
        trimesh.creation.box([0.6, 0.4, 0.3]),
        trimesh.creation.icosphere(radius=0.2).apply_translation([0.45, 0.1, 0.0]),
        trimesh.creation.icosphere(radius=0.13).apply_translation([-0.2, 0.3, 0.25]),
        trimesh.creation.cylinder(radius=0.08, height=0.5).apply_translation([-0.1, -0.2, -0.3])])


def make_bumped_box():
    """An asymmetric watertight solid (a box with an off-centre sphere and a cylinder), longest side about 1."""
    import trimesh

    a = trimesh.creation.box((1.0, 0.4, 0.3))
    b = trimesh.creation.icosphere(3, 0.25)
    b.apply_translation((0.35, 0.25, 0.0))
    c = trimesh.creation.cylinder(0.08, 0.5)
    c.apply_translation((-0.35, 0.0, 0.2))
    return trimesh.util.concatenate([a, b, c])


@pytest.fixture
def sphere():
    """Unit icosphere (radius 1, 3 subdivisions: 1280 faces); :func:`make_sphere` for other sizes."""
    return make_sphere()


@pytest.fixture
def box():
    """Unit cube centred at the origin; :func:`make_box` for other extents."""
    return make_box()


@pytest.fixture
def asym_mesh():
    """An asymmetric compound trimesh (see :func:`make_asym_mesh`)."""
    return make_asym_mesh()
