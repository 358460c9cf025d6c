"""Work-precision data of a run (as SciML's benchmarks draw them): metric against wall time.

Per method: every item as a point (its run time in s, its value), the median point (median time,
median value) bold; methods that share a method id but differ in options (a budget sweep: grid
resolution, iterations, views, samples) joined by one curve through their medians in time order;
the Pareto front of the medians (no other method is both faster and better); anytime curves from
records' ``trace`` (per item, and the per-step median). Pure data: :mod:`svrbench.reports.figures`
draws it. Only finite values with a positive time enter (log axes); what is left out is counted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from statistics import median

from svrbench.reports.run import Row, Run


@dataclass(frozen=True)
class MethodSeries:
    method: str
    points: tuple[tuple[float, float, str], ...]  # (time s, value, item)
    median: tuple[float, float] | None
    traces: tuple[tuple[str, tuple[tuple[float, float], ...]], ...] = ()  # (item, ((elapsed s, value), ...))
    trace_median: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class WorkPrecision:
    protocol: str
    metric: str
    label: str
    higher_is_better: bool | None
    series: tuple[MethodSeries, ...]
    sweeps: tuple[tuple[str, tuple[str, ...]], ...] = ()  # (method id, labels in time order)
    pareto: tuple[str, ...] = ()
    left_out: int = 0
    notes: tuple[str, ...] = field(default_factory=tuple)


def _finite(v) -> bool:
    return v is not None and math.isfinite(v)


def pareto_front(medians: dict[str, tuple[float, float]], higher_is_better: bool | None) -> tuple[str, ...]:
    """Methods whose median no other median dominates (faster or as fast, and better or as good, one strictly)."""
    if higher_is_better is None:
        return ()
    sign = 1.0 if higher_is_better else -1.0
    out = []
    for m, (t, v) in medians.items():
        dominated = any((t2 <= t and sign * v2 >= sign * v) and (t2 < t or sign * v2 > sign * v)
                        for m2, (t2, v2) in medians.items() if m2 != m)
        if not dominated:
            out.append(m)
    return tuple(sorted(out, key=lambda m: medians[m][0]))


def _method_ids(rows: list[Row]) -> dict[str, str]:
    """label -> the method id in its records (one record read per label)."""
    from svrbench.bench.harness.store import read_json_at

    out = {}
    for r in rows:
        if r.method in out:
            continue
        try:
            out[r.method] = str(read_json_at(r.path)["method"]["id"])  # a path, or a URL run's record
        except (OSError, ValueError, KeyError, TypeError):
            out[r.method] = r.method
    return out


def work_precision(run: Run, protocol: str, metric: str, label: str, higher_is_better: bool | None,
                   items: set[str] | None = None) -> WorkPrecision:
    """The work-precision data of ``metric`` under ``protocol``; ``items``: restrict to these (the complete set)."""
    rows = [r for r in run.records if r.protocol == protocol and (items is None or r.item in items)]
    by_method: dict[str, list[Row]] = {}
    for r in rows:
        by_method.setdefault(r.method, []).append(r)
    series, medians, left = [], {}, 0
    for m, rs in sorted(by_method.items()):
        pts, traces = [], []
        for r in rs:
            v, t = r.metrics.get(metric), r.run_time_s
            if r.status == "ok" and _finite(v) and t is not None and t > 0:
                pts.append((float(t), float(v), r.item))
            else:
                left += 1
            tr = tuple((tp.elapsed_s, float(tp.metrics[metric])) for tp in r.trace
                       if tp.elapsed_s > 0 and _finite(tp.metrics.get(metric)))
            if len(tr) > 1:
                traces.append((r.item, tr))
        med = (median(p[0] for p in pts), median(p[1] for p in pts)) if pts else None
        if med:
            medians[m] = med
        tmed = ()
        if traces:
            steps = min(len(t) for _, t in traces)
            tmed = tuple((median(t[i][0] for _, t in traces), median(t[i][1] for _, t in traces)) for i in range(steps))
        series.append(MethodSeries(m, tuple(pts), med, tuple(traces), tmed))
    ids = _method_ids(rows)
    groups: dict[str, list[str]] = {}
    for m in medians:
        groups.setdefault(ids.get(m, m), []).append(m)
    sweeps = tuple((i, tuple(sorted(ms, key=lambda m: medians[m][0]))) for i, ms in sorted(groups.items()) if len(ms) > 1)
    notes = []
    if not sweeps:
        notes.append("no budget sweep in this run (a sweep is one method id run under several labels/options)")
    return WorkPrecision(protocol, metric, label, higher_is_better, tuple(series), sweeps,
                         pareto_front(medians, higher_is_better), left, tuple(notes))
