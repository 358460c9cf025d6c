"""Degradation curves of a robustness sweep (:mod:`svrbench.bench.harness.sweep`), read from each level's
stored records.

For a perturbation kind, a protocol column and a method: the curve is the column's mean at each level (over
that level's complete set, as the level's own table; its n with it), and ``auc`` the trapezoid area under the
curve divided by the swept range (the curve's mean over the range, in the metric's units; a single level:
its value). Levels are sorted by value. Figures: one panel per (kind, column), one line per method (PNG).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class Curve:
    kind: str
    protocol: str
    metric: str
    label: str
    method: str
    levels: tuple[float, ...]
    values: tuple[float | None, ...]
    n: tuple[int, ...]

    @property
    def auc(self) -> float | None:
        pts = [(x, y) for x, y in zip(self.levels, self.values) if y is not None]
        if len(pts) != len(self.levels) or not pts:
            return None  # a level without a value: no area (said, not interpolated)
        if len(pts) == 1:
            return pts[0][1]
        x, y = np.array(pts).T
        return float(np.trapezoid(y, x) / (x[-1] - x[0]))


def normalized_auc(levels, values) -> float:
    """Trapezoid area under (levels, values), divided by the range of ``levels`` (sorted first)."""
    x, y = np.asarray(levels, float), np.asarray(values, float)
    o = np.argsort(x)
    x, y = x[o], y[o]
    return float(y[0]) if len(x) == 1 else float(np.trapezoid(y, x) / (x[-1] - x[0]))


def curves(levels: list[tuple[str, float, Path]], metrics=None, notes: list | None = None) -> list[Curve]:
    """``levels``: (kind, level, run dir) of one sweep. ``metrics``: base names or flat keys (default all).
    A level whose run has no usable record is left out of every curve (then no area), with a line in ``notes``."""
    from svrbench.bench.core.errors import InputError
    from svrbench.reports.run import load_run
    from svrbench.reports.tables import build_tables

    per: dict[tuple, dict] = {}
    labels = {}
    for kind, level, run_dir in levels:
        try:
            _, tables = build_tables(load_run(run_dir), metrics)
        except InputError as e:
            if notes is not None:
                notes.append(f"{kind} = {level:g} left out: {e}")
            continue
        for p, t in tables.items():
            for j, col in enumerate(t.columns):
                labels[(p, col.metric)] = col.label
                for m in t.methods:
                    s = t.cells.get((m, j))
                    per.setdefault((kind, p, col.metric, m), {})[level] = (None if s is None else s.mean, t.stats[j].n)
    out = []
    for (kind, p, metric, m), by in sorted(per.items()):
        lv = tuple(sorted(by))
        out.append(Curve(kind, p, metric, labels[(p, metric)], m, lv, tuple(by[x][0] for x in lv),
                         tuple(by[x][1] for x in lv)))
    return out


def to_markdown(cs: list[Curve]) -> str:
    lines = ["| kind | protocol | column | method | levels | values (n) | area / range |", "|---|---|---|---|---|---|---:|"]
    for c in cs:
        vals = ", ".join("—" if v is None else f"{v:.4g} ({n})" for v, n in zip(c.values, c.n))
        auc = "—" if c.auc is None else f"{c.auc:.4g}"
        lines.append(f"| {c.kind} | {c.protocol} | {c.label} | {c.method} | {', '.join(f'{x:g}' for x in c.levels)} | "
                     f"{vals} | {auc} |")
    return "\n".join(lines) + "\n"


def figure(cs: list[Curve], path: Path) -> Path | None:
    """One panel per (kind, protocol, column), a line per method; None when there is nothing to draw."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = sorted({(c.kind, c.protocol, c.metric, c.label) for c in cs})
    if not panels:
        return None
    cols = min(3, len(panels))
    rows = math.ceil(len(panels) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    for ax, (kind, p, metric, label) in zip(axes.flat, panels):
        for c in (c for c in cs if (c.kind, c.protocol, c.metric) == (kind, p, metric)):
            pts = [(x, y) for x, y in zip(c.levels, c.values) if y is not None]
            if pts:
                x, y = zip(*pts)
                ax.plot(x, y, marker="o", label=f"{c.method} (area {c.auc:.3g})" if c.auc is not None else c.method)
        ax.set_title(f"{p}: {label}", fontsize=9)
        ax.set_xlabel(kind)
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
