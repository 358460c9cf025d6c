"""Plain-torch networks behind the learned metrics, with the standard state-dict key names.

- :func:`alexnet_features` / :func:`vgg16_features`: torchvision's ``features`` trunks (keys
  ``features.<i>.weight``/``.bias``, the same indices as torchvision), channel widths settable so
  tests can build small VGGs; ``*_taps`` are the indices after which LPIPS reads features.
- :class:`VisionTransformer`: the CLIP image tower with OpenAI / open_clip naming (``conv1``,
  ``class_embedding``, ``positional_embedding``, ``ln_pre``, ``transformer.resblocks.N.*``,
  ``ln_post``, ``proj``), sizes given explicitly (see :func:`vit_sizes_from_state_dict`).

torch is imported inside functions only; the classes are built lazily by :func:`_classes`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from functools import lru_cache

ALEX_WIDTHS = (64, 192, 384, 256, 256)
ALEX_CONV_IDX = (0, 3, 6, 8, 10)
ALEX_TAPS = (1, 4, 7, 9, 11)  # relu1 .. relu5
VGG16_WIDTHS = (64, 128, 256, 512, 512)
VGG16_CONV_IDX = (0, 2, 5, 7, 10, 12, 14, 17, 19, 21, 24, 26, 28)
VGG16_TAPS = (3, 8, 15, 22, 29)  # relu1_2, relu2_2, relu3_3, relu4_3, relu5_3


def alexnet_features(widths=ALEX_WIDTHS):
    """torchvision ``AlexNet.features`` (an ``nn.Sequential`` of 13 modules)."""
    from torch import nn

    c1, c2, c3, c4, c5 = widths
    return nn.Sequential(
        nn.Conv2d(3, c1, kernel_size=11, stride=4, padding=2), nn.ReLU(),
        nn.MaxPool2d(kernel_size=3, stride=2),
        nn.Conv2d(c1, c2, kernel_size=5, padding=2), nn.ReLU(),
        nn.MaxPool2d(kernel_size=3, stride=2),
        nn.Conv2d(c2, c3, kernel_size=3, padding=1), nn.ReLU(),
        nn.Conv2d(c3, c4, kernel_size=3, padding=1), nn.ReLU(),
        nn.Conv2d(c4, c5, kernel_size=3, padding=1), nn.ReLU(),
        nn.MaxPool2d(kernel_size=3, stride=2),
    )


def vgg16_features(widths=VGG16_WIDTHS):
    """torchvision ``vgg16().features`` (config "D", no batch norm; 31 modules)."""
    from torch import nn

    layers, cin = [], 3
    for stage, reps in enumerate((2, 2, 3, 3, 3)):
        for _ in range(reps):
            layers += [nn.Conv2d(cin, widths[stage], kernel_size=3, padding=1), nn.ReLU()]
            cin = widths[stage]
        layers.append(nn.MaxPool2d(kernel_size=2, stride=2))
    return nn.Sequential(*layers)


def trunk_widths(sd: dict, net: str) -> tuple[int, ...]:
    """Per-tap channel widths read from ``features.<i>.weight`` shapes (KeyError if absent)."""
    if net == "alex":
        return tuple(int(sd[f"features.{i}.weight"].shape[0]) for i in ALEX_CONV_IDX)
    return tuple(int(sd[f"features.{VGG16_CONV_IDX[i]}.weight"].shape[0]) for i in (0, 2, 4, 7, 10))


@dataclass(frozen=True)
class ViTSizes:
    width: int
    layers: int
    patch: int
    grid: int
    mlp_width: int
    out_dim: int

    @property
    def image_size(self) -> int:
        return self.patch * self.grid


def vit_sizes_from_state_dict(sd: dict, prefix: str = "visual.") -> ViTSizes:
    """Architecture sizes of a CLIP image tower, all read from its own tensors."""
    conv = sd[prefix + "conv1.weight"]  # (width, 3, patch, patch)
    pos = sd[prefix + "positional_embedding"]  # (grid² + 1, width)
    blocks = {int(m.group(1)) for k in sd
              if (m := re.match(re.escape(prefix) + r"transformer\.resblocks\.(\d+)\.", k))}
    grid = math.isqrt(int(pos.shape[0]) - 1)
    if grid * grid + 1 != int(pos.shape[0]):
        raise ValueError(f"positional_embedding has {pos.shape[0]} rows, not grid²+1")
    if not blocks or sorted(blocks) != list(range(len(blocks))):
        raise ValueError("transformer.resblocks are missing or not numbered 0..L-1")
    return ViTSizes(
        width=int(conv.shape[0]), layers=len(blocks), patch=int(conv.shape[-1]), grid=grid,
        mlp_width=int(sd[prefix + "transformer.resblocks.0.mlp.c_fc.weight"].shape[0]),
        out_dim=int(sd[prefix + "proj"].shape[1]),
    )


def build_vit(sizes: ViTSizes, heads: int, act: str):
    """An uninitialised CLIP image tower; ``act`` is "quick_gelu" (OpenAI) or "gelu" (laion)."""
    return _classes()["VisionTransformer"](sizes, heads, act)


@lru_cache(maxsize=1)
def _classes() -> dict:
    import torch
    import torch.nn.functional as F
    from torch import nn

    class QuickGELU(nn.Module):
        def forward(self, x):
            return x * torch.sigmoid(1.702 * x)

    class Attention(nn.Module):
        """``nn.MultiheadAttention``-named self-attention, batch first (N, L, D)."""

        def __init__(self, width: int, heads: int):
            super().__init__()
            self.heads = heads
            self.in_proj_weight = nn.Parameter(torch.empty(3 * width, width))
            self.in_proj_bias = nn.Parameter(torch.empty(3 * width))
            self.out_proj = nn.Linear(width, width)

        def forward(self, x):
            n, length, d = x.shape
            q, k, v = F.linear(x, self.in_proj_weight, self.in_proj_bias).chunk(3, dim=-1)
            q, k, v = (t.reshape(n, length, self.heads, d // self.heads).transpose(1, 2)
                       for t in (q, k, v))
            y = F.scaled_dot_product_attention(q, k, v)
            return self.out_proj(y.transpose(1, 2).reshape(n, length, d))

    class Mlp(nn.Module):
        def __init__(self, width: int, hidden: int, act: str):
            super().__init__()
            self.c_fc = nn.Linear(width, hidden)
            self.gelu = QuickGELU() if act == "quick_gelu" else nn.GELU()
            self.c_proj = nn.Linear(hidden, width)

        def forward(self, x):
            return self.c_proj(self.gelu(self.c_fc(x)))

    class ResBlock(nn.Module):
        def __init__(self, width: int, heads: int, hidden: int, act: str):
            super().__init__()
            self.ln_1 = nn.LayerNorm(width)
            self.attn = Attention(width, heads)
            self.ln_2 = nn.LayerNorm(width)
            self.mlp = Mlp(width, hidden, act)

        def forward(self, x):
            x = x + self.attn(self.ln_1(x))
            return x + self.mlp(self.ln_2(x))

    class Transformer(nn.Module):
        def __init__(self, s: ViTSizes, heads: int, act: str):
            super().__init__()
            self.resblocks = nn.ModuleList(
                ResBlock(s.width, heads, s.mlp_width, act) for _ in range(s.layers))

        def forward(self, x):
            for blk in self.resblocks:
                x = blk(x)
            return x

    class VisionTransformer(nn.Module):
        """CLIP image tower: (N,3,S,S) normalised pixels -> (N, out_dim) un-normalised embedding."""

        def __init__(self, s: ViTSizes, heads: int, act: str):
            super().__init__()
            if act not in ("quick_gelu", "gelu"):
                raise ValueError(f"unknown activation {act!r}")
            if heads < 1 or s.width % heads:
                raise ValueError(f"width {s.width} is not divisible into {heads} heads")
            self.sizes = s
            self.conv1 = nn.Conv2d(3, s.width, s.patch, stride=s.patch, bias=False)
            self.class_embedding = nn.Parameter(torch.empty(s.width))
            self.positional_embedding = nn.Parameter(torch.empty(s.grid * s.grid + 1, s.width))
            self.ln_pre = nn.LayerNorm(s.width)
            self.transformer = Transformer(s, heads, act)
            self.ln_post = nn.LayerNorm(s.width)
            self.proj = nn.Parameter(torch.empty(s.width, s.out_dim))

        def forward(self, x):
            x = self.conv1(x).flatten(2).transpose(1, 2)  # (N, grid², width)
            cls = self.class_embedding.to(x.dtype).expand(x.shape[0], 1, -1)
            x = torch.cat([cls, x], dim=1) + self.positional_embedding.to(x.dtype)
            x = self.transformer(self.ln_pre(x))
            return self.ln_post(x[:, 0, :]) @ self.proj

    return {"VisionTransformer": VisionTransformer, "QuickGELU": QuickGELU}
