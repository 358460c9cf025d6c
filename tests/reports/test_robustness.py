"""Robustness sweep: the perturbations (by hand), the sweep's levels as runs, and the degradation curves."""

from pathlib import Path

import numpy as np
import pytest
import trimesh

from svrbench.bench.core.errors import InputError
from svrbench.bench.harness.records import Record
from svrbench.bench.harness.sweep import parse_sweep
from svrbench.datasets.perturbed import background, jpeg, occlude, resize
from svrbench.reports.robustness import curves, normalized_auc


def _view():
    rng = np.random.default_rng(0)
    rgb = rng.random((40, 60, 3)).astype(np.float32)
    mask = np.zeros((40, 60), bool)
    mask[5:25, 10:30] = True  # bbox columns 10..29 (20 wide)
    return rgb, mask


def test_occlusion_covers_the_right_fraction_of_the_bbox():
    rgb, mask = _view()
    r, m = occlude(rgb, mask, 0.25)
    assert m[5:25, 10:25].all() and not m[:, 25:].any()  # 5 of 20 columns removed
    assert (r[5:25, 25:30] == 0.5).all() and np.array_equal(r[:, :25], rgb[:, :25])
    r0, m0 = occlude(rgb, mask, 0.0)
    assert np.array_equal(m0, mask) and np.array_equal(r0, rgb)


def test_background_jpeg_and_resolution():
    rgb, mask = _view()
    b = background(rgb, mask, 0)
    assert (b[~mask] == 0).all() and np.array_equal(b[mask], rgb[mask])
    n = background(rgb, mask, 1, seed=3)
    assert np.array_equal(n, background(rgb, mask, 1, seed=3)) and n[~mask].std() > 0.2
    smooth = np.tile(np.linspace(0, 1, 60, dtype=np.float32)[None, :, None], (40, 1, 3))
    assert np.abs(jpeg(smooth, 95) - smooth).mean() < 0.01
    assert np.abs(jpeg(rgb, 5) - rgb).mean() > np.abs(jpeg(rgb, 95) - rgb).mean()
    r, m = resize(rgb, mask, 30)
    assert r.shape == (20, 30, 3) and m.shape == (20, 30)
    assert m[3:12, 5:15].all() and not m[13:, :].any()  # the 2x-down mask of rows 5..24, columns 10..29
    assert r[0, 0] == pytest.approx(rgb[0:2, 0:2].mean(axis=(0, 1)), abs=1e-5)  # area (box) filter


def test_perturbed_dataset_moves_the_camera_and_changes_the_input(tmp_path):
    from svrbench.datasets.registry import load_dataset

    meshes = tmp_path / "meshes"
    meshes.mkdir()
    trimesh.creation.box((1.0, 0.6, 0.4)).export(meshes / "brick.obj")
    base = load_dataset("folder", root=str(meshes))
    (b,) = base.items()
    up = load_dataset("perturbed", base="folder", kind="elevation", level=15, root=str(meshes), cache_dir=str(tmp_path / "e"))
    (u,) = up.items()
    assert u.camera.elevation == pytest.approx(b.camera.elevation + 15) and u.gt_path == b.gt_path
    occ = load_dataset("perturbed", base="folder", kind="occlusion", level=0.5, root=str(meshes), cache_dir=str(tmp_path / "o"))
    (o,) = occ.items()
    vb, vo = base.reference_view(b), occ.reference_view(o)
    assert vo.mask.sum() < 0.7 * vb.mask.sum() and o.camera == b.camera
    assert Path(u.image_path).read_bytes() != Path(o.image_path).read_bytes()
    assert up.version != occ.version
    with pytest.raises(InputError, match="level"):
        load_dataset("perturbed", base="folder", kind="jpeg", level=0, root=str(meshes))
    with pytest.raises(InputError, match="kind"):
        load_dataset("perturbed", base="folder", kind="lighting", level=1, root=str(meshes))


def test_sweep_levels_are_runs(tmp_path):
    data = {"run": {"out": str(tmp_path / "sw")}, "dataset": {"name": "synthetic", "limit": 2},
            "methods": [{"id": "oracle"}], "protocols": {"names": ["onet"]},
            "robustness": {"jpeg": [90, 10], "elevation": [-10, 0, 10]}}
    levels = parse_sweep(data, "sweep.toml", tmp_path)
    assert [(lv.kind, lv.level) for lv in levels] == [("jpeg", 90.0), ("jpeg", 10.0), ("elevation", -10.0),
                                                      ("elevation", 0.0), ("elevation", 10.0)]
    assert str(levels[1].out).endswith("sw/jpeg/10")
    ds = levels[0].config.dataset
    assert ds.name == "perturbed" and ds.options["base"] == "synthetic" and ds.limit == 2
    assert levels[0].config.fingerprint() != levels[1].config.fingerprint()  # own cache keys
    for bad in ({"lighting": [1]}, {"jpeg": []}, {"jpeg": ["x"]}, {}):
        with pytest.raises(InputError, match="robustness"):
            parse_sweep({**data, "robustness": bad}, "sweep.toml", tmp_path)


def test_auc_by_hand_and_curves_from_records(tmp_path):
    assert normalized_auc([0, 1, 3], [1, 1, 0]) == pytest.approx((1 + 1.0) / 3)
    assert normalized_auc([3, 0, 1], [0, 1, 1]) == pytest.approx(2 / 3)  # sorted first
    levels = []
    for level, vals in ((0.0, {"a": 90.0, "b": 80.0}), (0.5, {"a": 70.0, "b": 40.0})):
        run = tmp_path / f"occ{level}"
        for m, v in vals.items():
            for item in ("i0", "i1"):
                Record(key="k", status="ok", error=None,
                       method={"id": m, "label": m, "version": "1", "spec": {"id": m, "options": {}}},
                       item={"id": item, "category": "c", "dataset": "perturbed", "dataset_version": "1"},
                       protocol={"name": "p", "version": 1, "approximate": False, "paper": "x"},
                       metrics={"fscore": {"0.05": v + (1.0 if item == "i0" else -1.0)}}, skipped={},
                       timings={"total_s": 1.0}).save(run)
        levels.append(("occlusion", level, run))
    cs = curves(levels)
    a = next(c for c in cs if c.method == "a")
    assert a.levels == (0.0, 0.5) and a.values == pytest.approx((90.0, 70.0)) and a.n == (2, 2)
    assert a.auc == pytest.approx(80.0)
    assert next(c for c in cs if c.method == "b").auc == pytest.approx(60.0)


def test_shipped_sweep_loads():
    from svrbench.bench.harness.sweep import load_sweep

    levels = load_sweep(Path(__file__).resolve().parents[2] / "bench" / "configs" / "sweeps" / "robustness.toml")
    assert {lv.kind for lv in levels} == {"elevation", "occlusion", "jpeg"} and len(levels) == 11
    assert all(lv.config.dataset.name == "perturbed" for lv in levels)
