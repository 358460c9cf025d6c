"""Benchmark: coarse-to-fine :func:`align` against the naive grid of ICPs on real meshes.

Each mesh of ../shared/data (GT frame per collection) is sampled twice (20k points, different
seeds: the prediction and the GT), the prediction gets Gaussian noise (``--noise``, in units of the
longest side), a random yaw, a scale in 0.3–3 and a small translation (seeded); both are then
normalised as the protocol does (bbox centred, longest side 1) and aligned. Prints per-mesh rows
and a summary (median time, ratio, F-score@0.05) and writes them to bench/perf/results/align.md.

    .venv/bin/python bench/perf/align.py [--meshes 4] [--naive-points 5000] [--crop 0.2 --skip-naive]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from svrbench.bench.core.similarity import Similarity, bbox_fit
from svrbench.bench.eval.align import AlignSettings, align, apply, naive_grid_align
from svrbench.datasets import load_mesh

from _common import RESULTS, SHARED_DATA as DATA  # noqa: E402  (script directory on sys.path)
FRAMES = {"gso": "z-up", "furniture": "y-up", "classic": "y-up"}




def normalise(p: np.ndarray) -> np.ndarray:
    return bbox_fit(p.min(0), p.max(0)).apply(p)


def fscore(a: np.ndarray, b: np.ndarray, t: float = 0.05) -> float:
    from scipy.spatial import cKDTree

    pa = np.mean(cKDTree(b).query(a, workers=-1)[0] <= t)
    pb = np.mean(cKDTree(a).query(b, workers=-1)[0] <= t)
    return 0.0 if pa + pb == 0 else float(100 * 2 * pa * pb / (pa + pb))


def pick_meshes(n: int) -> list[tuple[str, str, Path]]:
    """Round-robin over collections (gso, classic, furniture) in manifest order."""
    man = json.loads((DATA / "manifest.json").read_text())
    by: dict[str, list] = {}
    for e in man:
        if e["collection"] in FRAMES and e.get("mesh"):
            frame = "z-up" if e["id"] == "3D_Dollhouse_TablePurple" else FRAMES[e["collection"]]
            by.setdefault(e["collection"], []).append((e["id"], frame, DATA / e["collection"] / e["id"] / e["mesh"]))
    out, i = [], 0
    while len(out) < n and any(i < len(v) for v in by.values()):
        for c in ("gso", "classic", "furniture"):
            if i < len(by.get(c, [])) and len(out) < n:
                out.append(by[c][i])
        i += 1
    return out


def case(path: Path, frame: str, rng: np.random.Generator, points: int, noise: float, crop: float = 0.0):
    import trimesh

    m = load_mesh(path, frame=frame)
    tm = trimesh.Trimesh(m.vertices, m.faces, process=False)
    gt = normalise(trimesh.sample.sample_surface(tm, points, seed=int(rng.integers(1 << 31)))[0])
    pred = normalise(trimesh.sample.sample_surface(tm, points, seed=int(rng.integers(1 << 31)))[0])
    pred = pred + rng.normal(0.0, noise, pred.shape)
    if crop > 0:  # a missing part: drop the pred points farthest along a random horizontal direction
        a = rng.uniform(0, 2 * np.pi)
        proj = pred @ [np.cos(a), 0.0, np.sin(a)]
        pred = pred[proj <= np.quantile(proj, 1.0 - crop)]
    yaw, scale = float(rng.uniform(0, 360)), float(np.exp(rng.uniform(np.log(0.3), np.log(3.0))))
    pred = scale * pred @ Similarity.yaw(yaw).rotation.T + rng.uniform(-0.1, 0.1, 3)
    return normalise(pred), gt, yaw, scale


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--meshes", type=int, default=4)
    ap.add_argument("--points", type=int, default=20000)
    ap.add_argument("--naive-points", type=int, default=5000, help="ICP points per naive-grid run")
    ap.add_argument("--noise", type=float, default=0.005)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--crop", type=float, default=0.0, help="fraction of the pred cut away (a missing part)")
    ap.add_argument("--skip-naive", action="store_true", help="only the two align variants")
    ap.add_argument("--out", type=Path, default=RESULTS / "align.md")
    args = ap.parse_args(argv)
    if not (DATA / "manifest.json").exists():
        print(f"no shared data at {DATA}", file=sys.stderr)
        return 2
    rng = np.random.default_rng(args.seed)
    fast, paper = AlignSettings(), AlignSettings(criterion="inliers")
    naive = AlignSettings(final_points=args.naive_points)
    rows = []
    header = "| mesh | yaw° | scale | align s | align F | align(inliers) s | align(inliers) F | naive s | naive F | ratio |"
    print(header)
    for mid, frame, path in pick_meshes(args.meshes):
        pred, gt, yaw, scale = case(path, frame, rng, args.points, args.noise, args.crop)
        r = {"mesh": mid, "yaw": yaw, "scale": scale}
        for key, fn, st in (("fast", align, fast), ("paper", align, paper), ("naive", naive_grid_align, naive)):
            if key == "naive" and args.skip_naive:
                r[key + "_s"], r[key + "_f"] = float("nan"), float("nan")
                continue
            t0 = time.perf_counter()
            a = fn(pred, gt, settings=st)
            r[key + "_s"] = time.perf_counter() - t0
            r[key + "_f"] = fscore(apply(a, pred), gt)
        r["ratio"] = r["naive_s"] / r["fast_s"]
        rows.append(r)
        line = (f"| {mid} | {yaw:.0f} | {scale:.2f} | {r['fast_s']:.2f} | {r['fast_f']:.2f} | {r['paper_s']:.2f} | "
                f"{r['paper_f']:.2f} | {r['naive_s']:.1f} | {r['naive_f']:.2f} | {r['ratio']:.0f}× |")
        print(line, flush=True)
        r["line"] = line
    med = lambda k: statistics.median(x[k] for x in rows)  # noqa: E731
    summary = (f"| **median** ({len(rows)} meshes) | | | {med('fast_s'):.2f} | {med('fast_f'):.2f} | {med('paper_s'):.2f} | "
               f"{med('paper_f'):.2f} | {med('naive_s'):.1f} | {med('naive_f'):.2f} | "
               f"{med('naive_s') / med('fast_s'):.0f}× |")
    print(summary)
    cmd = "PYTHONPATH= .venv/bin/python bench/perf/align.py " + " ".join(argv if argv is not None else sys.argv[1:])
    text = "\n".join([
        "# Alignment: coarse-to-fine `align` vs naive grid of ICPs", "",
        f"Command: `{cmd.strip()}`  ",
        f"Machine: {platform.machine()} {platform.system()}, 2-core CPU shared with other jobs (timings noisy), "
        f"Python {platform.python_version()}.", "",
        f"Per mesh: two independent {args.points}-point samples (pred gets N(0, {args.noise}) noise), random yaw, "
        "scale 0.3–3 and ±0.1 translation on the pred, both normalised (bbox centre, longest side 1). "
        f"`align` = default AlignSettings (the certified search of bench/eval/align.py: 5 scales × 36 yaws swept, "
        f"the best starts to convergence, basins compared exactly, criterion fscore); `align(inliers)` = the same with "
        f"criterion \"inliers\"; naive = the same ICP from all 5 × 36 = 180 starts on {args.naive_points} points each, "
        "pick best fscore. F = F-score@0.05 in percent (<=), both ways, on all points.",
        "", header, "|" + "---|" * 10, *[r["line"] for r in rows], summary])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
