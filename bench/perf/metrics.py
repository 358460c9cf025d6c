"""Benchmarks for the geometry metrics (writes bench/perf/results/metrics.md).

1. Chamfer + F-score at 100k x 100k: svrbench.metrics vs a bare two-way scipy cKDTree query on
   the same points (medians of repeats, ratio; target <= 1.5x).
2. Error against run time of the sampled estimator: Chamfer-L1 and F-score@0.01/0.05 (GT centred,
   longest side 1) at 1k..1M samples against a 4M-sample reference, a few meshes, several seeds.

    .venv/bin/python bench/perf/metrics.py [--quick | --overhead-only] [--out bench/perf/results/metrics.md]
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from svrbench.metrics import chamfer_l1, fscore, nn_distances, sample_surface

from _common import RESULTS, SHARED_DATA as SHARED  # noqa: E402  (script directory on sys.path)
MESHES = [("classic", "stanford_bunny", "bunny.obj", "y-up"), ("classic", "spot", "spot.obj", "y-up"),
          ("gso", "Threshold_Porcelain_Teapot_White", "model_0.obj", "z-up"),
          ("classic", "armadillo", "armadillo.obj", "y-up")]


def _bare(p: np.ndarray, g: np.ndarray, ts) -> tuple[float, list[float]]:
    from scipy.spatial import cKDTree

    d1, _ = cKDTree(g).query(p, workers=-1)
    d2, _ = cKDTree(p).query(g, workers=-1)
    cd = 0.5 * (d1.mean() + d2.mean())
    fs = []
    for t in ts:
        pr, rc = 100 * np.mean(d1 <= t), 100 * np.mean(d2 <= t)
        fs.append(2 * pr * rc / (pr + rc) if pr + rc > 0 else 0.0)
    return cd, fs


def _ours(p: np.ndarray, g: np.ndarray, ts) -> tuple[float, list[float]]:
    nn = nn_distances(p, g)
    return chamfer_l1(nn), [v.fscore for v in fscore(nn, ts).values()]


def bench_overhead(repeats: int) -> list[str]:
    """Ours vs a bare two-way cKDTree on the same 100k x 100k points: a prediction near the GT sphere, and one
    off it (a smaller sphere inside: every query is ~0.1 from the other surface, cKDTree's slow case)."""
    rng = np.random.default_rng(0)
    x = rng.normal(size=(100_000, 3))
    g = 0.5 * x / np.linalg.norm(x, axis=1, keepdims=True)
    cases = {"near (1.02x scale + noise 0.005)": g * 1.02 + rng.normal(scale=0.005, size=g.shape),
             "off the surface (0.8x scale, 0.1 inside)": g[rng.permutation(len(g))] * 0.8}
    ts = [0.01, 0.02, 0.05]
    lines = ["## 1. Chamfer-L1 + F-score (3 thresholds), 100k x 100k points", "",
             f"{repeats} interleaved repeats per case; same points; results identical (checked).", "",
             "| prediction | implementation | median s | min s | max s |", "|---|---|---|---|---|"]
    ratios = []
    for case, p in cases.items():
        times = {"bare": [], "ours": []}
        res = {}
        for _ in range(repeats):
            for name, fn in (("bare", _bare), ("ours", _ours)):  # interleaved: same load for both
                t = time.perf_counter()
                res[name] = fn(p, g, ts)
                times[name].append(time.perf_counter() - t)
        assert res["bare"][0] == res["ours"][0] and np.allclose(res["bare"][1], res["ours"][1], rtol=1e-14, atol=0)
        mb, mo = statistics.median(times["bare"]), statistics.median(times["ours"])
        ratios.append(f"{case}: {mo / mb:.2f}x")
        lines += [f"| {case} | bare scipy cKDTree, both ways (default build) | {mb:.3f} | {min(times['bare']):.3f} | {max(times['bare']):.3f} |",
                  f"| {case} | svrbench.metrics nn_distances + chamfer_l1 + fscore | {mo:.3f} | {min(times['ours']):.3f} | {max(times['ours']):.3f} |"]
    lines += ["", f"**ratio ours / bare: {'; '.join(ratios)}** (target <= 1.5x)", ""]
    print("\n".join(lines))
    return lines


def _load(coll, ident, fname, frame):
    from svrbench.bench.core.meshio import load_mesh

    m = load_mesh(SHARED / coll / ident / fname, frame=frame)
    from svrbench.bench.core.similarity import bbox_fit

    return bbox_fit(*m.bounds()).apply(m.vertices), m.faces


def _procedural():
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=4)
    return [("icosphere", 0.5 * s.vertices, s.faces)]


def _predict(v: np.ndarray) -> np.ndarray:
    """A plausible 'prediction': anisotropic scale, shift and a smooth bump (CD-L1 ~ 0.01)."""
    return v * [1.04, 0.97, 1.0] + [0.008, -0.006, 0.004] + 0.02 * np.sin(6 * v[:, 1:2]) * [1, 0, 0]


def _estimate(pv, pf, gv, gf, n, seed):
    t = time.perf_counter()
    a = sample_surface(pv, pf, n, seed=2 * seed)
    b = sample_surface(gv, gf, n, seed=2 * seed + 1)
    nn = nn_distances(a.points, b.points)
    cd = chamfer_l1(nn)
    f = fscore(nn, [0.01, 0.05])
    return cd, f[0.01].fscore, f[0.05].fscore, time.perf_counter() - t


def bench_convergence(counts, ref_n, seeds, meshes) -> list[str]:
    lines = [f"## 2. Error against run time (reference: {ref_n:,} samples each, seed 999)", "",
             "Error = |estimate - reference| (Chamfer-L1 in longest-side-1 units; F in percentage "
             f"points); mean ± std over seeds {list(seeds)} (1M: first two); time = median wall time of "
             "sampling both surfaces + NN both ways + metrics. Prediction = GT with a 4 % anisotropic "
             "scale, a 0.01 shift and a 0.02 smooth bump.", ""]
    table = {}
    for name, gv, gf in meshes:
        pv = _predict(gv)
        t0 = time.perf_counter()
        ref = _estimate(pv, gf, gv, gf, ref_n, 999)
        tref = time.perf_counter() - t0
        print(f"{name}: ref CD-L1={ref[0]:.5f} F@0.01={ref[1]:.2f} F@0.05={ref[2]:.2f} ({tref:.1f}s)")
        lines += [f"### {name} ({len(gf):,} faces): reference CD-L1 = {ref[0]:.5f}, F@0.01 = {ref[1]:.2f}, "
                  f"F@0.05 = {ref[2]:.2f} (reference took {tref:.1f} s)", "",
                  "| samples | time s | CD-L1 error (rel %) | F@0.01 error (pp) | F@0.05 error (pp) |",
                  "|---|---|---|---|---|"]
        for n in counts:
            use = seeds if n < 1_000_000 else seeds[:2]  # 1M: two seeds keep the run under 5 min
            runs = np.array([_estimate(pv, gf, gv, gf, n, s) for s in use])
            err = np.abs(runs[:, :3] - np.array(ref[:3]))
            rel = 100 * err[:, 0] / ref[0]
            table.setdefault(n, []).append((rel.mean(), err[:, 1].mean(), err[:, 2].mean(), np.median(runs[:, 3])))
            lines.append(f"| {n:,} | {np.median(runs[:, 3]):.3f} | {rel.mean():.2f} ± {rel.std():.2f} | "
                         f"{err[:, 1].mean():.2f} ± {err[:, 1].std():.2f} | {err[:, 2].mean():.3f} ± {err[:, 2].std():.3f} |")
            print(lines[-1])
        lines.append("")
    lines += ["### Mean over meshes", "", "| samples | time s | CD-L1 error (rel %) | F@0.01 error (pp) | F@0.05 error (pp) |",
              "|---|---|---|---|---|"]
    for n, rows in table.items():
        m = np.mean(rows, axis=0)
        lines.append(f"| {n:,} | {m[3]:.3f} | {m[0]:.2f} | {m[1]:.2f} | {m[2]:.3f} |")
    lines.append("")
    print("\n".join(lines[-len(table) - 4:]))
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, meshes, counts; 1M reference")
    ap.add_argument("--out", default=str(RESULTS / "metrics.md"))
    ap.add_argument("--overhead-only", action="store_true", help="part 1 only (writes results/metrics_overhead.md)")
    args = ap.parse_args(argv)
    if args.overhead_only:
        (RESULTS / "metrics_overhead.md").write_text("\n".join(
            ["# Geometry metrics: ours vs bare cKDTree", "", f"Command: `python bench/perf/metrics.py --overhead-only`; "
             f"{platform.machine()}, {__import__('os').cpu_count()} cores; {time.strftime('%Y-%m-%d %H:%M')}", ""]
            + bench_overhead(5)))
        return 0
    if args.quick:
        repeats, counts, ref_n, seeds, nmesh = 3, [1_000, 3_000, 10_000, 30_000, 100_000], 1_000_000, (0, 1), 2
    else:
        repeats, counts = 5, [1_000, 3_000, 10_000, 30_000, 100_000, 300_000, 1_000_000]
        ref_n, seeds, nmesh = 4_000_000, (0, 1, 2), 3
    t0 = time.perf_counter()
    lines = ["# Geometry metrics benchmarks", "",
             f"Machine: {platform.machine()} CPU, {__import__('os').cpu_count()} cores, shared with other jobs "
             f"(loaded); Python {platform.python_version()}, numpy {np.__version__}.",
             f"Command: `.venv/bin/python bench/perf/metrics.py{' --quick' if args.quick else ''}`", ""]
    lines += bench_overhead(repeats)
    if (SHARED / "manifest.json").exists():
        meshes = [(m[1], *_load(*m)) for m in MESHES[:nmesh]]
    else:
        meshes = _procedural()
    lines += bench_convergence(counts, ref_n, seeds, meshes)
    lines += [f"Total run time: {time.perf_counter() - t0:.0f} s.", ""]
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text("\n".join(lines))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
