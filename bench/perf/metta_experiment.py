"""Init vs adapted, per object: ``.venv/bin/python bench/perf/metta_experiment.py --item ID [...]``.

Runs one MeTTA variant on one dataset item (``--dataset synthetic`` or ``--dataset gso --root DIR``) (one object per process, so the recorded peak
RSS is that object's), then evaluates the stage-1 init mesh and the adapted mesh against the GT
with the ``onet`` protocol's normalisation (GT bbox centred, longest side 1, no alignment; both
meshes are in the GT's world frame) and reports F-score at 0.05 (percent) and Chamfer-L1. One JSON
line per object goes to stdout (and is appended to ``--out`` when given).
"""

from __future__ import annotations

import argparse
import sys
import time
import tomllib
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit  # noqa: E402


def _protocol():
    from svrbench.bench.eval.protocol import PROTOCOL_DIR, parse_protocol  # type: ignore[attr-defined]

    data = tomllib.loads((Path(PROTOCOL_DIR) / "onet.toml").read_text())
    data["name"] = "onet-f005"
    data["metrics"]["names"] = ["chamfer_l1", "fscore"]
    data["metrics"]["fscore_thresholds"] = [0.05]
    data["sampling"]["n"] = 30000
    return parse_protocol(data, "metta experiment protocol")


def _scores(mesh_path, gt_path, gt_frame, protocol) -> dict:
    from svrbench.bench.eval.geometry import evaluate_files

    r = evaluate_files(mesh_path, gt_path, protocol, "y-up", gt_frame).metrics
    return {"f005": float(r["fscore"][repr(0.05)]), "chamfer_l1": float(r["chamfer_l1"])}


def main(argv=None) -> int:
    import torch

    from svrbench.datasets import load_dataset
    from svrbench.methods._output import write_mesh_glb
    from svrbench.methods.base import MethodContext
    from svrbench.bench.core.errors import MethodFailed
    from svrbench.methods.metta.method import MettaMethod

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--item", required=True)
    ap.add_argument("--dataset", default="synthetic")
    ap.add_argument("--root", default=None, help="dataset root (gso, folder)")
    ap.add_argument("--tag", default="", help="free label copied into the output row")
    ap.add_argument("--variant", default="metta-noprior")
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--init", default="hull1v")
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--init-opt", action="append", default=[], metavar="KEY=VALUE",
                    help="init option (TOML value syntax), e.g. d_azim=10 for gt-perturbed; repeatable")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="preset override (TOML value syntax), repeatable")
    ap.add_argument("--no-export", action="store_true", help="write the adapted mesh as GLB only (no UV texture)")
    ap.add_argument("--work", default="/tmp/metta-experiment")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    ds = load_dataset(a.dataset, **({"root": a.root} if a.root else {}))
    items = {it.id: it for it in ds.items()}
    if a.item not in items:
        print(f"unknown item {a.item!r}; known: {', '.join(sorted(items))}", file=sys.stderr)
        return 2
    it = items[a.item]
    view = ds.reference_view(it)
    work = Path(a.work) / a.dataset / a.variant / a.init / (it.id + "".join(f"_{x}" for x in a.set + a.init_opt))
    overrides = {k: tomllib.loads(f"v = {v}")["v"] for k, _, v in (x.partition("=") for x in a.set)}
    init_opts = {k: tomllib.loads(f"v = {v}")["v"] for k, _, v in (x.partition("=") for x in a.init_opt)}
    m = MettaMethod(id=a.variant, preset=a.preset, init=a.init, iterations=a.iterations, export_obj=not a.no_export,
                    overrides=overrides, init_options=init_opts)
    ctx = MethodContext(seed=0, gt_path=it.gt_path, gt_frame=it.gt_frame, options={"item_id": it.id})
    prot = _protocol()
    row: dict = {"tag": a.tag, "dataset": a.dataset, "item": it.id, "category": it.category, "variant": a.variant, "init": a.init, "preset": a.preset,
                 "overrides": overrides, "init_options": init_opts}
    init = m.init.predict(view, work, ctx)
    init_path = write_mesh_glb(work / "init.glb", init.vertices, init.faces)
    row["init_scores"] = _scores(init_path, it.gt_path, it.gt_frame, prot)
    row["init_mesh"] = str(init_path)
    t0 = time.perf_counter()
    try:
        rec = m.reconstruct(view, work, ctx)
    except MethodFailed as e:
        row.update(status="failed", reason=str(e), total_s=time.perf_counter() - t0)
    else:
        mt = rec.meta
        row.update(status="ok", total_s=rec.timings["total_s"], timings=dict(rec.timings),
                   iterations=mt["iterations"], sec_per_iter=mt["sec_per_iter"], peak_rss_mb=mt["peak_rss_mb"],
                   stopped=mt["stopped"], fit=mt["fit"], init_camera=mt["init_camera"], camera=mt["camera"],
                   gt_camera={"elevation": view.camera.elevation, "azimuth": view.camera.azimuth,
                              "radius": view.camera.radius},
                   radius_pre=mt["radius_pre"], frame=mt.get("frame"), foam_restarts=mt["foam_restarts"],
                   trace_camera=[[t["iteration"], t["camera"]["elevation"], t["camera"]["azimuth"]] for t in mt["trace"]],
                   mesh=str(rec.mesh_path), adapted_scores=_scores(rec.mesh_path, it.gt_path, it.gt_frame, prot),
                   trace_scores=[{"label": t.label, "elapsed_s": t.elapsed_s,
                                  **_scores(t.mesh_path, it.gt_path, it.gt_frame, prot)} for t in rec.trace])
    emit(row, a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
