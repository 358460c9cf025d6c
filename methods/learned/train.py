"""Train the procedural occupancy model on the CPU and export it as ONNX with its training record.

``python -m svrbench.methods.learned.train --id occnet-procedural-ours`` (``make train-base``):
generates (or reads from the cache) the training split of ``data``, holds out its last
``held_out`` shapes, trains :class:`model.OccNet2D3D` with AdamW and a cosine schedule, and writes
``<out>/<id>.onnx``, ``<out>/<id>.json`` (the record: configs, seed, data hash, git commit, loss
curve, held-out IoU and elevation error, the ONNX file's sha256) and ``<out>/<id>.toml`` (the spec
the generic ONNX adapter loads). Loss = BCE(logits, target) + (1 - soft IoU)
+ ``elev_weight`` * smooth-L1(elevation error / 10°); target ``"any"`` (the shipped model: a voxel is
occupied when any of its 2³ sub-points is inside, so thin parts survive at 32³) or ``"fraction"``. Augmentation: a left-right image flip with
the grid's x axis mirrored (the view-aligned frame is mirror-symmetric in x). Deterministic for a
seed: ``torch.manual_seed``, a seeded shuffling generator, deterministic algorithms, fixed threads.
Progress: a tqdm bar on a terminal, else one line per epoch.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .data import DataConfig, ensure_data, occ_fraction

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
NORM_MEAN, NORM_STD = 0.5, 0.5  # every input channel: (x - 0.5) / 0.5


@dataclass(frozen=True)
class TrainConfig:
    id: str = "occnet-procedural-ours"
    data: DataConfig = field(default_factory=DataConfig)
    n_train: int | None = None  # use only the first n_train training shapes (budget sweeps)
    held_out: int = 200
    epochs: int = 16
    batch: int = 32
    lr: float = 2e-3
    weight_decay: float = 1e-4
    elev_weight: float = 0.1
    seed: int = 0
    threads: int = 1
    width: int = 32
    latent: int = 256
    dec_channels: int = 64
    target: str = "any"  # or "fraction" (see _batch); held-out IoU is always against fraction >= 0.5

    def to_dict(self) -> dict:
        d = asdict(self)
        d["data"] = self.data.to_dict()
        return d


def git_commit() -> str:
    here = Path(__file__).resolve().parent
    try:
        c = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=10)
        d = subprocess.run(["git", "status", "--porcelain", "--", "."], cwd=here.parent.parent, capture_output=True,
                           text=True, timeout=10)
        return c.stdout.strip() + ("+dirty" if d.stdout.strip() else "") if c.returncode == 0 else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def sha256_file(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _batch(arrays, idx, n, flip=None, target: str = "fraction"):
    """Normalised inputs (B,4,S,S), targets (B,1,n,n,n) and elevations (B,1). ``target``:
    ``"fraction"`` = the voxel's inside fraction (2³ sub-points); ``"any"`` = 1 where any sub-point is
    inside (thin parts become at least a voxel thick)."""
    import torch

    x = torch.from_numpy(arrays["x"][idx]).permute(0, 3, 1, 2).float() / 255.0
    x = (x - NORM_MEAN) / NORM_STD
    y = torch.from_numpy(occ_fraction(arrays["occ"][idx], n))[:, None]
    if target == "any":
        y = (y > 0).float()
    e = torch.from_numpy(arrays["elevation"][idx])[:, None]
    if flip is not None and bool(flip.any()):
        x[flip] = x[flip].flip(-1)  # image u -> W-1-u
        y[flip] = y[flip].flip(2)  # grid x index i -> n-1-i
    return x, y, e


def loss_fn(logits, elev, y, e, elev_weight: float):
    import torch
    import torch.nn.functional as F

    bce = F.binary_cross_entropy_with_logits(logits, y)
    p = torch.sigmoid(logits)
    inter = (p * y).flatten(1).sum(1)
    union = (p + y - p * y).flatten(1).sum(1)
    iou = (1 - inter / union.clamp_min(1e-6)).mean()
    el = F.smooth_l1_loss(elev / 10.0, e / 10.0)
    return bce + iou + elev_weight * el, (bce.item(), iou.item(), el.item())


def evaluate(model, arrays, idx, n, batch=64) -> dict:
    """Held-out IoU of the thresholded grid (prob > 0.5 vs fraction >= 0.5) and |elevation error| (deg)."""
    import torch

    model.eval()
    ious, errs = [], []
    with torch.no_grad():
        for s in range(0, len(idx), batch):
            x, y, e = _batch(arrays, idx[s:s + batch], n)
            logits, elev = model(x)
            p, t = logits > 0, y >= 0.5
            inter = (p & t).flatten(1).sum(1).float()
            uni = (p | t).flatten(1).sum(1).float().clamp_min(1)
            ious += (inter / uni).tolist()
            errs += (elev - e).abs()[:, 0].tolist()
    return {"n": len(idx), "iou_mean": float(np.mean(ious)), "iou_median": float(np.median(ious)),
            "elevation_abs_err_mean_deg": float(np.mean(errs)), "elevation_abs_err_median_deg": float(np.median(errs))}


def train(cfg: TrainConfig, out_dir: str | Path = WEIGHTS_DIR, cache_dir=None, log=print) -> dict:
    """Run the whole pipeline (module docstring); returns the training record."""
    import torch

    from .model import OccNet2D3D, export_onnx, n_params

    t_start = time.perf_counter()
    code_version = git_commit()  # at the start: the code that trains
    tty = sys.stderr.isatty()
    gen_bar = _progress_fn("data", cfg.data.n_shapes, tty, log)
    arrays, meta = ensure_data(cfg.data, cache_dir, progress=gen_bar)
    t_data = time.perf_counter() - t_start
    n_all = cfg.data.n_shapes
    if not 0 < cfg.held_out < n_all:
        raise ValueError(f"held_out must be in 1..{n_all - 1}")
    val = np.arange(n_all - cfg.held_out, n_all)
    n_tr = n_all - cfg.held_out if cfg.n_train is None else min(int(cfg.n_train), n_all - cfg.held_out)
    n = cfg.data.grid

    seed_torch(cfg)
    model = OccNet2D3D(cfg.data.input_size, n, cfg.width, cfg.latent, cfg.dec_channels)

    def step(idx, flips, g):
        x, y, e = _batch(arrays, idx, n, flips, cfg.target)
        logits, elev = model(x)
        return loss_fn(logits, elev, y, e, cfg.elev_weight)

    def describe(ep, loss, parts, elapsed):
        row = {"epoch": ep, "loss": loss, "bce": parts[0], "soft_iou_loss": parts[1], "elev_smoothl1": parts[2],
               "elapsed_s": elapsed}
        return row, (f"epoch {ep}/{cfg.epochs} loss {loss:.4f} (bce {parts[0]:.4f}, 1-softIoU {parts[1]:.4f}, "
                     f"elev {parts[2]:.4f}) {elapsed:.0f}s")

    curve, t_train = fit_one_cycle(model, cfg, n_tr, step, describe, log, bar=tty)
    metrics = evaluate(model, arrays, val, n)
    log(f"held-out: IoU {metrics['iou_mean']:.3f}, elevation error {metrics['elevation_abs_err_mean_deg']:.2f} deg "
        f"(n={metrics['n']})")

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    onnx_path = out / f"{cfg.id}.onnx"
    export_onnx(model, onnx_path, cfg.data.input_size)
    diff = _onnx_diff(model, onnx_path, arrays, val[:8], n)
    ratio = float(np.median(arrays["radius_over_side"][:n_tr]))
    record = {**record_head(cfg, meta, code_version, torch.__version__, n_params(model), n_tr),
              "n_categories_shapes": int(sum(d["kind"] == "category" for d in meta["shapes"][:n_tr])),
              "loss_curve": curve, "held_out": metrics, "onnx_vs_torch_max_abs_diff": diff,
              "timings_s": {"data": t_data, "train": t_train, "total": time.perf_counter() - t_start},
              "median_radius_over_side": ratio}
    return write_artifacts(onnx_path, record, lambda r: spec_toml(cfg, r), log)


def seed_torch(cfg) -> None:
    """Every trainer's determinism, before its model is built (the initial weights draw from torch's global
    generator): the global seed ``cfg.seed``, ``cfg.threads`` threads, deterministic kernels."""
    import torch

    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    torch.use_deterministic_algorithms(True)


def fit_one_cycle(model, cfg, n_train: int, step, describe, log=print, bar: bool = False) -> tuple[list, float]:
    """Every trainer's loop: AdamW (``cfg.lr``, ``cfg.weight_decay``) under a one-cycle schedule (peak at 15 %)
    for ``cfg.epochs`` epochs of ``cfg.batch`` shapes. One generator seeded with ``cfg.seed`` draws each epoch's
    permutation of the ``n_train`` training shapes, then a flip per shape (p = 0.5), and is handed on to
    ``step(idx, flips, g) -> (loss, parts)``: the batch's mean loss tensor and a tuple of floats (may be empty),
    both averaged over the epoch's shapes. ``describe(epoch, loss, parts, elapsed_s) -> (curve row, log line)``;
    the line is logged unless ``bar`` (a tqdm bar on a TTY) shows the progress. Returns (curve, seconds)."""
    import torch

    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    steps_per_epoch = (n_train + cfg.batch - 1) // cfg.batch
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=cfg.lr, total_steps=cfg.epochs * steps_per_epoch,
                                                pct_start=0.15)
    g = torch.Generator().manual_seed(cfg.seed)
    curve, t0 = [], time.perf_counter()
    pbar = None
    if bar:
        from tqdm import tqdm

        pbar = tqdm(total=cfg.epochs * steps_per_epoch, desc="train", unit="batch")
    for ep in range(cfg.epochs):
        model.train()
        perm = torch.randperm(n_train, generator=g).numpy()
        flips = torch.rand(n_train, generator=g) < 0.5
        tot, parts, seen = 0.0, 0.0, 0
        for s in range(0, n_train, cfg.batch):
            idx = np.sort(perm[s:s + cfg.batch])
            loss, p = step(idx, flips[s:s + cfg.batch], g)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            tot += loss.item() * len(idx)
            parts = parts + np.array(p, dtype=np.float64) * len(idx)
            seen += len(idx)
            if pbar is not None:
                pbar.update(1)
                pbar.set_postfix(epoch=ep + 1, loss=f"{tot / seen:.4f}")
        row, line = describe(ep + 1, tot / seen, parts / seen, time.perf_counter() - t0)
        curve.append(row)
        if pbar is None:
            log(line)
    if pbar is not None:
        pbar.close()
    return curve, time.perf_counter() - t0


def record_head(cfg, meta: dict, code_version: str, torch_version: str, parameters: int, n_train: int) -> dict:
    """The first fields of a training record (both trainers): id, configs, seed, data hashes, code, torch."""
    return {"id": cfg.id, "config": cfg.to_dict(), "seed": cfg.seed, "data_hash": meta["data_hash"],
            "data_config_hash": meta["config_hash"], "code_version": code_version, "torch": torch_version,
            "parameters": parameters, "n_train_shapes": int(n_train)}


def write_artifacts(onnx_path: Path, record: dict, spec, log=print) -> dict:
    """``record`` with the exported ONNX file's facts (name, sha256, bytes, opset) added last, written beside it
    as ``<id>.json``, and ``spec(record)`` (the adapter spec's text) as ``<id>.toml``; returns the record."""
    record["onnx"] = {"file": onnx_path.name, "sha256": sha256_file(onnx_path), "bytes": onnx_path.stat().st_size,
                      "opset": 17}
    json_path, toml_path = (onnx_path.with_name(onnx_path.stem + ext) for ext in (".json", ".toml"))
    json_path.write_text(json.dumps(record, indent=1) + "\n")
    toml_path.write_text(spec(record))
    log(f"wrote {onnx_path} ({record['onnx']['bytes'] / 1e6:.1f} MB), record {json_path}")
    return record


def spec_head(cfg, writer: str, record: dict, input_size: int, fg_ratio: float) -> list[str]:
    """The opening lines of an exported model's adapter spec (both trainers): the model's files and sha256, and
    the ``[input]`` image (RGBA, the training normalisation, white background, the crop's fill)."""
    return [f"# ONNX method spec of {cfg.id} (written by {writer})",
            f'id = "{cfg.id}"', f'model = "{cfg.id}.onnx"', f'record = "{cfg.id}.json"',
            f'sha256 = "{record["onnx"]["sha256"]}"', "",
            "[input]", 'name = "image"', f"size = {input_size}", 'channels = "rgba"',
            f"mean = [{NORM_MEAN}, {NORM_MEAN}, {NORM_MEAN}, {NORM_MEAN}]",
            f"std = [{NORM_STD}, {NORM_STD}, {NORM_STD}, {NORM_STD}]",
            "background = [1.0, 1.0, 1.0]", f"fg_ratio = {fg_ratio}"]


def spec_toml(cfg: TrainConfig, record: dict) -> str:
    """The ONNX adapter spec of the exported model (see ``onnx_spec``)."""
    d = cfg.data
    return "\n".join(spec_head(cfg, "svrbench.methods.learned.train", record, d.input_size, d.fg_ratio) + [
        "",
        "[output]", 'kind = "occupancy_logits"', 'name = "occ_logits"', f"bounds = {d.bounds}",
        "threshold = 0.0", 'frame = "view-aligned"', 'elevation = "elevation"',
        f"radius_over_side = {record['median_radius_over_side']:.4f}  # training median: fitted radius / longest side",
        "", ""])


def _onnx_diff(model, path, arrays, idx, n) -> float:
    import onnxruntime as ort
    import torch

    x, _, _ = _batch(arrays, idx, n)
    with torch.no_grad():
        ref = [t.numpy() for t in model.eval()(x)]
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    got = sess.run(None, {"image": x.numpy()})
    return float(max(np.abs(a - b).max() for a, b in zip(ref, got)))


def _progress_fn(name, total, tty, log):
    if tty:
        from tqdm import tqdm

        bar = tqdm(total=total, desc=name, unit="shape")
        return lambda i, t: (bar.update(1), bar.close() if i == t else None)
    step = max(total // 10, 1)
    return lambda i, t: log(f"{name}: {i}/{t} shapes") if i % step == 0 or i == t else None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--id", default=TrainConfig.id)
    ap.add_argument("--shapes", type=int, default=DataConfig.n_shapes, help="shapes generated (incl. held-out)")
    ap.add_argument("--held-out", type=int, default=TrainConfig.held_out)
    ap.add_argument("--n-train", type=int, default=None, help="train on the first N shapes only")
    ap.add_argument("--epochs", type=int, default=TrainConfig.epochs)
    ap.add_argument("--batch", type=int, default=TrainConfig.batch)
    ap.add_argument("--lr", type=float, default=TrainConfig.lr)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=TrainConfig.threads)
    ap.add_argument("--width", type=int, default=TrainConfig.width)
    ap.add_argument("--latent", type=int, default=TrainConfig.latent)
    ap.add_argument("--dec-channels", type=int, default=TrainConfig.dec_channels)
    ap.add_argument("--target", choices=("fraction", "any"), default=TrainConfig.target)
    ap.add_argument("--out", default=str(WEIGHTS_DIR))
    ap.add_argument("--cache-dir", default=None)
    a = ap.parse_args(argv)
    cfg = TrainConfig(id=a.id, data=DataConfig(n_shapes=a.shapes), n_train=a.n_train, held_out=a.held_out,
                      epochs=a.epochs, batch=a.batch, lr=a.lr, seed=a.seed, threads=a.threads, width=a.width,
                      latent=a.latent, dec_channels=a.dec_channels, target=a.target)
    train(cfg, a.out, a.cache_dir, log=lambda s: print(s, flush=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
