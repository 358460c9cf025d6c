"""The issue-24 presets and the --metrics words that turn their tables on; a real GSO object through the
runner's path (skipped without ../shared/data)."""

import json

import pytest
import trimesh

from svrbench.bench.cli import main
from svrbench.bench.core.errors import InputError
from svrbench.bench.core.meshio import load_mesh
from svrbench.bench.eval.cell import ImageInputs, evaluate_cell
from svrbench.bench.eval.protocol import load_protocol


def test_presets():
    vh, mh, bb = (load_protocol(n) for n in ("visible_hidden", "mesh_health", "bench_beyond"))
    assert vh.visibility.tolerance == 0.01 and vh.health is None and vh.normal_maps is None
    assert vh.sampling == load_protocol("onet").sampling  # the same GT points as onet: its cache is shared
    assert mh.health is not None and not mh.geometry_metrics and mh.visibility is None
    assert bb.visibility and bb.health and bb.normal_maps.rig == "syncdreamer_16"
    # a new table leaves the fingerprints of protocols without it as they were (their records stay valid)
    onet = load_protocol("onet")
    assert onet.fingerprint() == onet.with_overrides().fingerprint() and onet.visibility is None


def test_metrics_words_turn_tables_on(tmp_path, capsys):
    p = load_protocol("onet").with_overrides(metrics=("fscore", "visibility", "health", "normal_maps"))
    assert p.geometry_metrics == ("fscore",) and p.visibility and p.health and p.normal_maps
    q = load_protocol("bench_beyond").with_overrides(metrics=("chamfer",))
    assert q.visibility is None and q.health is None and q.normal_maps is None
    with pytest.raises(InputError, match="--metrics"):
        load_protocol("onet").with_overrides(metrics=("visibility",))
    path = tmp_path / "s.ply"
    trimesh.creation.icosphere(subdivisions=3, radius=0.5).export(path)
    assert main(["evaluate", str(path), str(path), "--metrics", "health", "--json"]) == 0
    m = json.loads(capsys.readouterr().out)["metrics"]
    assert m["watertight"] == 100.0 and m["triangles"] == 1280 and m["chamfer_l1"] is None


def test_gso_object_oracle_is_perfect_on_every_new_column(shared_data):
    from svrbench.datasets.registry import load_dataset

    ds = load_dataset("gso", root=str(shared_data / "gso"))
    item = sorted(ds.items(), key=lambda i: i.id)[0]
    gt = load_mesh(item.gt_path, item.gt_frame)
    proto = load_protocol("bench_beyond").with_overrides(samples=30000)
    images = ImageInputs(item.gt_path, item.gt_frame, item, lambda: None)
    res = evaluate_cell(gt, gt, proto, images)
    m = res.metrics
    assert m["visible:fscore"]["0.05"] == 100.0 and m["hidden:fscore"]["0.05"] == 100.0
    assert 10.0 < m["visible_share"] < 60.0  # a single view sees part of an object
    assert m["has_uv"] == 100.0 and m["triangles"] > 1000 and m["file_mb"] > 0
    assert m["normal_angle"] < 0.1 and m["normal_acc"]["11.25"] > 99.9
    assert res.notes["visibility"]["gt_visible"] + res.notes["visibility"]["gt_hidden"] == 30000
