"""``svrbench table --fscore-curve``: F-scores at new thresholds from the records' histograms (no re-evaluation),
and native columns beside aligned ones in the tables."""

from pathlib import Path

import numpy as np
import pytest

from svrbench.bench.harness.records import Record
from svrbench.metrics import fscore
from svrbench.metrics.chamfer import NNResult
from svrbench.metrics.histogram import summarize


def _rec(method, item, dp, dg, native_shift=0.0):
    z = np.zeros(1, np.int64)
    f = fscore(NNResult(dp, dg, z, z), [0.05], op="<=")[0.05].fscore
    fn = fscore(NNResult(dp + native_shift, dg + native_shift, z, z), [0.05], op="<=")[0.05].fscore
    return Record(key="k", status="ok", method={"id": method, "label": method},
                  item={"id": item, "category": "c", "dataset": "d", "dataset_version": "1"},
                  protocol={"name": "p", "version": 1, "approximate": True, "paper": "paper"},
                  metrics={"chamfer_l1": float(dp.mean()), "fscore": {"0.05": f}, "native:chamfer_l1": float(dp.mean()) + 1,
                           "native:fscore": {"0.05": fn}},
                  distances={"aligned": summarize(dp, dg), "native": summarize(dp + native_shift, dg + native_shift)})


@pytest.fixture
def run(tmp_path: Path):
    rng = np.random.default_rng(5)
    dists = {}
    for m in ("alpha", "beta"):
        for i in ("i0", "i1", "i2"):
            dp, dg = rng.random(500) * 0.1, rng.random(400) * 0.12
            dists[(m, i)] = (dp, dg)
            _rec(m, i, dp, dg, native_shift=0.03).save(tmp_path)
    Record.from_json({**Record(key="k", status="ok", method={"id": "alpha", "label": "alpha"},
                                item={"id": "old"}, protocol={"name": "p"}).to_json(), "schema": 2}).save(tmp_path)
    return tmp_path, dists


def test_fscore_curve_reaggregates_at_a_new_threshold(run, capsys):
    from svrbench.bench.cli import main
    from svrbench.reports.curves import build_curves
    from svrbench.reports.run import load_run

    path, dists = run
    curves = {(c.protocol, c.variant): c for c in build_curves(load_run(path), [0.03, 0.05])}
    c = curves[("p", "aligned")]
    assert c.items == ("i0", "i1", "i2") and c.left_out == 1  # the schema-2 record loads, has no histogram
    z = np.zeros(1, np.int64)
    for m in ("alpha", "beta"):
        want = np.mean([fscore(NNResult(*dists[(m, i)], z, z), [0.03])[0.03].fscore for i in c.items])
        assert c.points[m][0][3] == pytest.approx(want, rel=1e-12) and c.exact == (True, True)
    nat = curves[("p", "native")].points["alpha"][1][3]
    assert nat < c.points["alpha"][1][3]
    assert main(["table", str(path), "--fscore-curve", "0.03", "0.0333"]) == 0
    out = capsys.readouterr().out
    assert "p [aligned]" in out and "p [native]" in out and "~0.0333" in out
    assert (path / "tables" / "fscore_curve.csv").read_text().count("\n") == 1 + 2 * 2 * 2


def test_tables_show_native_beside_aligned(run):
    from svrbench.reports.run import load_run
    from svrbench.reports.tables import build_table

    t = build_table(load_run(run[0]), metrics=["fscore", "chamfer_l1"])
    labels = [c.label for c in t.columns]
    assert labels.index("F@0.05 (native)") == labels.index("F@0.05") + 1
    assert labels.index("CD-L1 (native)") == labels.index("CD-L1") + 1
    assert all(c.higher_is_better is not None for c in t.columns)
