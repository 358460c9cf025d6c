"""EscherNet GSO30 vertex Chamfer with trimesh's (position, UV, normal)-split GT vertices (sampling.vertices =
"split", the preset) against welded ones, on the shared GSO objects: the prediction is the GT with Gaussian
vertex noise of 1 % of its size. Run: .venv/bin/python bench/perf/eschernet_seams.py (issue 23, Build 5)."""
import json, sys
from dataclasses import replace
from pathlib import Path
import numpy as np
from svrbench.bench.core.meshio import load_mesh, LoadedMesh
from svrbench.bench.eval.geometry import evaluate_meshes
from svrbench.bench.eval.protocol import load_protocol
from svrbench.datasets.gso import find_gso_mesh

root = Path(sys.argv[1] if len(sys.argv) > 1 else Path(__file__).resolve().parents[3] / "shared" / "data" / "gso")
p = load_protocol("eschernet_gso30").with_overrides(metrics=("chamfer_l1",))
pw = replace(p, sampling=replace(p.sampling, vertices="welded"))
rows = []
for d in sorted(x for x in root.iterdir() if x.is_dir()):
    hit = find_gso_mesh(d)
    if not hit:
        continue
    gt = load_mesh(str(hit[0]), "z-up")
    rng = np.random.default_rng(0)
    ext = (gt.vertices.max(0) - gt.vertices.min(0)).max()
    pred = LoadedMesh(gt.vertices + rng.normal(scale=0.01 * ext, size=gt.vertices.shape), gt.faces, "<noisy>", "y-up")
    a = evaluate_meshes(pred, gt, p)
    b = evaluate_meshes(pred, gt, pw)
    rows.append((d.name, a.notes["points"]["gt"], b.notes["points"]["gt"], a.metrics["chamfer_l1"], b.metrics["chamfer_l1"]))
    print(*rows[-1], flush=True)
r = np.array([x[3] / x[4] - 1 for x in rows]); s = np.array([x[1] / x[2] for x in rows])
print(json.dumps({"n": len(rows), "split_over_welded_count_median": float(np.median(s)), "min": float(s.min()), "max": float(s.max()),
                  "cd_rel_diff_mean": float(r.mean()), "cd_rel_diff_min": float(r.min()), "cd_rel_diff_max": float(r.max())}))
