"""Renderer benchmarks (results in bench/perf/results/render.md).

(a) One-2-3-45 24-view rig, 256^2, 16 spp, one synthetic object (--object, default chair_00): scene built once (sensor swapped per view)
    vs the scene reloaded for every view; ratio of total times.
(b) Error against run time: PSNR (sRGB composited on white) of n-spp renders vs a 1024-spp reference,
    n = 1, 2, 4, ..., 256, with the time per frame.
(c) The dispatch guard (scene._keep_two_shape_instances) on vs off: the same 24 views in two fresh
    processes, time per view and the largest pixel difference between the two image sets.
(d) ``--batch`` (results in results/render_batch.md): the 24-view rig one view per mitsuba call
    (``render``) against all views in batched calls (``render_views``: a batch sensor), at 128 and 256 px,
    8 and 32 spp, interleaved rounds, frames/s; the PSNR between the two image sets beside the PSNR
    between two per-view renders with different seeds (the render noise); and the render cost of one
    ``bench_images`` prediction as images.py renders it before (24 views + the reference at 8 spp, one call
    each) and now (the 24 views batched, the reference at the reference's 64 spp).

Run: .venv/bin/python bench/perf/render.py [--data ../shared/data] [--object ID] [--only-a] [--only-c] [--batch]
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

from svrbench.bench.core.camera import Camera
from svrbench.bench.render.mitsuba import RenderScene
from svrbench.bench.render.rigs import rig_spec
from svrbench.metrics.image import composite, psnr

from _common import SHARED_DATA  # noqa: E402  (script directory on sys.path)


_LINES: list[str] = []
RESULTS = Path(__file__).with_name("results") / "render.md"


def out(line: str) -> None:
    """Print a result line and keep it for bench/perf/results/render.md."""
    print(line, flush=True)
    _LINES.append(line)


def write_results() -> None:
    import sys

    cmd = " ".join([".venv/bin/python bench/perf/render.py", *sys.argv[1:]])
    RESULTS.write_text("# Renderer benchmarks (raw output; discussion in BENCHMARKS.md)\n\nCommand: `" + cmd
                       + "`\n\n```\n" + "\n".join(_LINES) + "\n```\n")


def rig_cameras(scene: RenderScene, size: int) -> list[Camera]:
    from svrbench.bench.render.rigs import rig_cameras as _rc

    return _rc("one2345_24", scene.bounds, size=size)[0]


def bench_reuse(mesh: Path, size=256, spp=16, outputs=("rgb", "alpha"), sampler="independent", repeats=3) -> dict:
    """Medians over ``repeats`` interleaved rounds of: built once (build + 24 renders) and reloaded per view."""
    import statistics

    def load():
        return RenderScene.from_file(mesh, sampler=sampler)

    scene = load()
    cams = rig_cameras(scene, size)
    scene.render(cams[0], spp=spp, outputs=outputs)  # warm-up (kernel compilation, shared by both cases)
    once, reload, build_only = [], [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        scene = load()
        for i, cam in enumerate(cams):
            scene.render(cam, spp=spp, seed=i, outputs=outputs)
        once.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        for i, cam in enumerate(cams):  # honest baseline: read the file, build the scene, render
            load().render(cam, spp=spp, seed=i, outputs=outputs)
        reload.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        for _ in cams:
            load()
        build_only.append(time.perf_counter() - t0)
    med = statistics.median
    return {"variant": scene.variant, "once_s": med(once), "reload_s": med(reload), "ratio": med(reload) / med(once),
            "build_only_s": med(build_only)}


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
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            r = scene.render(cam, spp=n, seed=7)
            times.append(time.perf_counter() - t0)
        rows.append((n, psnr(composite(r.rgb_srgb, r.alpha), ref_img), sorted(times)[1]))
        n *= 2
    return r.integrator, rows


def guard_worker(mesh: str, guard: str, out: str, size=256, spp=16) -> None:
    """(c) in a fresh process: render the 24 views with the dispatch guard on or off; save images + time."""
    import numpy as np

    from svrbench.bench.render import mitsuba as S

    if guard == "off":
        S._keep_two_shape_instances = lambda mi: None
    sc = RenderScene.from_file(mesh)
    cams = rig_cameras(sc, size)
    sc.render(cams[0], spp=spp)  # warm-up
    t0 = time.perf_counter()
    imgs = [sc.render(c, spp=spp, seed=i).rgb_linear for i, c in enumerate(cams)]
    np.savez(out, imgs=np.stack(imgs), seconds=time.perf_counter() - t0)


def bench_guard(mesh: Path, repeats: int = 3) -> dict:
    import subprocess
    import sys
    import tempfile

    import numpy as np

    res = {"on": [], "off": []}
    with tempfile.TemporaryDirectory() as d:
        for r in range(repeats):  # interleaved, so load changes hit both
            for g in ("off", "on"):
                out = f"{d}/{g}{r}.npz"
                subprocess.run([sys.executable, __file__, "--guard-worker", g, str(mesh), out], check=True)
                z = np.load(out)
                res[g].append((float(z["seconds"]), z["imgs"]))
    diff = max(float(np.abs(a[1] - b[1]).max()) for a, b in zip(res["on"], res["off"]))
    med = {g: float(np.median([t for t, _ in v])) for g, v in res.items()}
    return {"on_s": med["on"], "off_s": med["off"], "ratio": med["off"] / med["on"], "max_abs_diff": diff}


def main():
    import sys

    if len(sys.argv) == 5 and sys.argv[1] == "--guard-worker":
        guard_worker(sys.argv[3], sys.argv[2], sys.argv[4])
        return
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(SHARED_DATA))
    ap.add_argument("--object", default="chair_00", help="synthetic object id for (a) (synthetic set, seed 0)")
    a, _ = ap.parse_known_args()
    data = Path(a.data)
    import svrbench.datasets  # noqa: F401  (import order)
    from svrbench.datasets.synthetic import load_synthetic

    synth = {i.id: i for i in load_synthetic(0).items()}[a.object]
    spot = data / "classic" / "spot" / "spot.obj"
    stool = data / "furniture" / "painted_wooden_stool" / "painted_wooden_stool_1k.gltf"
    out(f"machine: {platform.machine()} {platform.processor() or ''}, python {platform.python_version()}")
    if "--batch" in sys.argv:
        return bench_batch_report(Path(synth.gt_path), a.object, synth.camera)
    if "--only-c" in sys.argv:
        bench_guard_report(Path(synth.gt_path), a.object)
        return write_results()
    passes = (("rgb+alpha, 16 spp", {}), ("alpha+depth AOV-only, 4 spp", {"spp": 4, "outputs": ("alpha", "depth")}),
              ("pixel-centre alpha (grid, 1 spp; the mask cross-check)", {"spp": 1, "outputs": ("alpha",), "sampler": "grid"}))
    for label, kw in passes:
        r = bench_reuse(Path(synth.gt_path), **kw)
        out(f"(a) one2345_24 rig, 24 views 256^2 {label}, synthetic {a.object}, variant {r['variant']}")
        out(f"    scene built once: {r['once_s']:.2f} s total ({1000 * r['once_s'] / 24:.0f} ms/view)")
        out(f"    reloaded per view: {r['reload_s']:.2f} s total ({1000 * r['reload_s'] / 24:.0f} ms/view)")
        out(f"    ratio reload / once: {r['ratio']:.2f}x (scene builds alone: {1000 * r['build_only_s'] / 24:.1f} ms each)")
    if "--only-a" in sys.argv:
        return write_results()
    bench_guard_report(Path(synth.gt_path), a.object)
    for name, mesh in (("spot.obj (diffuse, textured)", spot), ("painted_wooden_stool (glTF PBR, 3 textures)", stool)):
        if not mesh.exists():
            continue
        integ, rows = bench_spp(mesh)
        out(f"(b) {name}: {integ}; PSNR vs 1024 spp, 256^2")
        out("    spp | PSNR dB | s/frame")
        for n, p, dt in rows:
            out(f"    {n:4d} | {p:7.2f} | {dt:.3f}")
    if spot.exists():
        r = bench_reuse(spot)
        out(f"(a') the same on spot.obj (5.8k faces, 1k texture), rgb+alpha 16 spp: once {1000 * r['once_s'] / 24:.0f} ms/view, "
            f"reloaded {1000 * r['reload_s'] / 24:.0f} ms/view, ratio {r['ratio']:.2f}x")
    write_results()


def bench_guard_report(mesh: Path, name: str) -> None:
    g = bench_guard(mesh)
    out(f"(c) dispatch guard, one2345_24 rig, 24 views 256^2 rgb+alpha 16 spp, synthetic {name}, medians of 3 processes each")
    out(f"    guard off: {1000 * g['off_s'] / 24:.1f} ms/view; on: {1000 * g['on_s'] / 24:.1f} ms/view; "
          f"ratio {g['ratio']:.2f}x; max |image difference| {g['max_abs_diff']:.3g}")


def _median_rounds(fns: dict, rounds: int) -> dict:
    """Median seconds of each callable over ``rounds`` interleaved rounds (A B A B ...)."""
    import statistics

    times: dict = {k: [] for k in fns}
    for _ in range(rounds):
        for k, f in fns.items():
            t0 = time.perf_counter()
            f()
            times[k].append(time.perf_counter() - t0)
    return {k: statistics.median(v) for k, v in times.items()}


def bench_batch_report(mesh: Path, name: str, ref_cam: Camera, rounds: int = 3) -> None:
    import numpy as np

    from svrbench.bench.render.mitsuba import BATCH_SAMPLES

    global _LINES, RESULTS
    _LINES, RESULTS = [], RESULTS.with_name("render_batch.md")
    scene = RenderScene.from_file(mesh)
    out(f"machine: {platform.machine()}, {__import__('os').cpu_count()} cores, shared with other jobs; variant {scene.variant}")
    out(f"(d) one2345_24 rig (24 views), synthetic {name}, rgb+alpha, independent sampler; medians of {rounds} "
        f"interleaved rounds; batch = render_views (BATCH_SAMPLES {BATCH_SAMPLES} samples a call)")
    out("    size | spp | per-view frames/s | batched frames/s | speed-up | PSNR batched vs per-view | PSNR per-view seed 0 vs 1")

    def img(r):
        return composite(r.rgb_srgb, r.alpha)

    for size in (128, 256):
        cams = rig_cameras(scene, size)
        for spp in (8, 32):
            scene.render_views(cams, spp=spp)  # warm-up: kernels of both paths
            scene.render(cams[0], spp=spp)
            t = _median_rounds({"view": lambda: [scene.render(c, spp=spp) for c in cams],
                                "batch": lambda: scene.render_views(cams, spp=spp)}, rounds)
            per = [img(scene.render(c, spp=spp)) for c in cams]
            per1 = [img(scene.render(c, spp=spp, seed=1)) for c in cams]
            bat = [img(r) for r in scene.render_views(cams, spp=spp)]
            p_new = np.mean([psnr(a, b) for a, b in zip(bat, per)])
            p_noise = np.mean([psnr(a, b) for a, b in zip(per1, per)])
            out(f"    {size:4d} | {spp:3d} | {24 / t['view']:17.1f} | {24 / t['batch']:16.1f} | {t['view'] / t['batch']:7.2f}x "
                f"| {p_new:24.2f} | {p_noise:.2f}")
    # one bench_images prediction, as images.py renders it
    cams = rig_cameras(scene, 128)
    ref = ref_cam.resized(256)

    def before():
        [scene.render(c, spp=8, outputs=("rgb", "alpha", "mask")) for c in cams]
        scene.render(ref, spp=8, outputs=("rgb", "alpha", "mask"))

    def after():
        scene.render_views(cams, spp=8, outputs=("rgb", "alpha", "mask"))
        scene.render_views([ref], spp=64, outputs=("rgb", "alpha", "mask"))

    before(), after()
    t = _median_rounds({"before": before, "after": after}, rounds)
    out(f"(e) one bench_images prediction (24 views 128^2 8 spp + the 256^2 reference view, rgb+alpha+mask): before "
        f"(one call a view, reference at 8 spp) {t['before']:.2f} s, now (views batched, reference at 64 spp) "
        f"{t['after']:.2f} s: {t['before'] / t['after']:.2f}x")
    write_results()


if __name__ == "__main__":
    main()
