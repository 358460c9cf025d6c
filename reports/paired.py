"""Paired comparisons of a run's methods, read from its stored records (nothing recomputed).

Methods are scored on the same items, so each column of a protocol table (:mod:`svrbench.reports.tables`)
is compared pairwise on its complete set (the items every method of the protocol has, ok and non-null):
per pair the mean per-item difference with a paired bootstrap interval and a sign-flip p-value, Holm-adjusted
over the column's pairs (:func:`svrbench.reports.stats.paired_differences`); and how often each method's rank
holds over bootstrap resamples of those items (:func:`svrbench.reports.stats.rank_stability`). Columns with
no direction (counts, shares) and capped columns are compared too but get no rank.
"""

from __future__ import annotations

from dataclasses import dataclass

from svrbench.reports.stats import ALPHA, BOOTSTRAP_RESAMPLES, BOOTSTRAP_SEED, PairedDiff, paired_differences, rank_stability
from svrbench.reports.tables import Table

RANK_RESAMPLES = 2_000


@dataclass(frozen=True)
class ColumnComparison:
    """One column's pairs (a - b, Holm within the column), its rank stability (None without a direction or
    with fewer than two methods) and the complete set's size."""

    protocol: str
    metric: str
    label: str
    higher_is_better: bool | None
    n: int
    pairs: tuple[PairedDiff, ...]
    stability: dict | None

    def worse_than_best(self, best: set[str], alpha: float = ALPHA) -> set[str]:
        """Methods significantly worse than every method in ``best`` (the column's best means)."""
        out = set()
        for p in self.pairs:
            for m, other in ((p.a, p.b), (p.b, p.a)):
                if other in best and m not in best and p.significant(alpha):
                    out.add(m)
        return out


def _values(run, table: Table, j: int) -> dict[str, list[float]]:
    st = table.stats[j]
    col = table.columns[j]
    by = {(r.method, r.item): r for r in run.records if r.protocol == col.protocol}
    return {m: [by[(m, i)].metrics[col.metric] for i in st.complete] for m in st.methods}


def compare_table(run, table: Table, *, resamples: int = BOOTSTRAP_RESAMPLES, seed: int = BOOTSTRAP_SEED,
                  rank_resamples: int = RANK_RESAMPLES) -> list[ColumnComparison]:
    """Every column of a one-protocol ``table`` with at least two methods and two complete items."""
    from svrbench.bench.eval.catalogue import CAPPED_METRICS, PSNR_CAP_DB

    out = []
    for j, col in enumerate(table.columns):
        st = table.stats[j]
        if len(st.methods) < 2 or st.n < 2:
            continue
        vals = _values(run, table, j)
        if col.metric.split("@", 1)[0].split(":")[-1] in CAPPED_METRICS:  # as the table: inf capped
            vals = {m: [min(v, PSNR_CAP_DB) for v in vs] for m, vs in vals.items()}
        pairs = tuple(paired_differences(vals, resamples=resamples, seed=seed))
        stab = (rank_stability(vals, col.higher_is_better, resamples=rank_resamples, seed=seed)
                if col.higher_is_better is not None else None)
        out.append(ColumnComparison(col.protocol, col.metric, col.label, col.higher_is_better, st.n, pairs, stab))
    return out


def significance_marks(table: Table, comparisons: list[ColumnComparison], alpha: float = ALPHA) -> dict:
    """``{(method, j): True}`` for cells significantly worse than the column's best (paired, Holm, ``alpha``)."""
    by = {c.metric: c for c in comparisons}
    marks = {}
    for j, col in enumerate(table.columns):
        c = by.get(col.metric)
        if c is None or col.higher_is_better is None:
            continue
        for m in c.worse_than_best(table.best(j), alpha):
            marks[(m, j)] = True
    return marks


def comparison_view(c: ColumnComparison, alpha: float = ALPHA) -> dict:
    """Display rows for the report: pairs with their numbers, and rank stability as percentages."""
    def f(x):
        return f"{x:.4g}"

    better = {True: "higher is better", False: "lower is better", None: "no direction"}[c.higher_is_better]
    rows = [{"pair": f"{p.a} − {p.b}", "mean": f(p.mean), "ci": f"[{f(p.lo)}, {f(p.hi)}]", "p": f"{p.p:.3g}",
             "p_holm": f"{p.p_holm:.3g}", "significant": p.significant(alpha)} for p in c.pairs]
    stab = None
    if c.stability:
        s = c.stability
        k = len(s["methods"])
        stab = {"ranks": list(range(1, k + 1)),
                "rows": [{"method": m, "observed": s["observed"][m], "holds": round(100 * s["holds"][m], 1),
                          "dist": [round(100 * x, 1) for x in s["distribution"][m]]} for m in s["methods"]],
                "resamples": s["resamples"]}
    return {"metric": c.metric, "label": c.label, "direction": better, "n": c.n, "rows": rows, "stability": stab}


def to_csv_rows(comparisons: list[ColumnComparison], alpha: float = ALPHA) -> list[list]:
    """Long rows: protocol, metric, a, b, n, mean(a - b), lo, hi, p, p_holm, significant."""
    head = ["protocol", "metric", "a", "b", "n", "mean_diff", "lo", "hi", "p_sign_flip", "p_holm", f"significant_{alpha:g}"]
    rows = [head]
    for c in comparisons:
        for p in c.pairs:
            rows.append([c.protocol, c.metric, p.a, p.b, p.n, repr(p.mean), repr(p.lo), repr(p.hi), repr(p.p),
                         repr(p.p_holm), str(p.significant(alpha)).lower()])
    return rows
