"""Cost per cell of issue 24's measurements against the geometry metrics they extend, from a run's records.

    python bench/perf/beyond_cost.py RUN_DIR [--protocol bench_beyond] [--out beyond_cost.md]

Every ok record of the protocol carries its stage timings, measured in the same process on the same cell:
``sample_s + metrics_s`` (the geometry metrics: sampling, both nearest-neighbour passes, every distance metric)
beside ``visibility_s`` (depth map, depth test, the split scores; the NN arrays are the geometry's),
``health_s`` (reading the file with materials, trimesh / pymeshlab / manifold3d) and ``normal_maps_s`` (two
raster normal maps per view). Prints medians and the ratio of medians per method, and the value summary.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import publish  # noqa: E402

STAGES = ("visibility_s", "health_s", "normal_maps_s")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("--protocol", default="bench_beyond")
    ap.add_argument("--out", default="beyond_cost.md")
    a = ap.parse_args(argv)
    rows: dict[str, list[dict]] = {}
    for p in sorted(Path(a.run_dir).glob(f"records/*/{a.protocol}/*/record.json")):
        r = json.loads(p.read_text())
        if r.get("status") == "ok":
            rows.setdefault(r["method"]["label"], []).append(r["timings"])
    if not rows:
        print(f"no ok records of {a.protocol} under {a.run_dir}")
        return 1
    lines = [f"# Cost per cell of the issue-24 measurements ({a.protocol}, {a.run_dir})", "",
             "Medians over the method's ok records, seconds; ratio = stage / geometry (sample_s + metrics_s).", "",
             "| method | cells | geometry (s) | " + " | ".join(STAGES) + " | " + " | ".join(f"{s} / geometry" for s in STAGES) + " |",
             "|---|---:|---:|" + "---:|" * (2 * len(STAGES))]
    allg, alls = [], {s: [] for s in STAGES}
    for m, ts in sorted(rows.items()):
        g = np.median([t.get("sample_s", 0.0) + t.get("metrics_s", 0.0) for t in ts])
        med = {s: np.median([t.get(s, np.nan) for t in ts]) for s in STAGES}
        allg += [t.get("sample_s", 0.0) + t.get("metrics_s", 0.0) for t in ts]
        for s in STAGES:
            alls[s] += [t.get(s, np.nan) for t in ts]
        lines.append(f"| {m} | {len(ts)} | {g:.3f} | " + " | ".join(f"{med[s]:.3f}" for s in STAGES) + " | "
                     + " | ".join(f"{med[s] / g:.2f}" for s in STAGES) + " |")
    g = np.median(allg)
    lines.append(f"| all | {len(allg)} | {g:.3f} | " + " | ".join(f"{np.nanmedian(alls[s]):.3f}" for s in STAGES) + " | "
                 + " | ".join(f"{np.nanmedian(alls[s]) / g:.2f}" for s in STAGES) + " |")
    publish(a.out, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
