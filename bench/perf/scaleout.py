"""Scale-out timing: metrics-only evaluation (precomputed predictions, an aligned protocol) of generated
items x 3 methods through ``svrbench run``'s runner, with 1 and 2 local pool workers, Ray at 2 workers,
and with the shared GT work off (``SVRBENCH_GT_CACHE=0``) and on (cold and warm disk cache).

    python bench/perf/scaleout.py --items 200 [--protocol one2345_approx] [--modes pool1,pool2,ray2,nogt2,warm2]
        [--overhead 200]

Items are deformed icospheres (random per item, seeded); the three "methods" are precomputed meshes
derived from each GT (noisy; rescaled, yawed and noisy; coarser and smoothed), so every cell needs the
protocol's alignment. Each mode runs in a fresh run folder and (except ``warm``) a fresh cache root.
Prints one Markdown row per mode (wall, cells/s, items/s), the ratios and the executors' own cost per
no-op task (pool and Ray), and writes
``bench/perf/results/scaleout.md``. Records of every mode are compared (timings aside): they must be equal.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import publish  # noqa: E402

METHODS = ("noisy", "yawed", "coarse")


def _deformed(rng, subdiv: int):
    import trimesh

    m = trimesh.creation.icosphere(subdiv, 0.5)
    v = m.vertices
    k = rng.uniform(1, 4, 3)
    ph = rng.uniform(0, 2 * np.pi, 3)
    r = 1 + 0.25 * np.sin(k[0] * v[:, 0] * 4 + ph[0]) * np.cos(k[1] * v[:, 1] * 4 + ph[1]) + 0.1 * np.sin(k[2] * v[:, 2] * 4 + ph[2])
    m.vertices = v * r[:, None] * rng.uniform(0.5, 1.0, 3)
    return m


def generate(root: Path, n: int, seed: int = 0, subdiv: int = 4) -> None:
    """``root/gt/<id>.ply`` and ``root/<method>/<id>.ply`` for ``n`` items."""
    import trimesh

    rng = np.random.default_rng(seed)
    for d in ("gt", *METHODS):
        (root / d).mkdir(parents=True, exist_ok=True)
    for i in range(n):
        iid = f"item{i:04d}"
        gt = _deformed(rng, subdiv)
        gt.export(root / "gt" / f"{iid}.ply")
        scale = float(np.linalg.norm(np.ptp(gt.vertices, 0)))
        noisy = gt.copy()
        noisy.vertices = gt.vertices + rng.normal(0, 0.01 * scale, gt.vertices.shape)
        noisy.export(root / "noisy" / f"{iid}.ply")
        a = rng.uniform(-np.pi, np.pi)
        rot = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
        yawed = gt.copy()
        yawed.vertices = (gt.vertices @ rot.T) * rng.uniform(0.8, 1.2) + rng.normal(0, 0.005 * scale, gt.vertices.shape)
        yawed.export(root / "yawed" / f"{iid}.ply")
        coarse = trimesh.creation.icosphere(max(1, subdiv - 2), 0.5)
        _, idx = gt.kdtree.query(coarse.vertices / 0.5 * np.abs(gt.vertices).max(0))
        coarse.vertices = gt.vertices[idx]
        trimesh.smoothing.filter_laplacian(coarse, iterations=2)
        coarse.export(root / "coarse" / f"{iid}.ply")


def config(root: Path, out: Path, workers: int, protocol: str) -> Path:
    methods = "".join(f'[[methods]]\nid = "precomputed"\nlabel = "{m}"\noptions = {{ root = "{root / m}" }}\n'
                      for m in METHODS)
    cfg = out.with_suffix(".toml")
    cfg.write_text(f'[run]\nout = "{out}"\nworkers = {workers}\nseed = 0\n[dataset]\nname = "folder"\n'
                   f'path = "{root / "gt"}"\n{methods}[protocols]\nnames = ["{protocol}"]\n')
    return cfg


def run_mode(root: Path, work: Path, mode: str, protocol: str, cache: Path) -> dict:
    """One mode: ``pool1``, ``pool2``, ``process2``, ``ray2``, ``nogt2`` (sharing off), ``warm2`` (the
    disk cache of the previous ``pool2``)."""
    from svrbench.bench.eval import gtcache
    from svrbench.bench.harness.backends import make_executor
    from svrbench.bench.harness.config import load_config
    from svrbench.bench.harness.runner import Runner

    workers = int(mode[-1])
    kind = "ray" if mode.startswith("ray") else "process" if mode.startswith("process") else "pool"
    out = work / mode
    os.environ["SVRBENCH_CACHE"] = str(cache if mode.startswith("warm") else work / f"cache_{mode}")
    os.environ[gtcache.ENV] = "0" if mode.startswith("nogt") else "disk"
    cfg = load_config(config(root, out, workers, protocol))
    ex = make_executor(kind, workers)
    t = time.perf_counter()
    ray_init = 0.0
    if kind == "ray":
        import ray

        ray.init(num_cpus=workers, include_dashboard=False, _node_ip_address="127.0.0.1", logging_level="ERROR",
                 log_to_driver=False)
        ray_init = time.perf_counter() - t
    s = Runner(cfg, executor=ex, progress=False).run()
    wall = time.perf_counter() - t - ray_init
    if kind == "ray":
        ray.shutdown()
    return {"mode": mode, "workers": workers, "executor": kind, "wall_s": wall, "ray_init_s": ray_init,
            "cells": sum(s.counts.values()), "counts": s.counts, "stage_s": s.stage_s, "out": out}


def overhead(n: int = 200, workers: int = 2) -> dict:
    """Seconds per no-op task through the pool and through Ray (cluster already started), and Ray's
    cluster start: the executors' own cost per task, which the evaluation timings above cannot resolve."""
    from svrbench.bench.harness.pool import WorkerPool
    from svrbench.bench.harness.rayexec import RayExecutor

    res = {}
    for name, ex in (("pool", WorkerPool(workers)), ("ray", RayExecutor(workers))):
        if name == "ray":
            import ray

            t = time.perf_counter()
            ray.init(num_cpus=workers, include_dashboard=False, _node_ip_address="127.0.0.1", logging_level="ERROR",
                     log_to_driver=False)
            res["ray_init_s"] = time.perf_counter() - t
            list(ex.run(abs, range(workers * 2), lambda t: 60.0))  # start its workers
        t = time.perf_counter()
        out = list(ex.run(abs, range(n), lambda t: 60.0))  # a builtin: importable by every worker
        assert all(o.status == "done" for o in out)
        res[f"{name}_s_per_task"] = (time.perf_counter() - t) / n
        if name == "ray":
            ray.shutdown()
    return res


def comparable(out: Path) -> dict:
    res = {}
    for p in sorted((out / "records").rglob("record.json")):
        r = json.loads(p.read_text())
        r.pop("timings", None)
        r.pop("svrbench", None)
        res[str(p.relative_to(out))] = json.dumps(r, sort_keys=True)
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--items", type=int, default=200)
    ap.add_argument("--protocol", default="one2345_approx")
    ap.add_argument("--modes", default="pool1,pool2,ray2,nogt2,warm2")
    ap.add_argument("--subdiv", type=int, default=4, help="GT icosphere subdivisions (4: 2562 vertices)")
    ap.add_argument("--keep", help="keep the generated meshes and runs in this folder")
    ap.add_argument("--results", default="scaleout.md", help="file name under bench/perf/results")
    ap.add_argument("--overhead", type=int, default=200, help="no-op tasks per executor for the per-task cost (0: skip)")
    a = ap.parse_args(argv)
    os.environ.setdefault("SVRBENCH_MITSUBA_VARIANT", "scalar_rgb")  # geometry only: no renderer probe
    work = Path(a.keep or tempfile.mkdtemp(prefix="svrbench-scaleout-"))
    work.mkdir(parents=True, exist_ok=True)
    root = work / "data"
    t = time.perf_counter()
    generate(root, a.items, subdiv=a.subdiv)
    print(f"generated {a.items} items x {len(METHODS)} methods in {time.perf_counter() - t:.1f} s", flush=True)
    rows, ref = [], None
    for mode in a.modes.split(","):
        r = run_mode(root, work, mode, a.protocol, work / "cache_pool2")
        rec = comparable(r["out"])
        same = "reference" if ref is None else ("identical" if rec == ref else "DIFFERENT")
        ref = ref or rec
        r["records"] = same
        rows.append(r)
        print(f"{mode}: {r['wall_s']:.1f} s, {r['cells']} cells, {r['counts']}, records {same}"
              + (f", ray init {r['ray_init_s']:.1f} s" if r["ray_init_s"] else ""), flush=True)
    by = {r["mode"]: r for r in rows}
    lines = [f"# scale-out: {a.items} generated items x {len(METHODS)} methods, `{a.protocol}`, metrics only",
             "", f"Command: `python bench/perf/scaleout.py --items {a.items} --protocol {a.protocol} --modes {a.modes}"
             f" --results {a.results}`",
             f"Machine: {os.cpu_count()} CPUs, load average at start/end see below; {time.strftime('%Y-%m-%d %H:%M')}",
             "", "| mode | executor | workers | wall s | cells/s | items/s | records |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['mode']} | {r['executor']} | {r['workers']} | {r['wall_s']:.1f} | "
                     f"{r['cells'] / r['wall_s']:.3f} | {a.items / r['wall_s']:.3f} | {r['records']} |")
    lines.append("")
    if "pool1" in by and "pool2" in by:
        lines.append(f"- scaling 1 -> 2 workers: {by['pool1']['wall_s'] / by['pool2']['wall_s']:.2f}x")
    if "ray2" in by and "pool2" in by:
        per_task = (by["ray2"]["wall_s"] - by["pool2"]["wall_s"]) / (a.items * len(METHODS))
        lines.append(f"- Ray at 2 workers vs the pool at 2: {by['pool2']['wall_s'] / by['ray2']['wall_s']:.2f}x "
                     f"(overhead {per_task * 1000:.0f} ms per (method, item) task; "
                     f"cluster start {by['ray2']['ray_init_s']:.1f} s, not counted)")
    if "nogt2" in by and "pool2" in by:
        lines.append(f"- shared GT work on (cold cache) vs off, 2 workers: "
                     f"{by['nogt2']['wall_s'] / by['pool2']['wall_s']:.2f}x")
    if "warm2" in by and "nogt2" in by:
        lines.append(f"- shared GT work, warm disk cache vs off, 2 workers: "
                     f"{by['nogt2']['wall_s'] / by['warm2']['wall_s']:.2f}x")
    if a.overhead:
        o = overhead(a.overhead)
        lines.append(f"- executor cost per no-op task ({a.overhead} tasks, 2 workers): pool "
                     f"{o['pool_s_per_task'] * 1000:.1f} ms, Ray {o['ray_s_per_task'] * 1000:.1f} ms "
                     f"(Ray's overhead {(o['ray_s_per_task'] - o['pool_s_per_task']) * 1000:.1f} ms per task; "
                     f"cluster start {o['ray_init_s']:.1f} s)")
    lines.append(f"- load average now: {open('/proc/loadavg').read().split()[:3]}")
    publish(a.results, lines)
    if not a.keep:
        shutil.rmtree(work, ignore_errors=True)
    return 0 if all(r["records"] != "DIFFERENT" for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
