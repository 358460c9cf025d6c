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
