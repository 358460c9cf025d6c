"""Convention cross-check: mitsuba alpha (>= 0.5) vs the rasteriser's pixel-centre mask, same camera.

For every synthetic object and every view of every rig (reference, one2345_24, syncdreamer_16, metta),
the object normalised as the rig says (bench/render/rigcams.py moves the cameras; the same code path
``svrbench render --normalize`` uses), one mitsuba scene and one raster scene per object, sensors swapped.
Mitsuba renders the alpha-only pass (no BSDF sampling) at ``SIZE``² with ``SPP`` spp of the
``multijitter`` sampler: with the default independent sampler at 64 spp, Monte Carlo noise alone
flips up to ~0.7 % of the pixels of a thin chair's silhouette (IoU 0.992); stratified samples bring
that noise down so the check measures the convention (pixel footprint, orientation, fov, clipping).

Run: .venv/bin/python bench/crosscheck_masks.py [--size 256] [--spp 64] [--seed 0]
Prints the minimum IoU per rig and writes bench/results/crosscheck.md.
"""

from __future__ import annotations

import argparse
import hashlib
import time
from pathlib import Path

RIGS = ("reference", "one2345_24", "syncdreamer_16", "metta")
SIZE = 256
SPP = 64
SAMPLER = "multijitter"


def subset_views(item_id: str, rig: str, n: int, k: int = 2) -> list[int]:
    """A deterministic subset of ``k`` of a rig's ``n`` view indices for one object (all when n <= k)."""
    if n <= k:
        return list(range(n))
    h = int.from_bytes(hashlib.sha256(f"{item_id}/{rig}".encode()).digest()[:8], "little")
    step = n // k
    return [(h + i * step) % n for i in range(k)]


def object_ious(item, rigs=RIGS, size: int = SIZE, spp: int = SPP, views=None, seed: int = 0,
                sampler: str = SAMPLER) -> list[tuple]:
    """[(rig, view index, IoU, raster mask pixels)] for one dataset Item. ``views(item_id, rig, n)``
    picks view indices (default: all)."""
    import numpy as np

    from svrbench.bench.raster import RasterScene
    from svrbench.bench.render.rigcams import rig_cameras
    from svrbench.bench.render.scene import RenderScene
    from svrbench.metrics.image import mask_iou

    scene = RenderScene.from_file(item.gt_path, frame=item.gt_frame, sampler=sampler)
    raster = RasterScene.from_file(item.gt_path, frame=item.gt_frame)
    rows = []
    for rig in rigs:
        cams, _ = rig_cameras(rig, scene.bounds, size=size, reference_camera=item.camera, seed=seed)
        idx = range(len(cams)) if views is None else views(item.id, rig, len(cams))
        for i in idx:
            alpha = scene.render(cams[i], spp=spp, outputs=("alpha",), seed=i).alpha
            mask = raster.render(cams[i], outputs=("mask",)).mask
            rows.append((rig, int(i), mask_iou(alpha >= 0.5, mask), int(np.count_nonzero(mask))))
    return rows


def main() -> None:
    import platform

    from svrbench.datasets.synthetic import load_synthetic

    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=SIZE)
    ap.add_argument("--spp", type=int, default=SPP)
    ap.add_argument("--seed", type=int, default=0, help="dataset seed (and the metta rig's seed)")
    ap.add_argument("--sampler", default=SAMPLER, choices=("multijitter", "independent"))
    ap.add_argument("--out", default=str(Path(__file__).with_name("results") / "crosscheck.md"))
    a = ap.parse_args()
    ds = load_synthetic(a.seed)
    t0 = time.perf_counter()
    rows = []
    for it in ds.items():
        rows += [(it.id, *r) for r in object_ious(it, size=a.size, spp=a.spp, seed=a.seed, sampler=a.sampler)]
    dt = time.perf_counter() - t0
    lines = ["# Mask convention cross-check: mitsuba alpha >= 0.5 vs rasterised pixel-centre mask", "",
             f"Command: `.venv/bin/python bench/crosscheck_masks.py --size {a.size} --spp {a.spp} --seed {a.seed} "
             f"--sampler {a.sampler}`",
             f"Machine: {platform.machine()} CPU (2 cores, shared with other jobs); {len(rows)} views, {dt:.0f} s.",
             f"Mitsuba alpha-only pass, {a.spp} spp, sampler `{a.sampler}`, {a.size}²; objects normalised as each rig says "
             "(cameras moved, bench/render/rigcams.py).", "",
             "| rig | views | min IoU | at (object, view) | mean IoU | views < 0.99 |", "|---|---|---|---|---|---|"]
    for rig in RIGS:
        rr = [r for r in rows if r[1] == rig]
        worst = min(rr, key=lambda r: r[3])
        line = (f"| {rig} | {len(rr)} | {worst[3]:.4f} | {worst[0]}, {worst[2]} | {sum(r[3] for r in rr) / len(rr):.4f} "
                f"| {sum(r[3] < 0.99 for r in rr)} |")
        lines.append(line)
        print(line, flush=True)
    Path(a.out).write_text("\n".join(lines) + "\n")
    print(f"{len(rows)} views in {dt:.0f} s; wrote {a.out}")


if __name__ == "__main__":
    main()
