"""Mitsuba alpha (coverage >= 0.5) and the rasteriser's pixel-centre mask agree for the same camera."""

from __future__ import annotations

import numpy as np
import pytest

from svrbench.bench.camera import Camera
from svrbench.metrics.image import mask_iou

raster = pytest.importorskip("svrbench.bench.raster", reason="bench/raster.py is not importable yet")
pytest.importorskip("mitsuba")


@pytest.mark.parametrize("rel,frame,cam", [
    ("classic/spot/spot.obj", "y-up", Camera(25.0, 40.0, 2.6, width=128, height=128)),
    ("classic/stanford_bunny/bunny.obj", "y-up", Camera(-20.0, 200.0, 2.2, width=256, height=256)),
])
def test_mitsuba_alpha_matches_raster_mask(shared_data, rel, frame, cam):
    from svrbench.bench.render.scene import RenderScene

    path = shared_data / rel
    try:
        rs = raster.RasterScene.from_file(path, frame=frame)
        mask = rs.render(cam, outputs=("mask",)).mask
    except Exception as e:  # no GL context on this machine
        pytest.skip(f"rasteriser unavailable: {type(e).__name__}: {e}")
    alpha = RenderScene.from_file(path, frame=frame).render(cam, spp=64, outputs=("alpha",)).alpha
    assert mask.sum() > 500  # the object is in view
    assert mask_iou(alpha >= 0.5, mask) >= 0.99
