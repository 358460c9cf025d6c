"""Mesh health: each column on a mesh built to have (or lack) exactly that property."""

import numpy as np
import pytest
import trimesh

from svrbench.bench.eval.cell import evaluate_cell
from svrbench.bench.eval.catalogue import HEALTH_METRICS
from svrbench.bench.eval.protocol import load_protocol, parse_protocol
from svrbench.datasets import mesh_from_arrays
from svrbench.bench.core.meshio import load_mesh
from svrbench.metrics.health import manifold_status, mesh_health


def _box(extents=(1.0, 1.0, 1.0), offset=(0.0, 0.0, 0.0)):
    b = trimesh.creation.box(extents=extents)
    b.apply_translation(offset)
    return np.asarray(b.vertices, float), np.asarray(b.faces, np.int64)


def test_closed_box_is_healthy():
    v, f = _box()
    h = mesh_health(v, f)
    assert h["watertight"] == 100.0 and h["edge_manifold"] == 100.0 and h["non_manifold_edges"] == 0
    assert h["components"] == 1 and h["floater_share"] == 0.0
    assert h["self_intersections"] == 0 and h["degenerate_faces"] == 0
    assert (h["triangles"], h["vertices"]) == (12, 8)
    assert h["has_uv"] is None and h["file_mb"] is None
    assert manifold_status(v, f) == "NoError"


def test_open_box_is_not_watertight_but_edge_manifold():
    v, f = _box()
    h = mesh_health(v, f[2:])  # one side (two triangles) removed
    assert h["watertight"] == 0.0 and h["edge_manifold"] == 100.0
    assert manifold_status(v, f[2:]) != "NoError"


def test_floater_share_is_the_area_outside_the_largest_component():
    v1, f1 = _box((1.0, 1.0, 1.0))
    v2, f2 = _box((0.5, 0.5, 0.5), offset=(3.0, 0.0, 0.0))  # area 1.5 against 6
    v, f = np.vstack([v1, v2]), np.vstack([f1, f2 + len(v1)])
    h = mesh_health(v, f)
    assert h["components"] == 2
    assert h["floater_share"] == pytest.approx(100 * 1.5 / 7.5)
    assert h["watertight"] == 100.0  # each part closed


def test_split_vertices_are_welded_for_topology():
    v, f = _box()
    soup = v[f].reshape(-1, 3)  # every triangle its own 3 vertices: a UV-seam-like split everywhere
    h = mesh_health(soup, np.arange(len(soup)).reshape(-1, 3))
    assert h["vertices"] == 36 and h["watertight"] == 100.0 and h["components"] == 1


def test_non_manifold_edge_counted():
    v, f = _box()
    # a fin: a third triangle on the edge (v0, v1) of the first face
    a, b = f[0][0], f[0][1]
    v2 = np.vstack([v, [[5.0, 5.0, 5.0]]])
    f2 = np.vstack([f, [[a, b, len(v)]]])
    h = mesh_health(v2, f2)
    assert h["non_manifold_edges"] == 1 and h["edge_manifold"] == 0.0 and h["watertight"] == 0.0


def test_self_intersections_and_degenerate_faces():
    v1, f1 = _box()
    v2, f2 = _box(offset=(0.5, 0.3, 0.2))  # two overlapping boxes in one mesh: their walls cross
    v, f = np.vstack([v1, v2]), np.vstack([f1, f2 + len(v1)])
    h = mesh_health(v, f)
    assert h["self_intersections"] > 0
    assert mesh_health(v1, f1)["self_intersections"] == 0
    vd = np.vstack([v1, [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]])  # collinear: zero area
    fd = np.vstack([f1, [[8, 9, 10]]])
    assert mesh_health(vd, fd)["degenerate_faces"] == 1
    assert mesh_health(vd, fd, self_intersections=False)["self_intersections"] is None


def _health_protocol():
    return parse_protocol({"name": "mh", "paper": "ours", "metrics": {"names": []}, "health": {}}, "mh.toml")


def test_cell_reads_the_file_as_stored(tmp_path):
    b = trimesh.creation.box()
    plain = tmp_path / "plain.ply"
    b.export(plain)
    uv = np.random.default_rng(0).random((len(b.vertices), 2))
    img = __import__("PIL.Image").Image.new("RGB", (8, 8), (200, 10, 10))
    tex = trimesh.Trimesh(b.vertices, b.faces, visual=trimesh.visual.TextureVisuals(uv=uv, image=img), process=False)
    textured = tmp_path / "tex.glb"
    tex.export(textured)
    gt = mesh_from_arrays(b.vertices, b.faces)
    proto = _health_protocol()
    assert proto.health.metrics == HEALTH_METRICS
    r1 = evaluate_cell(load_mesh(plain), gt, proto)
    assert r1.metrics["has_uv"] == 0.0 and r1.metrics["has_texture"] == 0.0
    assert r1.metrics["file_mb"] == pytest.approx(plain.stat().st_size / 1e6)
    assert r1.metrics["watertight"] == 100.0 and r1.notes["health"]["manifold3d"] == "NoError"
    r2 = evaluate_cell(load_mesh(textured), gt, proto)
    assert r2.metrics["has_uv"] == 100.0 and r2.metrics["has_texture"] == 100.0
    # no geometry metric is asked: none is computed
    assert "fscore" not in r1.metrics
    r3 = evaluate_cell(mesh_from_arrays(b.vertices, b.faces), gt, proto)
    assert r3.metrics["file_mb"] is None and "not a file" in r3.skipped["file_mb"]
    assert r3.metrics["triangles"] == 12


def test_preset_mesh_health_loads():
    p = load_protocol("mesh_health")
    assert p.health is not None and not p.geometry_metrics and p.alignment is None
