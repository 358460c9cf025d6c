"""What starts MeTTA's foam (issue 28, item 1): ``.venv/bin/python bench/perf/metta_foam.py --item ID [...]``.

Runs the adaptation of one object (views-degraded prior, base-model init, CPU preset, the foam guard
and restarts off unless ``--set`` says otherwise) and records per iteration, before the step:

- ``faces``, the surface's bbox extent (normalised units);
- the SDF: median |s| over the grid, the spatial gradient |s_i - s_j| / |x_i - x_j| over grid edges
  (median and 99th percentile) and over the sign-changing edges;
- sign flips since the previous iteration: how many grid vertices, and how many of them lie more than
  ``2`` grid spacings from the previous surface (remote flips: floaters, not the surface moving);
- the deformation: mean and max |d| as a fraction of ``max_deform``, share of vertices past 0.9 of it;
- the norm of each weighted loss term's gradient over the geometry net's parameters (hash table and MLP
  apart), and the geometry step actually taken (the hash table's change, its largest entry).

Prints one JSON object (and appends it to ``--out``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
import tomllib

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit  # noqa: E402


class _Stop(Exception):
    pass


def main(argv=None) -> int:
    import numpy as np
    import torch
    from scipy.spatial import cKDTree

    from svrbench.datasets import load_dataset
    from svrbench.methods.base import MethodContext
    from svrbench.methods.metta import adapt as adapt_mod
    from svrbench.methods.metta.method import MettaMethod

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--item", required=True)
    ap.add_argument("--dataset", default="synthetic")
    ap.add_argument("--root", default=None)
    ap.add_argument("--variant", default="metta-views-degraded")
    ap.add_argument("--init", default="occnet-procedural-ours")
    ap.add_argument("--iters", type=int, default=160, help="optim.iterations (the schedule's fractions use it)")
    ap.add_argument("--stop", type=int, default=60, help="stop tracing (and the run) at this iteration")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    ov = {"optim.time_budget_s": 0.0, "optim.iterations": a.iters, "optim.max_face_growth": 0.0,
          "optim.foam_retries": 0, "optim.trace_every": 1000}
    ov.update({k: tomllib.loads(f"v = {v}")["v"] for k, _, v in (x.partition("=") for x in a.set)})
    ds = load_dataset(a.dataset, **({"root": a.root} if a.root else {}))
    it = {x.id: x for x in ds.items()}[a.item]
    view = ds.reference_view(it)
    m = MettaMethod(id=a.variant, preset="cpu", init=a.init, overrides=ov, export_obj=False, threads=1)
    ctx = MethodContext(seed=0, gt_path=it.gt_path, gt_frame=it.gt_frame, options={"item_id": it.id})
    rows: list[dict] = []
    state: dict = {}
    real_adapt = adapt_mod.adapt

    def traced_adapt(scene, *args, **kw):
        g = scene.grid
        e = g.edges
        spacing = float(torch.linalg.norm(g.vertices[e[:, 0]] - g.vertices[e[:, 1]], dim=1).min())
        table = scene.geometry.encoding.embeddings
        mlp_params = list(scene.geometry.head.parameters())
        maxdef = scene.geometry.max_deform

        def probe(i, terms, weights, current):
            if i >= a.stop:
                raise _Stop(i)
            sdf, verts, faces = current
            s = sdf.detach()
            with torch.no_grad():
                _, deform = scene.geometry(g.vertices)
                dl = torch.linalg.norm(g.vertices[e[:, 0]] - g.vertices[e[:, 1]], dim=1)
                grad = (s[e[:, 0]] - s[e[:, 1]]).abs() / dl
                cross = (s[e[:, 0]] < 0) != (s[e[:, 1]] < 0)
                dn = torch.linalg.norm(deform, dim=1) / maxdef
            row = {"it": i, "faces": int(faces.shape[0]),
                   "extent": [round(float(x), 3) for x in (verts.max(0).values - verts.min(0).values)]
                   if len(verts) else [0, 0, 0],
                   "sdf_abs_median": round(float(s.abs().median()), 5),
                   "sdf_grad_median": round(float(grad.median()), 4),
                   "sdf_grad_p99": round(float(torch.quantile(grad[::7], 0.99)), 4),
                   "sdf_grad_cross_median": round(float(grad[cross].median()), 4) if bool(cross.any()) else 0.0,
                   "deform_mean": round(float(dn.mean()), 4), "deform_max": round(float(dn.max()), 4),
                   "deform_sat": round(float((dn > 0.9).float().mean()), 4)}
            if "sdf" in state:
                flip = (state["sdf"] < 0) != (s < 0)
                row["flips"] = int(flip.sum())
                if bool(flip.any()) and state["verts"] is not None and len(state["verts"]):
                    dist, _ = cKDTree(state["verts"]).query(g.vertices[flip].numpy())
                    row["flips_remote"] = int((dist > 2 * spacing).sum())
                row["table_step_max"] = float((table.detach() - state["table"]).abs().max())
                row["table_step_mean"] = float((table.detach() - state["table"]).abs().mean())
            gn = {}
            for k, v in terms.items():
                wk = weights.get(k, 0.0)
                if wk == 0.0 or not v.requires_grad:
                    continue
                gt, *gm = torch.autograd.grad(wk * v, [table, *mlp_params], retain_graph=True, allow_unused=True)
                gn[k] = [0.0 if gt is None else round(float(gt.norm()), 5),
                         round(float(sum(float(x.norm()) ** 2 for x in gm if x is not None) ** 0.5), 5)]
            row["grad_table_mlp"] = gn
            state.update(sdf=s.clone(), verts=verts.detach().numpy().copy(), table=table.detach().clone())
            rows.append(row)

        return real_adapt(scene, *args, probe=probe, **kw)

    adapt_mod.adapt = traced_adapt
    try:
        rec = m.reconstruct(view, f"/tmp/metta-foam/{a.item}", ctx)
        status = {"status": "ok", "faces": rec.meta["faces"]}
    except _Stop as ex:
        status = {"status": f"stopped at iteration {ex.args[0]}"}
    except Exception as ex:  # noqa: BLE001 - the diagnosis records what stopped it
        status = {"status": "failed", "reason": str(ex)}
    finally:
        adapt_mod.adapt = real_adapt
    out = {"item": a.item, "overrides": ov, **status, "rows": rows}
    emit(out, a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
