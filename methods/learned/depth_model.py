"""The two-depth network (torch; training, export and tests only -- inference runs ONNX).

``TwoDepthNet``: input ``image`` (B,4,S,S) (the cropped RGB + mask of ``preprocess``, normalised); output
``depth`` (B,2,S,S): the near and far surface depth of each crop pixel's ray, along the view axis
relative to the origin of ``pifu_data``'s camera-normalised frame, in model units (``depth_data``).

A U-Net: a 3x3 convolution block at S x S, stride-2 blocks (3x3, BatchNorm, ReLU) doubling the width up
to 8x down to 4x4, a global code of the 4x4 level (a linear layer, ReLU) added back to it, then bilinear
2x upsampling, concatenation with the encoder level of the same size and a 3x3 block, up to S x S; a
1x1 convolution gives the centre ``c`` and a raw thickness ``r``. Near = ``c - h``, far = ``c + h`` with
``h = softplus(r) * SCALE``, so far >= near by construction.

``mask_only``: the RGB channels are set to 0 before the first layer, so the prediction depends on
the silhouette alone (appearance cannot mislead it; the input signature stays (B,4,S,S)).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

SCALE = 0.25  # model units per unit of raw output (an object's depth extent is about 1)


def _block(ci, co, stride):
    return nn.Sequential(nn.Conv2d(ci, co, 3, stride, 1, bias=False), nn.BatchNorm2d(co), nn.ReLU(inplace=True))


class TwoDepthNet(nn.Module):
    def __init__(self, input_size: int = 64, width: int = 32, latent: int = 256, in_channels: int = 4,
                 mask_only: bool = False):
        super().__init__()
        self.mask_only = mask_only
        n_down = int(round(math.log2(input_size / 4)))
        if 4 * 2 ** n_down != input_size:
            raise ValueError(f"input_size must be 4 * 2^k, got {input_size}")
        chans = [width * min(2 ** i, 8) for i in range(n_down + 1)]
        self.stem = _block(in_channels, chans[0], 1)
        self.down = nn.ModuleList([_block(chans[i], chans[i + 1], 2) for i in range(n_down)])
        self.code = nn.Sequential(nn.Flatten(), nn.Linear(chans[-1] * 16, latent), nn.ReLU(inplace=True),
                                  nn.Linear(latent, chans[-1] * 16))
        self.up = nn.ModuleList([_block(chans[i + 1] + chans[i], chans[i], 1) for i in reversed(range(n_down))])
        self.head = nn.Conv2d(chans[0], 2, 1)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        if self.mask_only:
            image = torch.cat([torch.zeros_like(image[:, :-1]), image[:, -1:]], 1)
        h = self.stem(image)
        skips = [h]
        for d in self.down:
            h = d(h)
            skips.append(h)
        h = h + self.code(h).view(h.shape)
        for up, skip in zip(self.up, reversed(skips[:-1])):
            h = F.interpolate(h, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            h = up(torch.cat([h, skip], 1))
        raw = self.head(h)
        c = raw[:, 0:1] * SCALE
        half = F.softplus(raw[:, 1:2]) * SCALE
        return torch.cat([c - half, c + half], 1)


def export_onnx(model: nn.Module, path, input_size: int, opset: int = 17) -> None:
    """Write ``model`` (eval mode) as ONNX: input ``image`` (B,4,S,S), output ``depth`` (B,2,S,S); batch
    dynamic; initializers keep ``state_dict`` names."""
    model.eval()
    torch.onnx.export(model, (torch.zeros(1, 4, input_size, input_size),), str(path), input_names=["image"],
                      output_names=["depth"], dynamic_axes={"image": {0: "batch"}, "depth": {0: "batch"}},
                      opset_version=opset, dynamo=False, training=torch.onnx.TrainingMode.PRESERVE,
                      do_constant_folding=False)
