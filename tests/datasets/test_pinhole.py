"""datasets.pinhole: a rolled pinhole camera = a look-at Camera + an in-plane rotation of the photo."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from svrbench.bench.core.errors import InputError
from svrbench.datasets.pinhole import Leveling, check_rotation, level_image, leveled_camera


def _project_cv(r, t, f, w, h, pts):
    p = pts @ r.T + t
    return np.stack([w / 2 + f * p[:, 0] / p[:, 2], h / 2 + f * p[:, 1] / p[:, 2]], 1)


@pytest.mark.parametrize("seed", range(6))
def test_leveled_camera_maps_photo_pixels_onto_the_camera(seed):
    rng = np.random.default_rng(seed)
    r = Rotation.random(random_state=seed).as_matrix()
    t = np.array([*rng.uniform(-0.3, 0.3, 2), rng.uniform(2, 4)])
    w, h, f = 180, 130, 210.0
    cam, lev = leveled_camera(r, t, f, w, h, float(t[2]))
    assert cam.focal_px == pytest.approx(f) and (cam.width, cam.height) == lev.canvas
    centre = -r.T @ t
    assert np.allclose(cam.position, centre, atol=1e-9)  # same camera centre
    pts = rng.uniform(-0.5, 0.5, (50, 3))
    photo = _project_cv(r, t, f, w, h, pts)
    ours, depth = cam.project(pts)
    assert (depth > 0).all()
    # the photo pixel of a point, carried by the levelling (photo -> canvas), is where the camera puts it
    c, s = math.cos(lev.roll), math.sin(lev.roll)
    xa, ya = (photo[:, 0] - w / 2) / f, (photo[:, 1] - h / 2) / f
    x0, y0 = c * xa - s * ya, s * xa + c * ya  # inverse of the canvas -> photo rotation
    carried = np.stack([lev.canvas[0] / 2 + f * x0, lev.canvas[1] / 2 + f * y0], 1)
    assert np.abs(carried - ours).max() < 1e-6


def test_level_image_rotates_content_and_keeps_every_pixel():
    w, h, f = 64, 48, 60.0
    lev = Leveling(math.radians(90), f, w, h, (48, 64))
    mask = np.zeros((h, w), bool)
    mask[5:10, 40:60] = True  # a bar near the right edge, top
    rgb = np.where(mask[..., None], np.float32(0.25), np.float32(1.0)) * np.ones((h, w, 3), np.float32)
    out, m = level_image(rgb, mask, lev)
    assert out.shape == (64, 48, 3) and m.sum() == mask.sum()  # a quarter turn moves pixels exactly
    assert (out[m] == 0.25).all() and (out[~m] == 1.0).all()
    ident = Leveling(0.0, f, w, h, (w, h))
    assert level_image(rgb, mask, ident)[1] is mask


def test_bad_cameras_are_refused():
    with pytest.raises(InputError, match="not a rotation"):
        check_rotation(np.diag([1.0, 1.0, -1.0]), "x.json")
    with pytest.raises(InputError, match="finite 3x3"):
        check_rotation([[1, 0], [0, 1]], "x.json")
    with pytest.raises(InputError, match="in front of the camera"):
        leveled_camera(np.eye(3), np.array([0, 0, 1.0]), 100.0, 10, 10, -1.0)
