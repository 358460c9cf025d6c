"""Precision / recall / F-score curves over thresholds, re-aggregated from the records' distance histograms.

Each schema-3 record keeps cumulative histograms of both nearest-neighbour directions
(``svrbench.metrics.histogram``; ``Record.distances``: "aligned" and/or "native"), so an F-score at any
threshold comes out of the run without evaluating again: exact at the histogram's edges (every
two-significant-digit threshold from 1e-6 to 99), the largest edge below otherwise (marked ``~``).
Thresholds are in the unit the protocol compares (d, or d² where its F-score is on d²), in its
normalised frame. Per (protocol, variant, threshold), P, R and F are averaged over the complete set:
the items for which every method has a histogram (the tables' rule).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

DEFAULT_THRESHOLDS = (0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5)


@dataclass(frozen=True)
class Curve:
    """One protocol and variant: ``points[method]`` = [(threshold, P, R, F)] in percent, means over ``items``;
    ``exact[j]`` whether thresholds[j] is a histogram edge; ``on`` "distance" | "squared"."""

    protocol: str
    variant: str
    on: str
    thresholds: tuple[float, ...]
    exact: tuple[bool, ...]
    items: tuple[str, ...]
    left_out: int
    points: Mapping[str, list[tuple[float, float, float, float]]]


def _histograms(run) -> tuple[dict, dict]:
    """({(protocol, variant): {method: {item: summary}}} from the ok records' files, {protocol: items ok})."""
    from svrbench.bench.harness.records import Record

    out: dict = {}
    seen: dict = {}
    for row in run.records:
        if row.status != "ok":
            continue
        seen.setdefault(row.protocol, set()).add(row.item)
        rec = Record.load(row.path)
        if rec is None:
            continue
        for variant, summary in (rec.distances or {}).items():
            if isinstance(summary, Mapping) and "pred_to_gt" in summary:
                out.setdefault((row.protocol, variant), {}).setdefault(row.method, {})[row.item] = summary
    return out, seen


def build_curves(run, thresholds: Sequence[float] = DEFAULT_THRESHOLDS) -> list[Curve]:
    """Every (protocol, variant) of the run with histograms, in sorted order."""
    from svrbench.metrics.histogram import fscore_at

    curves = []
    hist, seen = _histograms(run)
    for (proto, variant), by_method in sorted(hist.items()):
        methods = sorted(by_method)
        all_items = sorted(seen[proto])
        items = tuple(i for i in all_items if all(i in by_method[m] for m in methods))
        if not items:
            continue
        on = next(iter(by_method[methods[0]].values())).get("on", "distance")
        pts, exact = {}, []
        for m in methods:
            rows = []
            for t in thresholds:
                cps = [fscore_at(by_method[m][i], t) for i in items]
                n = len(cps)
                rows.append((cps[0].threshold, sum(c.precision for c in cps) / n, sum(c.recall for c in cps) / n,
                             sum(c.fscore for c in cps) / n))
                if m == methods[0]:
                    exact.append(cps[0].exact)
            pts[m] = rows
        curves.append(Curve(proto, variant, on, tuple(float(t) for t in thresholds), tuple(exact), items,
                            len(all_items) - len(items), pts))
    return curves


def curves_text(curves: Sequence[Curve]) -> str:
    """Terminal text: per protocol and variant, one row per method, ``F (P/R)`` per threshold."""
    if not curves:
        return "no record carries distance histograms (records of schema 3 do; rerun the evaluation to add them)\n"
    lines = []
    for c in curves:
        unit = "d^2" if c.on == "squared" else "d"
        lines.append(f"{c.protocol} [{c.variant}]: F (P/R) in %, threshold on {unit}; mean over {len(c.items)} items"
                     + (f" ({c.left_out} without a histogram for every method left out)" if c.left_out else ""))
        heads = [f"{'' if e else '~'}{t:g}" for t, e in zip(c.thresholds, c.exact)]
        cells = {m: [f"{f:.1f} ({p:.1f}/{r:.1f})" for _, p, r, f in rows] for m, rows in c.points.items()}
        w0 = max(len("method"), *(len(m) for m in cells))
        ws = [max(len(h), *(len(v[j]) for v in cells.values())) for j, h in enumerate(heads)]
        lines.append("  " + "  ".join(["method".ljust(w0)] + [h.rjust(w) for h, w in zip(heads, ws)]))
        for m, vals in cells.items():
            lines.append("  " + "  ".join([m.ljust(w0)] + [v.rjust(w) for v, w in zip(vals, ws)]))
        if not all(c.exact):
            lines.append("  ~ : not a histogram edge; the largest edge below it was used")
    return "\n".join(lines) + "\n"


def curves_csv_rows(curves: Sequence[Curve]) -> list[list]:
    rows = [["protocol", "variant", "on", "method", "threshold", "exact", "precision", "recall", "fscore", "items"]]
    for c in curves:
        for m, pts in c.points.items():
            for (t, p, r, f), ex in zip(pts, c.exact):
                rows.append([c.protocol, c.variant, c.on, m, repr(t), ex, f"{p:.6g}", f"{r:.6g}", f"{f:.6g}", len(c.items)])
    return rows
