"""Init against adapted, per object, from a MeTTA run folder: ``python bench/perf/metta_repair.py RUN_DIR [--init ID]``.

Reads the records of a run of ``bench/configs/metta_synthetic.toml`` or ``metta_gso.toml`` (the base
model's rows are the init each MeTTA variant starts from) and prints Markdown: per object the
one2345_approx F@0.05 and onet CD-L1 of the init and of each variant, how many objects each variant
beats its init on, and per object the reconstruct time, iterations (and why it stopped) and peak RSS
from the variant's ``reconstruction.json``. Nothing is recomputed. Items missing or failed for a method
are listed, not dropped silently.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

F_PROTOCOL, F_KEY = "one2345_approx", "fscore@0.05"
CD_PROTOCOL, CD_KEY = "onet", "chamfer_l1"


def _meta(run_dir: Path, method: str, item: str) -> dict:
    from svrbench.bench.core.paths import safe_name

    p = run_dir / "work" / safe_name(method) / safe_name(item) / "reconstruction.json"
    try:
        return json.loads(p.read_text()).get("meta", {})
    except (OSError, ValueError):
        return {}


def main(argv=None) -> int:
    from svrbench.reports.run import load_run

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--init", default="occnet-procedural-ours", help="the init method's label")
    a = ap.parse_args(argv)
    run = load_run(a.run_dir)
    val: dict[tuple[str, str, str], float | None] = {}
    status: dict[tuple[str, str], str] = {}
    secs: dict[tuple[str, str], float] = {}
    for r in run.records:
        if r.protocol == F_PROTOCOL:
            val[(r.method, r.item, "f")] = r.metrics.get(F_KEY) if r.status == "ok" else None
            status[(r.method, r.item)] = r.status if r.status == "ok" else f"{r.status}: {(r.error or '')[:60]}"
            if r.timings.get("reconstruct_s") is not None:
                secs[(r.method, r.item)] = float(r.timings["reconstruct_s"])
        elif r.protocol == CD_PROTOCOL:
            val[(r.method, r.item, "cd")] = r.metrics.get(CD_KEY) if r.status == "ok" else None
    variants = [m for m in run.methods if m != a.init]
    items = sorted({i for (_, i, _) in val})
    out = [f"Run `{a.run_dir}` ({len(items)} items). {F_PROTOCOL} F@0.05 % and {CD_PROTOCOL} CD-L1, "
           f"init ({a.init}) → " + " / ".join(variants) + ".", "",
           "| object | F@0.05 | CD-L1 | " + " | ".join(f"{v}: s, iterations, peak MB" for v in variants) + " |",
           "|---|---|---|" + "---|" * len(variants)]
    wins = {v: [0, 0, 0] for v in variants}  # F wins, CD wins, objects compared
    fmt = lambda x, p: "–" if x is None else f"{x:.{p}f}"  # noqa: E731
    for it in items:
        f0, c0 = val.get((a.init, it, "f")), val.get((a.init, it, "cd"))
        fs = [val.get((v, it, "f")) for v in variants]
        cs = [val.get((v, it, "cd")) for v in variants]
        cells = []
        for v, f, c in zip(variants, fs, cs):
            if None not in (f, f0, c, c0):
                wins[v][0] += f > f0
                wins[v][1] += c < c0
                wins[v][2] += 1
            m = _meta(a.run_dir, v, it)
            st = status.get((v, it), "missing")
            it_s = f"{m.get('iterations', '?')}" + ("" if m.get("stopped") in (None, "completed") else " (budget)")
            cells.append(f"{fmt(secs.get((v, it)), 0)} s, {it_s}, {fmt(m.get('peak_rss_mb'), 0)}"
                         if st == "ok" else st)
        out.append(f"| {it} | {fmt(f0, 1)} → " + " / ".join(fmt(x, 1) for x in fs)
                   + f" | {fmt(c0, 4)} → " + " / ".join(fmt(x, 4) for x in cs) + " | " + " | ".join(cells) + " |")
    out.append("")
    for v in variants:
        fw, cw, n = wins[v]
        paired = [i for i in items if None not in (val.get((v, i, "f")), val.get((a.init, i, "f")))]
        fv = [val[(v, i, "f")] for i in paired]
        f0 = [val[(a.init, i, "f")] for i in paired]  # the init over the same objects
        ss = [secs[(v, i)] for i in items if (v, i) in secs]
        mem = [_meta(a.run_dir, v, i).get("peak_rss_mb") for i in items]
        mem = [x for x in mem if x is not None]
        out.append(f"- {v}: beats the init on F@0.05 on {fw} of {n} objects, on CD-L1 on {cw} of {n}; mean F@0.05 "
                   f"{statistics.mean(f0) if f0 else float('nan'):.1f} → {statistics.mean(fv) if fv else float('nan'):.1f}"
                   f" (n = {len(fv)}); reconstruct {min(ss, default=0):.0f}-{max(ss, default=0):.0f} s "
                   f"(median {statistics.median(ss) if ss else 0:.0f}); peak RSS {min(mem, default=0):.0f}-"
                   f"{max(mem, default=0):.0f} MB; not ok: "
                   + (", ".join(f"{i} ({status.get((v, i), 'missing')})" for i in items
                                if status.get((v, i)) != "ok") or "none"))
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
