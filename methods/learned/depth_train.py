"""Train the two-depth model on the CPU and export it as ONNX with its training record.

``python -m svrbench.methods.learned.depth_train`` (``make train-depth``): generates (or reads from the
cache) ``depth_data``'s set, holds out its last ``held_out`` shapes, trains :class:`depth_model.TwoDepthNet`
with AdamW and a one-cycle schedule (L1 on the near and far depths of the crop pixels whose ray hits the
shape), and writes ``<out>/<id>.onnx``, ``<id>.json`` (configs, seed, data hash, git commit, loss curve,
held-out depth errors, torch vs onnxruntime difference, the ONNX sha256) and ``<id>.toml`` (the spec the
ONNX adapter loads; output kind ``depth_interval``). Augmentation: a left-right flip of the image and its
depth maps (the frame is mirror-symmetric in x; depths do not change), ``recolour`` (``pifu_train``), and
``unlit``: with that probability an image's RGB inside its mask becomes its mean colour there (a flat,
unshaded object: scanned objects are shown unlit). ``mask_only`` trains a silhouette-only network.
Deterministic for a seed, like ``train``.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from .data import DataConfig
from .depth_data import DepthDataConfig, ensure_data
from .pifu_data import CAM_DIST
from .pifu_train import recolour
from .train import (NORM_MEAN, NORM_STD, WEIGHTS_DIR, _progress_fn, fit_one_cycle, git_commit, record_head, seed_torch,
                    spec_head, write_artifacts)


@dataclass(frozen=True)
class DepthTrainConfig:
    id: str = "depthhull-procedural-ours"
    data: DepthDataConfig = field(default_factory=DepthDataConfig)
    held_out: int = 200
    epochs: int = 30
    batch: int = 16
    recolour: float = 0.0
    unlit: float = 0.0
    mask_only: bool = False
    lr: float = 2e-3
    weight_decay: float = 1e-4
    seed: int = 0
    threads: int = 1
    width: int = 32
    grid: int = 112  # inference lattice side (the spec's output.grid)
    bounds: float = 0.7  # the lattice spans [-bounds, bounds]^3 model units

    def to_dict(self) -> dict:
        d = asdict(self)
        d["data"] = self.data.to_dict()
        return d


def _batch(arrays, idx, flip=None):
    """Normalised images (B,4,S,S), depths (B,2,S,S) and hit masks (B,1,S,S)."""
    import torch

    x = (torch.from_numpy(arrays["x"][idx]).permute(0, 3, 1, 2).float() / 255.0 - NORM_MEAN) / NORM_STD
    depth = torch.from_numpy(arrays["depth"][idx].astype(np.float32))
    hit = torch.from_numpy(arrays["hit"][idx])[:, None].float()
    if flip is not None and bool(flip.any()):
        x[flip], depth[flip], hit[flip] = x[flip].flip(-1), depth[flip].flip(-1), hit[flip].flip(-1)
    return x, depth, hit


def unlit(x, g, p: float):
    """In place on normalised images (B,4,S,S): with probability ``p`` an image's RGB inside its mask is set
    to its mean there (the shading removed)."""
    import torch

    pick = torch.rand(x.shape[0], generator=g) < p
    for i in torch.nonzero(pick)[:, 0].tolist():
        inside = x[i, 3:4] > 0
        if bool(inside.any()):
            mean = (x[i, :3] * inside).sum((1, 2), keepdim=True) / inside.sum()
            x[i, :3] = torch.where(inside, mean, x[i, :3])
    return x


def masked_l1(pred, target, hit):
    """Mean |pred - target| over the hit pixels of both maps (model units)."""
    return ((pred - target).abs() * hit).sum() / (2 * hit.sum()).clamp_min(1.0)


def evaluate(model, arrays, idx, batch=32) -> dict:
    """Held-out mean absolute error of near, far and thickness over hit pixels (model units)."""
    import torch

    model.eval()
    err = np.zeros(3)
    n = 0.0
    with torch.no_grad():
        for s in range(0, len(idx), batch):
            x, d, hit = _batch(arrays, idx[s:s + batch])
            p = model(x)
            h = hit[:, 0]
            for k, (a, b) in enumerate(((p[:, 0], d[:, 0]), (p[:, 1], d[:, 1]),
                                        (p[:, 1] - p[:, 0], d[:, 1] - d[:, 0]))):
                err[k] += float(((a - b).abs() * h).sum())
            n += float(h.sum())
    return {"n": len(idx), "near_mae": err[0] / n, "far_mae": err[1] / n, "thickness_mae": err[2] / n,
            "units": "model units (camera at distance 1.45 from the origin; an object's longest side is about 1)"}


def train(cfg: DepthTrainConfig, out_dir=WEIGHTS_DIR, cache_dir=None, log=print) -> dict:
    """Run the whole pipeline (module docstring); returns the training record."""
    import torch

    from .depth_model import TwoDepthNet, export_onnx
    from .model import n_params

    t_start = time.perf_counter()
    code_version = git_commit()
    n_all = cfg.data.base.n_shapes
    arrays, meta = ensure_data(cfg.data, cache_dir, progress=_progress_fn("data", n_all, sys.stderr.isatty(), log))
    t_data = time.perf_counter() - t_start
    if not 0 < cfg.held_out < n_all:
        raise ValueError(f"held_out must be in 1..{n_all - 1}")
    n_tr = n_all - cfg.held_out
    val = np.arange(n_tr, n_all)

    seed_torch(cfg)
    model = TwoDepthNet(cfg.data.base.input_size, cfg.width, mask_only=cfg.mask_only)

    def step(idx, flips, g):
        x, d, hit = _batch(arrays, idx, flips)
        if cfg.recolour > 0:
            recolour(x, g, cfg.recolour)
        if cfg.unlit > 0:
            unlit(x, g, cfg.unlit)
        return masked_l1(model(x), d, hit), ()

    def describe(ep, loss, parts, elapsed):
        return ({"epoch": ep, "l1": loss, "elapsed_s": elapsed},
                f"epoch {ep}/{cfg.epochs} l1 {loss:.4f} {elapsed:.0f}s")

    curve, t_train = fit_one_cycle(model, cfg, n_tr, step, describe, log)
    metrics = evaluate(model, arrays, val)
    log(f"held-out: near {metrics['near_mae']:.4f}, far {metrics['far_mae']:.4f}, thickness "
        f"{metrics['thickness_mae']:.4f} (model units, n={metrics['n']})")

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    onnx_path = out / f"{cfg.id}.onnx"
    export_onnx(model, onnx_path, cfg.data.base.input_size)
    diff = onnx_diff(model, onnx_path, arrays, val[:4])
    record = {**record_head(cfg, meta, code_version, torch.__version__, n_params(model), n_tr),
              "loss_curve": curve, "held_out": metrics, "onnx_vs_torch_max_abs_diff": diff,
              "timings_s": {"data": t_data, "train": t_train, "total": time.perf_counter() - t_start}}
    return write_artifacts(onnx_path, record, lambda r: spec_toml(cfg, r), log)


def spec_toml(cfg: DepthTrainConfig, record: dict) -> str:
    """The ONNX adapter spec of the exported model (see ``onnx_spec``)."""
    d = cfg.data.base
    return "\n".join(spec_head(cfg, "svrbench.methods.learned.depth_train", record, d.input_size, d.fg_ratio) + [
        "",
        "[output]", 'kind = "depth_interval"', 'name = "depth"', f"bounds = {cfg.bounds}", f"grid = {cfg.grid}",
        'frame = "view-aligned"',
        f"radius_over_side = {CAM_DIST}  # the model frame's camera distance (pifu_data.CAM_DIST)",
        "", ""])


def onnx_diff(model, path, arrays, idx) -> float:
    import onnxruntime as ort
    import torch

    x, _, _ = _batch(arrays, idx)
    with torch.no_grad():
        ref = model.eval()(x).numpy()
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return float(np.abs(ref - sess.run(None, {"image": x.numpy()})[0]).max())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    c = DepthTrainConfig()
    ap.add_argument("--id", default=c.id)
    ap.add_argument("--shapes", type=int, default=c.data.base.n_shapes, help="shapes generated (incl. held-out)")
    ap.add_argument("--blobs", type=float, default=0.0, help="fraction of smooth superquadric unions (data.blob_fraction)")
    ap.add_argument("--held-out", type=int, default=c.held_out)
    ap.add_argument("--epochs", type=int, default=c.epochs)
    ap.add_argument("--batch", type=int, default=c.batch)
    ap.add_argument("--recolour", type=float, default=c.recolour, help="appearance augmentation probability")
    ap.add_argument("--unlit", type=float, default=c.unlit, help="flat-colour (unshaded) augmentation probability")
    ap.add_argument("--mask-only", action="store_true", help="a silhouette-only network (RGB ignored)")
    ap.add_argument("--lr", type=float, default=c.lr)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=c.threads)
    ap.add_argument("--width", type=int, default=c.width)
    ap.add_argument("--out", default=str(WEIGHTS_DIR))
    ap.add_argument("--cache-dir", default=None)
    a = ap.parse_args(argv)
    cfg = replace(c, id=a.id, data=DepthDataConfig(base=DataConfig(n_shapes=a.shapes, blob_fraction=a.blobs)), held_out=a.held_out,
                  epochs=a.epochs, batch=a.batch, recolour=a.recolour, unlit=a.unlit, mask_only=a.mask_only, lr=a.lr,
                  seed=a.seed, threads=a.threads, width=a.width)
    train(cfg, a.out, a.cache_dir, log=lambda s: print(s, flush=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
