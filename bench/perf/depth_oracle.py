"""Where a two-depth model's error lies: in its front surface, its thickness, or both.

Its carve is scored with its own near / far depths, with the true front surface under its own thickness, with
its own front under the true thickness, and with both true (the GT ray-cast at the reference view); with its
depth errors on each set.

Each item's reference view goes through the model once (``OnnxMethod``'s crop and network); the true depths
are ``depth_data.near_far`` of the GT mesh placed in the model frame by the view's camera
(``pifu_data.to_model_frame``), so they are exactly what the training labels would be for that object. Crop
pixels whose true ray misses the GT (the mask's rim) keep the prediction. Front and thickness are swapped
rather than near and far because a depth offset common to both maps only moves the shape, which the
protocol's alignment undoes, while a true near under a shifted predicted far changes the thickness. Each of
the four depth pairs is carved, meshed and placed by the adapter's own code and scored under
``one2345_approx`` (F@0.05, CD-L1). ``--ensemble``: the prediction is the mean of several models' maps.
Depth errors: mean |pred - true| over the crop pixels inside the mask whose true ray hits, model units (the
training record's held-out figures are the same quantity on procedural shapes).

Run: .venv/bin/python bench/perf/depth_oracle.py [--spec methods/learned/weights/depthhull-procedural-ours.toml]
[--ensemble a.toml,b.toml] [--gso ../shared/data/gso] [--sets gso,synthetic]
[--out bench/perf/results/depth_oracle_<id>.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

SOURCES = ("pred", "true_front", "true_thickness", "true_both")


def item_rows(method, item, view, protocol, work: Path, members=()) -> tuple[list[dict], dict]:
    """Rows (one per depth source) and the depth errors of one item. ``members``: further models with the
    same input spec whose maps are averaged with ``method``'s (an ensemble's prediction)."""
    from svrbench.bench.core.meshio import load_mesh
    from svrbench.bench.eval.geometry import evaluate_meshes
    from svrbench.methods._output import write_mesh_glb
    from svrbench.methods.learned.depth_carve import carve
    from svrbench.methods.learned.depth_data import near_far
    from svrbench.methods.learned.pifu_data import to_model_frame, view_vector

    s = method.spec
    mask = np.asarray(view.mask, bool)
    rgb = np.asarray(view.rgb, np.float32)
    pred, cmask = method.depth_maps(rgb, mask)
    pred = np.mean([pred] + [m.depth_maps(rgb, mask)[0] for m in members], 0, dtype=np.float64)
    vv = view_vector(view.camera, mask, s.fg_ratio)
    gt = load_mesh(item.gt_path, item.gt_frame)  # loaded once: the true depths and all four scores
    true, hit = near_far(to_model_frame(np.asarray(gt.vertices, np.float64), view.camera),
                         np.asarray(gt.faces, np.int64), vv, s.size)
    use = hit & cmask
    err = {k: float(np.abs(pred[i] - true[i])[use].mean()) for i, k in enumerate(("near", "far"))}
    err["thickness"] = float(np.abs((pred[1] - pred[0]) - (true[1] - true[0]))[use].mean())
    err["thickness_true"] = float((true[1] - true[0])[use].mean())
    err["thickness_pred"] = float((pred[1] - pred[0])[use].mean())
    rows = []
    for src in SOURCES:
        front = np.where(hit, true[0], pred[0]) if src in ("true_front", "true_both") else pred[0]
        thick = np.where(hit, true[1] - true[0], pred[1] - pred[0]) if src in ("true_thickness", "true_both") \
            else pred[1] - pred[0]
        d = np.stack([front, front + thick])
        occ = carve(d, cmask, vv, mask, s.fg_ratio, s.grid, s.bounds)
        mv, mf = method.mesh_model_frame(occ)
        path = write_mesh_glb(work / f"{item.id}-{src}.glb", method.place(mv, mask, view.camera), mf)
        r = evaluate_meshes(load_mesh(path, "y-up"), gt, protocol).metrics
        rows.append({"item": item.id, "category": item.category, "source": src,
                     "F@0.05": (r.get("fscore") or {}).get("0.05"), "chamfer_l1": r.get("chamfer_l1")})
    return rows, err


def main() -> int:
    from svrbench.bench.eval.protocol import load_protocol
    from svrbench.methods.learned.onnx_method import OnnxMethod

    here = Path(__file__).resolve()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(here.parents[2] / "methods/learned/weights/depthhull-procedural-ours.toml"))
    ap.add_argument("--gso", default=str(here.parents[3] / "shared/data/gso"))
    ap.add_argument("--sets", default="gso,synthetic")
    ap.add_argument("--ensemble", default="", help="comma-separated specs of further models averaged with --spec's")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    sys.path.insert(0, str(here.parent))
    from learned import datasets

    method = OnnxMethod(a.spec)
    members = [OnnxMethod(p) for p in a.ensemble.split(",") if p]
    for m in members:
        if (m.spec.size, m.spec.fg_ratio, m.spec.channels) != (method.spec.size, method.spec.fg_ratio,
                                                               method.spec.channels):
            raise SystemExit(f"{m.spec.where}: input differs from {method.spec.where}'s; cannot average them")
    protocol = load_protocol("one2345_approx")
    out = Path(a.out or here.with_name("results") / f"depth_oracle_{method.spec.id}.json")
    result = {"spec": a.spec, "model_sha256": method.model_sha256, "ensemble": [m.model_sha256 for m in members],
              "protocol": "one2345_approx", "sets": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for label, ds in datasets(a.gso, a.sets.split(",")):
            rows, errs = [], []
            for item in ds.items():
                t0 = time.perf_counter()
                r, e = item_rows(method, item, ds.reference_view(item), protocol, Path(tmp), members)
                rows += r
                errs.append({"item": item.id, **e})
                print(f"{label[:9]} {item.id:42s} " + " ".join(f"{x['source']} {x['F@0.05']:.1f}" for x in r)
                      + f"  near {e['near']:.3f} far {e['far']:.3f} thick {e['thickness']:.3f} "
                        f"({time.perf_counter() - t0:.0f}s)", flush=True)
            mean = {src: float(np.mean([x["F@0.05"] for x in rows if x["source"] == src])) for src in SOURCES}
            cd = {src: float(np.mean([x["chamfer_l1"] for x in rows if x["source"] == src])) for src in SOURCES}
            derr = {k: float(np.mean([e[k] for e in errs])) for k in errs[0] if k != "item"}
            result["sets"][label] = {"n": len(errs), "mean_F@0.05": mean, "mean_chamfer_l1": cd,
                                     "mean_depth_error": derr, "rows": rows, "depth_errors": errs}
            print(label, "n", len(errs), "F", {k: round(v, 2) for k, v in mean.items()},
                  "depth", {k: round(v, 4) for k, v in derr.items()}, flush=True)
    out.write_text(json.dumps(result, indent=1) + "\n")
    print("wrote", out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
