"""Seed spread against item spread, for methods run with several seeds (``seeds = [0, 1, 2]`` on a method
entry: labels ``<label>@seed<k>``), from the stored records.

Per protocol column, over its complete set (every seed of the group and every other method has the item):
``mean`` of the per-item seed means; ``item_sd``: SD (ddof 1) across items of the per-item seed mean (the
spread the bootstrap interval reflects); ``seed_sd_item``: the pooled within-item SD across seeds,
sqrt(mean over items of the per-item variance, ddof 1); ``seed_sd_mean``: SD (ddof 1) across seeds of each
seed's mean over the items (how far the table's number moves with the seed alone).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from svrbench.reports.tables import Table

SEED_LABEL = re.compile(r"^(?P<base>.+)@seed(?P<seed>\d+)$")


def seed_groups(methods) -> dict[str, dict[int, str]]:
    """``{base label: {seed: label}}`` for labels ``<base>@seed<k>``, groups with at least two seeds."""
    groups: dict[str, dict[int, str]] = {}
    for m in methods:
        if (g := SEED_LABEL.match(m)) is not None:
            groups.setdefault(g["base"], {})[int(g["seed"])] = m
    return {b: dict(sorted(s.items())) for b, s in sorted(groups.items()) if len(s) >= 2}


@dataclass(frozen=True)
class SeedSpread:
    method: str
    metric: str
    label: str
    seeds: tuple[int, ...]
    n: int
    mean: float
    item_sd: float
    seed_sd_item: float
    seed_sd_mean: float


def spread(x: np.ndarray) -> tuple[float, float, float, float]:
    """(mean, item_sd, seed_sd_item, seed_sd_mean) of ``x`` (n items, k seeds); see the module docstring."""
    x = np.asarray(x, np.float64)
    n, k = x.shape
    item_means = x.mean(axis=1)
    item_sd = float(item_means.std(ddof=1)) if n > 1 else 0.0
    seed_sd_item = float(np.sqrt(x.var(axis=1, ddof=1).mean())) if k > 1 else 0.0
    seed_sd_mean = float(x.mean(axis=0).std(ddof=1)) if k > 1 else 0.0
    return float(item_means.mean()), item_sd, seed_sd_item, seed_sd_mean


def seed_spreads(run, table: Table) -> list[SeedSpread]:
    """Every seeded group x column of a one-protocol ``table`` with at least one complete item."""
    groups = seed_groups(table.methods)
    out = []
    for j, col in enumerate(table.columns):
        st = table.stats[j]
        if not st.n:
            continue
        by = {(r.method, r.item): r for r in run.records if r.protocol == col.protocol}
        for base, labels in groups.items():
            if not all(m in st.methods for m in labels.values()):
                continue
            x = np.array([[by[(m, i)].metrics[col.metric] for m in labels.values()] for i in st.complete])
            mean, isd, ssi, ssm = spread(x)
            out.append(SeedSpread(base, col.metric, col.label, tuple(labels), st.n, mean, isd, ssi, ssm))
    return out


def spread_view(s: SeedSpread) -> dict:
    return {"method": s.method, "label": s.label, "seeds": ", ".join(map(str, s.seeds)), "n": s.n,
            "mean": f"{s.mean:.4g}", "item_sd": f"{s.item_sd:.3g}", "seed_sd_item": f"{s.seed_sd_item:.3g}",
            "seed_sd_mean": f"{s.seed_sd_mean:.3g}"}
