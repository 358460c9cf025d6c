"""Renderer benchmarks (results in bench/results/render.md).

(a) One-2-3-45 24-view rig, 256^2, 16 spp, one synthetic object (--object, default chair_00): scene built once (sensor swapped per view)
    vs the scene reloaded for every view; ratio of total times.
(b) Error against run time: PSNR (sRGB composited on white) of n-spp renders vs a 1024-spp reference,
    n = 1, 2, 4, ..., 256, with the time per frame.

Run: .venv/bin/python bench/bench_render.py [--data ../shared/data] [--object ID] [--only-a]
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

from svrbench.bench.camera import Camera
from svrbench.bench.render.scene import RenderScene
from svrbench.bench.rigs import rig_spec
from svrbench.metrics.image import composite, psnr


def rig_cameras(scene: RenderScene, size: int) -> list[Camera]:
    from svrbench.bench.render.rigcams import rig_cameras as _rc

    return _rc("one2345_24", scene.bounds, size=size)[0]


def bench_reuse(mesh: Path, size=256, spp=16, outputs=("rgb", "alpha")) -> dict:
    t0 = time.perf_counter()
    scene = RenderScene.from_file(mesh)
    cams = rig_cameras(scene, size)
    build = time.perf_counter() - t0
    scene.render(cams[0], spp=spp, outputs=outputs)  # warm-up (kernel compilation, shared by both cases)
    t0 = time.perf_counter()
    scene = RenderScene.from_file(mesh)
    for i, cam in enumerate(cams):
        scene.render(cam, spp=spp, seed=i, outputs=outputs)
    once = time.perf_counter() - t0
    t0 = time.perf_counter()
    for i, cam in enumerate(cams):  # honest baseline: read the file, build the scene, render
        RenderScene.from_file(mesh).render(cam, spp=spp, seed=i, outputs=outputs)
    reload = time.perf_counter() - t0
    t0 = time.perf_counter()
    for i in range(len(cams)):
        RenderScene.from_file(mesh)
    build_only = time.perf_counter() - t0
    return {"variant": scene.variant, "build_s": build, "once_s": once, "reload_s": reload, "ratio": reload / once,
            "build_only_s": build_only}


def bench_spp(mesh: Path, size=256, ref_spp=1024, max_spp=256) -> tuple[str, list[tuple[int, float, float]]]:
    scene = RenderScene.from_file(mesh)
    s, c = rig_spec("one2345_24").normalize.transform(*scene.bounds)
    cam = Camera(30.0, 30.0, 1.3 / s, 49.1, size, size, tuple(c))
    ref = scene.render(cam, spp=ref_spp, seed=12345)
    ref_img = composite(ref.rgb_srgb, ref.alpha)
    scene.render(cam, spp=1)  # warm-up
    rows = []
    n = 1
    while n <= max_spp:
        t0 = time.perf_counter()
        r = scene.render(cam, spp=n, seed=7)
        dt = time.perf_counter() - t0
        rows.append((n, psnr(composite(r.rgb_srgb, r.alpha), ref_img), dt))
        n *= 2
    return r.integrator, rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(Path(__file__).resolve().parents[2] / "shared" / "data"))
    ap.add_argument("--object", default="chair_00", help="synthetic object id for (a) (synthetic set, seed 0)")
    a, _ = ap.parse_known_args()
    data = Path(a.data)
    import svrbench.datasets  # noqa: F401  (import order)
    from svrbench.datasets.synthetic import load_synthetic

    synth = {i.id: i for i in load_synthetic(0).items()}[a.object]
    spot = data / "classic" / "spot" / "spot.obj"
    stool = data / "furniture" / "painted_wooden_stool" / "painted_wooden_stool_1k.gltf"
    print(f"machine: {platform.machine()} {platform.processor() or ''}, python {platform.python_version()}")
    for label, kw in (("rgb+alpha, 16 spp", {}), ("alpha+depth AOV-only, 4 spp", {"spp": 4, "outputs": ("alpha", "depth")})):
        r = bench_reuse(Path(synth.gt_path), **kw)
        print(f"(a) one2345_24 rig, 24 views 256^2 {label}, synthetic {a.object}, variant {r['variant']}")
        print(f"    scene built once: {r['once_s']:.2f} s total ({1000 * r['once_s'] / 24:.0f} ms/view)")
        print(f"    reloaded per view: {r['reload_s']:.2f} s total ({1000 * r['reload_s'] / 24:.0f} ms/view)")
        print(f"    ratio reload / once: {r['ratio']:.2f}x (scene builds alone: {1000 * r['build_only_s'] / 24:.1f} ms each)")
    if "--only-a" in __import__("sys").argv:
        return
    for name, mesh in (("spot.obj (diffuse, textured)", spot), ("painted_wooden_stool (glTF PBR, 3 textures)", stool)):
        if not mesh.exists():
            continue
        integ, rows = bench_spp(mesh)
        print(f"(b) {name}: {integ}; PSNR vs 1024 spp, 256^2")
        print("    spp | PSNR dB | s/frame")
        for n, p, dt in rows:
            print(f"    {n:4d} | {p:7.2f} | {dt:.3f}")


if __name__ == "__main__":
    main()
