"""Cost and values of ZeroShape's brute-force grid (zeroshape) beside svrbench's so3 + ICP (zeroshape_so3) on one
shared GSO object (the teapot turned by (70, 20, 10) deg with 1 % vertex noise), 3000 samples, interleaved.
Run: .venv/bin/python bench/perf/zeroshape_grid_cost.py (issue 23, Build 3)."""
import time, json
from pathlib import Path
import numpy as np
from svrbench.bench.core.meshio import load_mesh, LoadedMesh
from svrbench.bench.core.camera import Camera
from svrbench.bench.eval.geometry import evaluate_meshes
from svrbench.bench.eval.protocol import load_protocol
gt = load_mesh("/work/shared/data/gso/Threshold_Porcelain_Teapot_White/model_0.obj" if Path("/work/shared/data/gso/Threshold_Porcelain_Teapot_White/model_0.obj").exists() else str(next(Path("/work/shared/data/gso/Threshold_Porcelain_Teapot_White").glob("*.obj"))), "z-up")
rng = np.random.default_rng(0)
ext = (gt.vertices.max(0) - gt.vertices.min(0)).max()
from scipy.spatial.transform import Rotation
R = Rotation.from_euler("yxz", [70, 20, 10], degrees=True).as_matrix()
pred = LoadedMesh(gt.vertices @ R.T + rng.normal(scale=0.01 * ext, size=gt.vertices.shape), gt.faces, "<p>", "y-up")
cam = Camera(20.0, 40.0, 0.6)
out = {}
for name in ("zeroshape_so3", "zeroshape", "zeroshape_so3", "zeroshape"):
    for n in (3000,):
        p = load_protocol(name).with_overrides(samples=n)
        t = time.perf_counter(); r = evaluate_meshes(pred, gt, p, camera=cam); dt = time.perf_counter() - t
        out.setdefault(name, []).append(dt)
        print(name, n, round(dt, 1), r.metrics["chamfer_l1"], r.metrics["native:chamfer_l1"], r.metrics["fscore"]["0.05"], flush=True)
print(json.dumps(out))
