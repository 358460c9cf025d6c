"""Paired statistics: sign-flip p-values (exact and sampled, against scipy), Holm, the paired bootstrap,
rank stability, and the report's marks from stored records."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from svrbench.bench.harness.records import Record
from svrbench.reports.paired import compare_table, significance_marks
from svrbench.reports.run import load_run
from svrbench.reports.stats import holm, paired_differences, rank_stability, ranks, sign_flip_pvalue
from svrbench.reports.tables import build_table


def test_sign_flip_exact_by_hand():
    # n = 3, all positive: of the 8 sign patterns only ++ + and - - - reach |mean| 2
    assert sign_flip_pvalue([1.0, 2.0, 3.0]) == pytest.approx(2 / 8)
    assert sign_flip_pvalue([1.0] * 5) == pytest.approx(2 / 32)
    assert sign_flip_pvalue([0.0, 0.0]) == 1.0
    # symmetric around 0: every pattern's |mean| >= 0 = the observed
    assert sign_flip_pvalue([1.0, -1.0]) == 1.0


def test_sign_flip_matches_scipy_permutation_test():
    from scipy.stats import permutation_test

    rng = np.random.default_rng(3)
    d = rng.normal(0.4, 1.0, 10)
    ref = permutation_test((d,), np.mean, permutation_type="samples", alternative="two-sided", n_resamples=np.inf)
    assert sign_flip_pvalue(d) == pytest.approx(ref.pvalue, rel=1e-9)
    # sampled for n > 12: within Monte Carlo error of the exact value (scipy, exact over 2^16 patterns)
    d = rng.normal(0.3, 1.0, 16)
    ref = permutation_test((d,), np.mean, permutation_type="samples", alternative="two-sided", n_resamples=np.inf)
    assert sign_flip_pvalue(d, resamples=20000) == pytest.approx(ref.pvalue, abs=0.01)


def test_holm_by_hand():
    # sorted 0.01, 0.03, 0.04 times 3, 2, 1 -> 0.03, 0.06, 0.04 -> monotone 0.03, 0.06, 0.06
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.5, 0.9]) == pytest.approx([1.0, 1.0])
    assert holm([]) == []


def test_paired_differences_keep_the_pairing():
    # b = a + 1 exactly: unpaired the spread of a hides the difference; paired it is constant
    a = np.array([0.1, 5.0, 2.0, 9.0, 3.0, 7.0, 1.0, 4.0, 6.0, 8.0])
    out = paired_differences({"a": a, "b": a + 1.0, "c": a})
    ab = next(p for p in out if (p.a, p.b) == ("a", "b"))
    assert ab.mean == pytest.approx(-1.0) and (ab.lo, ab.hi) == pytest.approx((-1.0, -1.0))
    assert ab.p == pytest.approx(2 / 1024) and ab.p_holm == pytest.approx(3 * 2 / 1024) and ab.significant()
    ac = next(p for p in out if (p.a, p.b) == ("a", "c"))
    assert ac.mean == 0.0 and ac.p == 1.0 and not ac.significant()
    with pytest.raises(ValueError):
        paired_differences({"a": [1.0, 2.0], "b": [1.0]})


def test_ranks_and_rank_stability():
    assert ranks(np.array([3.0, 1.0, 3.0]), True).tolist() == [1, 3, 1]
    assert ranks(np.array([3.0, 1.0, 2.0]), False).tolist() == [3, 1, 2]
    rng = np.random.default_rng(0)
    base = rng.normal(0, 1, 20)
    vals = {"best": base + 10, "noisy1": base + rng.normal(0, 1, 20), "noisy2": base + rng.normal(0, 1, 20)}
    s = rank_stability(vals, True, resamples=500)
    assert s["observed"]["best"] == 1 and s["holds"]["best"] == 1.0
    assert s["distribution"]["best"] == [1.0, 0.0, 0.0]
    assert 0.0 < s["holds"]["noisy1"] < 1.0 and sum(s["distribution"]["noisy1"]) == pytest.approx(1.0)
    assert s["n"] == 20 and s["resamples"] == 500


def _rec(method, item, value):
    return Record(key="k", status="ok", error=None,
                  method={"id": method, "label": method, "version": "1", "spec": {"id": method, "options": {}}},
                  item={"id": item, "category": "c", "dataset": "synthetic", "dataset_version": "1"},
                  protocol={"name": "p", "version": 1, "approximate": False, "paper": "x"},
                  metrics={"chamfer_l1": value, "fscore": {"0.05": 100 - 100 * value}}, skipped={},
                  timings={"reconstruct_s": 1.0, "total_s": 2.0})


def test_marks_from_stored_records(tmp_path: Path):
    run_dir = tmp_path / "run"
    items = [f"i{k}" for k in range(10)]
    for k, item in enumerate(items):
        _rec("good", item, 0.01 + 0.001 * k).save(run_dir)
        _rec("bad", item, 0.05 + 0.001 * k).save(run_dir)  # worse on every item
        _rec("tie", item, 0.01 + 0.001 * k + (0.0005 if k % 2 else -0.0005)).save(run_dir)  # +- around good
    run = load_run(run_dir)
    t = build_table(run, ["p"])
    comps = compare_table(run, t)
    cd = next(c for c in comps if c.metric == "chamfer_l1")
    assert cd.n == 10 and len(cd.pairs) == 3
    bad_good = next(p for p in cd.pairs if {p.a, p.b} == {"bad", "good"})
    assert bad_good.mean == pytest.approx(0.04) and bad_good.significant()
    good_tie = next(p for p in cd.pairs if {p.a, p.b} == {"good", "tie"})
    assert good_tie.mean == pytest.approx(0.0, abs=1e-12) and not good_tie.significant()
    marks = significance_marks(t, comps)
    j = next(j for j, c in enumerate(t.columns) if c.metric == "chamfer_l1")
    assert marks == {("bad", j): True, ("bad", next(j for j, c in enumerate(t.columns) if c.metric == "fscore@0.05")): True}
    assert cd.stability["holds"]["bad"] == 1.0 and cd.stability["observed"]["bad"] == 3


def test_report_section_and_csv(tmp_path: Path):
    import csv

    from svrbench.reports.pages import build_site

    run_dir = tmp_path / "run"
    for k in range(8):
        _rec("good", f"i{k}", 0.01 + 0.001 * k).save(run_dir)
        _rec("bad", f"i{k}", 0.05 + 0.001 * k).save(run_dir)
    out = tmp_path / "site"
    build_site(load_run(run_dir), out, renders=False, viewer=False, figures=False)
    html = (out / "index.html").read_text()
    assert "Paired differences and rank stability (2 column(s))" in html
    assert html.count(" *</td>") == 2  # bad's CD-L1 and F cells: worse than good on all 8 items (p = 2/256)
    rows = list(csv.reader((out / "paired.csv").open()))
    assert rows[0][:4] == ["protocol", "metric", "a", "b"] and len(rows) == 3
    cd = next(r for r in rows if r[1] == "chamfer_l1")
    assert (cd[2], cd[3], cd[4]) == ("bad", "good", "8") and float(cd[5]) == pytest.approx(0.04)
    assert float(cd[8]) == pytest.approx(2 / 256) and cd[10] == "true"
