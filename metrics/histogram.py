"""Compact cumulative histograms of nearest-neighbour distances, for F-scores at any threshold later.

The grid: edges ``m × 10^e`` for mantissas m = 1.0, 1.1, ..., 9.9 and decades e = -6 .. 1 (720 edges,
1.0e-6 .. 99), each the double nearest that decimal (``float("5e-2") == 0.05``), so every threshold
written with two significant digits in that range (0.005, 0.01, 0.015, 0.05, 0.1, 0.3 ...) is an edge.
At an edge the stored count is exact: ``count(d <= edge)`` (or ``<`` for protocols that use it), the
same comparison the direct F-score makes, so precision, recall and F there equal the direct values.
Between edges the largest edge below the threshold is used and the result says it is not exact.

Stored per direction: ``n`` (points), ``first`` (index of the first edge with a non-zero count) and
``steps`` (count increments from ``first`` up to the edge where the count reaches ``n``; shorter when
the largest distance exceeds the last edge); a few KB per record.
"""

from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass
from functools import lru_cache
from typing import Mapping

import numpy as np

from svrbench.bench.core.errors import InputError

GRID_ID = "m1.0-9.9x10^-6..1"


@lru_cache(maxsize=1)
def edges() -> tuple[float, ...]:
    """The 720 grid edges, increasing."""
    return tuple(float(f"{m}e{e - 1}") for e in range(-6, 2) for m in range(10, 100))


def _counts(d: np.ndarray, op: str) -> np.ndarray:
    e = np.asarray(edges())
    s = np.sort(np.asarray(d, np.float64))
    return np.searchsorted(s, e, side="right" if op == "<=" else "left")


def direction_summary(d: np.ndarray, op: str = "<=") -> dict:
    """The compact cumulative histogram of one distance direction (see the module docstring)."""
    if op not in ("<=", "<"):
        raise InputError("histogram", f"op must be '<=' or '<', got {op!r}")
    c = _counts(d, op)
    n = int(len(d))
    nz = np.flatnonzero(c)
    if len(nz) == 0:
        return {"n": n, "first": len(c), "steps": []}
    first = int(nz[0])
    full = np.flatnonzero(c == n)
    last = int(full[0]) if len(full) else len(c) - 1
    steps = np.diff(np.concatenate([[0], c[first:last + 1]]))
    return {"n": n, "first": first, "steps": [int(v) for v in steps]}


def summarize(d_pred_to_gt: np.ndarray, d_gt_to_pred: np.ndarray, op: str = "<=", on: str = "distance") -> dict:
    """Both directions' histograms of the compared quantity (``on="squared"``: d², as the protocol's
    F-score compares it); JSON-ready."""
    if on == "squared":
        d_pred_to_gt, d_gt_to_pred = np.square(d_pred_to_gt), np.square(d_gt_to_pred)
    return {"grid": GRID_ID, "op": op, "on": on, "pred_to_gt": direction_summary(d_pred_to_gt, op),
            "gt_to_pred": direction_summary(d_gt_to_pred, op)}


def _count_at(h: Mapping, k: int) -> int:
    if k < 0:
        return 0
    first, steps = int(h["first"]), h["steps"]
    if k < first:
        return 0
    return int(sum(steps[:k - first + 1]))  # past the stored steps: their total (n, or the count at the last edge)


@dataclass(frozen=True)
class CurvePoint:
    """Precision, recall, F (percent) at ``threshold`` (the grid edge used); ``exact`` False when the
    asked threshold is not an edge (then the largest edge below it was used)."""

    threshold: float
    precision: float
    recall: float
    fscore: float
    exact: bool


def fscore_at(summary: Mapping, threshold: float) -> CurvePoint:
    """F-score (percent) at ``threshold`` from a :func:`summarize` dict, in the units it was stored in."""
    if summary.get("grid") != GRID_ID:
        raise InputError("histogram", f"unknown grid {summary.get('grid')!r}; expected {GRID_ID}")
    e = edges()
    k = bisect_right(e, float(threshold)) - 1
    exact = k >= 0 and e[k] == float(threshold)
    pr = []
    for key in ("pred_to_gt", "gt_to_pred"):
        h = summary[key]
        pr.append(100.0 * _count_at(h, k) / int(h["n"]) if int(h["n"]) else 0.0)
    p, r = pr
    f = 2.0 * p * r / (p + r) if p + r > 0 else 0.0
    return CurvePoint(e[k] if k >= 0 else 0.0, p, r, f, exact)


def curve(summary: Mapping, thresholds) -> list[CurvePoint]:
    return [fscore_at(summary, t) for t in thresholds]
