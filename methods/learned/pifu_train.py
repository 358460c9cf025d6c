"""Train the pixel-aligned model on the CPU and export it as ONNX with its training record.

``python -m svrbench.methods.learned.pifu_train`` (``make train-pifu``): generates (or reads from the
cache) ``pifu_data``'s set, holds out its last ``held_out`` shapes, trains
:class:`pifu_model.PixelAlignedOcc` with AdamW and a one-cycle schedule on ``points`` random query
points per shape and step (BCE on inside / outside), and writes ``<out>/<id>.onnx``, ``<id>.json``
(configs, seed, data hash, git commit, loss curve, held-out point accuracy and IoU, torch vs
onnxruntime difference, the ONNX sha256) and ``<id>.toml`` (the spec the ONNX adapter loads; output
kind ``query_logits``). Augmentation: a left-right image flip with the points' x and the view's o_u
negated (the frame is mirror-symmetric in x). Deterministic for a seed, like ``train``.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from .data import DataConfig
from .pifu_data import CAM_DIST, PifuDataConfig, ensure_data
from .train import (NORM_MEAN, NORM_STD, WEIGHTS_DIR, _progress_fn, fit_one_cycle, git_commit, record_head, seed_torch,
                    spec_head, write_artifacts)


@dataclass(frozen=True)
class PifuTrainConfig:
    id: str = "pifu-procedural-ours"
    data: PifuDataConfig = field(default_factory=PifuDataConfig)
    held_out: int = 200
    epochs: int = 48
    batch: int = 16
    points: int = 1024
    uniform_share: float = 0.5  # of each step's points, drawn from the uniform ones
    recolour: float = 0.0  # probability of the appearance augmentation (``recolour``) per image and step
    lr: float = 2e-3
    weight_decay: float = 1e-4
    seed: int = 0
    threads: int = 1
    width: int = 32
    feat: int = 64
    hidden: int = 128
    grid: int = 64  # inference query grid side (the spec's output.grid)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["data"] = self.data.to_dict()
        return d


def recolour(x, g, p: float):
    """Appearance augmentation, in place on normalised images (B,4,S,S): each image with probability
    ``p`` gets, inside its mask, a random smooth colour field (a (3,k,k) uniform draw, k in 2..16,
    bilinearly upsampled) blended over its RGB with weight U(0.3, 1) -- texture and unlit albedo the
    flat-coloured, Lambert-shaded training views lack (scanned objects have both)."""
    import torch
    import torch.nn.functional as F

    b, _, s, _ = x.shape
    pick = torch.rand(b, generator=g) < p
    k = 2 ** torch.randint(1, 5, (b,), generator=g)
    w = 0.3 + 0.7 * torch.rand(b, generator=g)
    for i in torch.nonzero(pick)[:, 0].tolist():
        field = torch.rand(1, 3, int(k[i]), int(k[i]), generator=g) * 2 - 1
        field = F.interpolate(field, size=(s, s), mode="bilinear", align_corners=False)[0]
        inside = x[i, 3:4] > 0
        x[i, :3] = torch.where(inside, (1 - w[i]) * x[i, :3] + w[i] * field, x[i, :3])
    return x


def _batch(arrays, idx, n_points, g=None, flip=None, n_near=None, uniform_share=0.5, recolour_p=0.0):
    """Normalised images (B,4,S,S), views (B,4), points (B,P,3), labels (B,P): ``n_points`` random
    points per shape (``g``: a torch generator; ``uniform_share`` of them from the last ``P - n_near``
    stored points, the uniform ones, the rest from the near-surface ones), or all of them when ``g`` is None."""
    import torch

    x = (torch.from_numpy(arrays["x"][idx]).permute(0, 3, 1, 2).float() / 255.0 - NORM_MEAN) / NORM_STD
    view = torch.from_numpy(arrays["view"][idx]).float()
    pts = torch.from_numpy(arrays["points"][idx].astype(np.float32))
    lab = torch.from_numpy(arrays["inside"][idx]).float()
    if g is not None:
        n_all = pts.shape[1]
        n_near = int(round(0.75 * n_all)) if n_near is None else n_near
        n_u = int(round(n_points * uniform_share))
        sel = torch.stack([torch.cat([torch.randperm(n_near, generator=g)[:n_points - n_u],
                                      n_near + torch.randperm(n_all - n_near, generator=g)[:n_u]]) for _ in idx])
        pts = torch.gather(pts, 1, sel[..., None].expand(-1, -1, 3))
        lab = torch.gather(lab, 1, sel)
    if flip is not None and bool(flip.any()):
        x[flip] = x[flip].flip(-1)
        pts[flip, :, 0] = -pts[flip, :, 0]
        view[flip, 2] = -view[flip, 2]
    if g is not None and recolour_p > 0:
        recolour(x, g, recolour_p)
    return x, view, pts, lab


def evaluate(model, arrays, idx, batch=16) -> dict:
    """Held-out point accuracy and IoU (logit > 0 vs inside), over all stored points, and on the
    uniform ones alone (the last (1 - near_fraction) of each shape's points)."""
    import torch

    model.eval()
    acc, ious, ious_u = [], [], []
    n_near = None
    with torch.no_grad():
        for s in range(0, len(idx), batch):
            x, v, p, y = _batch(arrays, idx[s:s + batch], 0)
            pred = model(x, v, p) > 0
            t = y > 0.5
            n_near = n_near or int(round(p.shape[1] * 0.75))
            acc += (pred == t).float().mean(1).tolist()
            for a, b, out in ((pred, t, ious), (pred[:, n_near:], t[:, n_near:], ious_u)):
                out += ((a & b).sum(1).float() / (a | b).sum(1).clamp_min(1).float()).tolist()
    return {"n": len(idx), "point_accuracy": float(np.mean(acc)), "point_iou_mean": float(np.mean(ious)),
            "uniform_point_iou_mean": float(np.mean(ious_u))}


def train(cfg: PifuTrainConfig, out_dir=WEIGHTS_DIR, cache_dir=None, log=print) -> dict:
    """Run the whole pipeline (module docstring); returns the training record."""
    import torch
    import torch.nn.functional as F

    from .pifu_model import PixelAlignedOcc, export_onnx
    from .model import n_params

    t_start = time.perf_counter()
    code_version = git_commit()
    tty = sys.stderr.isatty()
    n_all = cfg.data.base.n_shapes
    arrays, meta = ensure_data(cfg.data, cache_dir, progress=_progress_fn("data", n_all, tty, log))
    t_data = time.perf_counter() - t_start
    if not 0 < cfg.held_out < n_all:
        raise ValueError(f"held_out must be in 1..{n_all - 1}")
    n_tr = n_all - cfg.held_out
    val = np.arange(n_tr, n_all)
    n_near = int(round(cfg.data.n_points * cfg.data.near_fraction))

    seed_torch(cfg)
    model = PixelAlignedOcc(cfg.data.base.input_size, cfg.width, cfg.feat, cfg.hidden)

    def step(idx, flips, g):
        x, v, p, y = _batch(arrays, idx, cfg.points, g, flips, n_near, cfg.uniform_share, cfg.recolour)
        return F.binary_cross_entropy_with_logits(model(x, v, p), y), ()

    def describe(ep, loss, parts, elapsed):
        return ({"epoch": ep, "bce": loss, "elapsed_s": elapsed},
                f"epoch {ep}/{cfg.epochs} bce {loss:.4f} {elapsed:.0f}s")

    curve, t_train = fit_one_cycle(model, cfg, n_tr, step, describe, log)
    metrics = evaluate(model, arrays, val)
    log(f"held-out: point accuracy {metrics['point_accuracy']:.4f}, IoU {metrics['point_iou_mean']:.3f} "
        f"(uniform points {metrics['uniform_point_iou_mean']:.3f}, n={metrics['n']})")

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    onnx_path = out / f"{cfg.id}.onnx"
    export_onnx(model, onnx_path, cfg.data.base.input_size)
    diff = onnx_diff(model, onnx_path, arrays, val[:4])
    record = {**record_head(cfg, meta, code_version, torch.__version__, n_params(model), n_tr),
              "loss_curve": curve, "held_out": metrics, "onnx_vs_torch_max_abs_diff": diff,
              "timings_s": {"data": t_data, "train": t_train, "total": time.perf_counter() - t_start}}
    return write_artifacts(onnx_path, record, lambda r: spec_toml(cfg, r), log)


def spec_toml(cfg: PifuTrainConfig, record: dict) -> str:
    """The ONNX adapter spec of the exported model (see ``onnx_spec``)."""
    d = cfg.data.base
    return "\n".join(spec_head(cfg, "svrbench.methods.learned.pifu_train", record, d.input_size, d.fg_ratio) + [
        'view = "view"', 'points = "points"', "",
        "[output]", 'kind = "query_logits"', 'name = "occ_logits"', f"bounds = {cfg.data.bounds}",
        f"grid = {cfg.grid}", "upsample = 1", "threshold = 0.0", 'frame = "view-aligned"',
        f"radius_over_side = {CAM_DIST}  # the model frame's camera distance (pifu_data.CAM_DIST)",
        "", ""])


def onnx_diff(model, path, arrays, idx) -> float:
    import onnxruntime as ort
    import torch

    x, v, p, _ = _batch(arrays, idx, 0)
    with torch.no_grad():
        ref = model.eval()(x, v, p).numpy()
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    got = sess.run(None, {"image": x.numpy(), "view": v.numpy(), "points": p.numpy()})[0]
    return float(np.abs(ref - got).max())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    c = PifuTrainConfig()
    ap.add_argument("--id", default=c.id)
    ap.add_argument("--shapes", type=int, default=c.data.base.n_shapes, help="shapes generated (incl. held-out)")
    ap.add_argument("--held-out", type=int, default=c.held_out)
    ap.add_argument("--epochs", type=int, default=c.epochs)
    ap.add_argument("--batch", type=int, default=c.batch)
    ap.add_argument("--points", type=int, default=c.points, help="query points per shape and step")
    ap.add_argument("--uniform-share", type=float, default=c.uniform_share)
    ap.add_argument("--recolour", type=float, default=c.recolour, help="appearance augmentation probability")
    ap.add_argument("--lr", type=float, default=c.lr)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=c.threads)
    ap.add_argument("--width", type=int, default=c.width)
    ap.add_argument("--out", default=str(WEIGHTS_DIR))
    ap.add_argument("--cache-dir", default=None)
    a = ap.parse_args(argv)
    data = replace(c.data, base=DataConfig(n_shapes=a.shapes))
    cfg = replace(c, id=a.id, data=data, held_out=a.held_out, epochs=a.epochs, batch=a.batch, points=a.points, uniform_share=a.uniform_share, recolour=a.recolour,
                  lr=a.lr, seed=a.seed, threads=a.threads, width=a.width)
    train(cfg, a.out, a.cache_dir, log=lambda s: print(s, flush=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
