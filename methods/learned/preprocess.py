"""Foreground crop and recentring, the input step of feed-forward image-to-3D models (numpy + PIL).

``crop_to_input(rgb, mask, size, fg_ratio, background)``: the mask's bounding box is cut out as a
square centred on the box centre, with side ``max(box width, box height) / fg_ratio`` pixels (so the
object's longer side spans ``fg_ratio`` of the result), padded with ``background`` where the square
leaves the image, and resized to ``size``² (PIL box filter for RGB, the mask resized the same and
thresholded at 0.5). The same function makes the training inputs and the inference inputs, so a model
sees the same framing whatever the camera's distance or the object's position in the image.
"""

from __future__ import annotations

import numpy as np

from svrbench.bench.core.errors import InputError


def crop_box(mask: np.ndarray, fg_ratio: float) -> tuple[float, float, float]:
    """(centre u, centre v, side) in pixels of the square crop of ``mask`` (H,W) bool."""
    vv, uu = np.nonzero(mask)
    if len(uu) == 0:
        raise InputError("view", "the mask is empty: nothing to crop")
    u0, u1, v0, v1 = uu.min(), uu.max() + 1, vv.min(), vv.max() + 1
    side = max(u1 - u0, v1 - v0) / float(fg_ratio)
    return 0.5 * (u0 + u1), 0.5 * (v0 + v1), max(float(side), 2.0)


def crop_to_input(rgb: np.ndarray, mask: np.ndarray, size: int, fg_ratio: float = 0.85,
                  background=(1.0, 1.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """RGB (size,size,3) float32 in [0,1] (background outside the mask) and mask (size,size) bool."""
    from PIL import Image

    rgb = np.asarray(rgb, dtype=np.float32)
    mask = np.asarray(mask, dtype=bool)
    cu, cv, side = crop_box(mask, fg_ratio)
    h, w = mask.shape
    half = side / 2
    # integer canvas covering the crop square, padded with the background
    u0, v0 = int(np.floor(cu - half)), int(np.floor(cv - half))
    n = int(np.ceil(side)) + 1
    canvas = np.empty((n, n, 4), dtype=np.float32)
    canvas[..., :3] = np.asarray(background, np.float32)
    canvas[..., 3] = 0.0
    su0, sv0, su1, sv1 = max(u0, 0), max(v0, 0), min(u0 + n, w), min(v0 + n, h)
    img = np.where(mask[..., None], rgb, np.asarray(background, np.float32))
    canvas[sv0 - v0:sv1 - v0, su0 - u0:su1 - u0, :3] = img[sv0:sv1, su0:su1]
    canvas[sv0 - v0:sv1 - v0, su0 - u0:su1 - u0, 3] = mask[sv0:sv1, su0:su1]
    box = (cu - half - u0, cv - half - v0, cu + half - u0, cv + half - v0)  # sub-pixel crop square
    out = np.empty((size, size, 4), dtype=np.float32)
    for c in range(4):
        ch = Image.fromarray(canvas[..., c], mode="F")
        out[..., c] = np.asarray(ch.resize((size, size), Image.BOX, box=box), dtype=np.float32)
    m = out[..., 3] > 0.5
    col = np.clip(out[..., :3], 0.0, 1.0)
    col[~m] = np.asarray(background, np.float32)
    return col, m


def to_tensor(rgb: np.ndarray, mask: np.ndarray, channels: str, mean, std) -> np.ndarray:
    """(1,C,S,S) float32 network input: RGB (and the mask as a 4th channel for ``"rgba"``), each
    channel ``(x - mean) / std`` (``mean``/``std`` per channel, length C)."""
    planes = [rgb[..., 0], rgb[..., 1], rgb[..., 2]]
    if channels == "rgba":
        planes.append(mask.astype(np.float32))
    x = np.stack(planes, 0).astype(np.float32)
    m = np.asarray(mean, np.float32).reshape(-1, 1, 1)
    s = np.asarray(std, np.float32).reshape(-1, 1, 1)
    return ((x - m) / s)[None]
