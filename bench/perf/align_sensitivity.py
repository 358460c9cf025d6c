"""Would cheaper alignment settings keep a protocol's values? The alignment is most of an aligned cell's time
(BENCHMARKS.md, issue 13); this measures what each cheaper setting would cost in F-score.

    python bench/perf/align_sensitivity.py --config bench/configs/default.toml [--protocol one2345_approx]
        [--methods hull1v,ellipsoid,occnet-procedural-ours] [--limit 0] [--results align_sensitivity.md]

Reads the predictions of a finished run of CONFIG (``<out>/work/<label>/<item>/reconstruction.json``; run
``svrbench run CONFIG`` first) and, for every (method, item), scores the cell with the protocol as it is and
with each variant of its ``[alignment]`` settings (:data:`VARIANTS`), through the same
:func:`~svrbench.bench.eval.geometry.evaluate_meshes` the runner calls, in this one process. Prints and
writes, per variant: alignment ms a cell (median), mean F@threshold, the change against the protocol per cell
(mean, min, max) and how many cells moved by more than 1 point.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import publish  # noqa: E402

VARIANTS = {  # name -> AlignSettings fields replaced
    "top_k 4": {"top_k": 4},
    "top_k 3": {"top_k": 3},
    "medium_points 3000": {"medium_points": 3000},
    "final_points 10000": {"final_points": 10000},
    "icp_tolerance 1e-5": {"icp_tolerance": 1e-5},
    "icp_tolerance 1e-4": {"icp_tolerance": 1e-4},
    "final_points 10000 + icp_tolerance 1e-5": {"final_points": 10000, "icp_tolerance": 1e-5},
}


def cells(config: str, methods: list[str], limit: int):
    """(label, item, pred LoadedMesh, GT LoadedMesh) of every finished reconstruction of the run."""
    from svrbench.bench.core.meshio import load_mesh
    from svrbench.bench.harness.config import load_config

    cfg = load_config(config)
    items = list(cfg.dataset.load().items())
    items = items[:limit] if limit else items
    for item in items:
        gt = load_mesh(item.gt_path, item.gt_frame)
        for label in methods:
            rec = Path(cfg.out) / "work" / label / item.id / "reconstruction.json"
            if not rec.is_file():
                continue
            r = json.loads(rec.read_text())
            yield label, item.id, load_mesh(r["mesh_path"], r["frame"]), gt


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="bench/configs/default.toml")
    ap.add_argument("--protocol", default="one2345_approx")
    ap.add_argument("--methods", default="hull1v,ellipsoid,occnet-procedural-ours")
    ap.add_argument("--limit", type=int, default=0, help="first N items only (0: all)")
    ap.add_argument("--results", default="align_sensitivity.md", help="file name under bench/perf/results")
    a = ap.parse_args(argv)
    os.environ.setdefault("SVRBENCH_MITSUBA_VARIANT", "scalar_rgb")  # geometry only: no renderer probe
    from svrbench.bench.eval.geometry import evaluate_meshes
    from svrbench.bench.eval.protocol import load_protocol

    proto = load_protocol(a.protocol)
    if proto.alignment is None:
        print(f"protocol {a.protocol} does not align", file=sys.stderr)
        return 2
    thr = repr(float(proto.metrics.fscore_thresholds[0]))
    protos = {"protocol": proto, **{k: replace(proto, alignment=replace(proto.alignment, **v))
                                    for k, v in VARIANTS.items()}}
    f = {k: [] for k in protos}
    ms = {k: [] for k in protos}
    n = 0
    for label, iid, pred, gt in cells(a.config, a.methods.split(","), a.limit):
        for k, p in protos.items():
            res = evaluate_meshes(pred, gt, p, item_id=iid)
            f[k].append(res.metrics["fscore"][thr])
            ms[k].append(1000 * res.timings["align_s"])
        n += 1
        print(f"{label} {iid}: F {f['protocol'][-1]:.2f}", flush=True)
    if n == 0:
        print(f"no reconstructions under the run of {a.config}: run `svrbench run {a.config}` first", file=sys.stderr)
        return 2
    ref = f["protocol"]
    lines = [f"# Alignment settings vs `{a.protocol}`'s values: {n} cells ({a.methods} on the run of `{a.config}`)", "",
             f"Command: `python bench/perf/align_sensitivity.py --config {a.config} --protocol {a.protocol} "
             f"--methods {a.methods}{f' --limit {a.limit}' if a.limit else ''}`",
             f"Machine: {os.cpu_count()} CPUs, one process; {time.strftime('%Y-%m-%d %H:%M')}; "
             f"F@{thr} in percent; the first cell's time includes warm-up", "",
             "| settings | align ms/cell (median) | vs protocol | mean F | ΔF mean | ΔF min | ΔF max | cells |ΔF| > 1 |",
             "|---|---|---|---|---|---|---|---|"]
    base_ms = statistics.median(ms["protocol"])
    for k in protos:
        d = [x - y for x, y in zip(f[k], ref)]
        med = statistics.median(ms[k])
        lines.append(f"| {k} | {med:.0f} | {base_ms / med:.2f}x | {statistics.fmean(f[k]):.2f} | {statistics.fmean(d):+.2f} "
                     f"| {min(d):+.2f} | {max(d):+.2f} | {sum(abs(x) > 1 for x in d)} of {n} |")
    lines.append(f"- load average now: {open('/proc/loadavg').read().split()[:3]}")
    publish(a.results, lines)
    return 0


if __name__ == "__main__":
    sys.exit(main())
