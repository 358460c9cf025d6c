"""The smooth superquadric unions of the training data (``methods/learned/blobs.py``) and their place in the
procedural set (``data.DataConfig.blob_fraction``)."""

from __future__ import annotations

import math

import numpy as np

from svrbench.methods.learned import blobs as B
from svrbench.methods.learned import data as D
from svrbench.methods.learned import depth_data as DD


def _mesh(comps, res=64):
    import trimesh

    v, f = B.mesh_components(comps, res)
    return trimesh.Trimesh(v, f, process=False)


def test_one_quadric_component_is_its_ellipsoid():
    """Exponent 2, one component: the surface is the ellipsoid of those semi-axes (volume 4/3 pi abc
    within 2 %, every vertex on it), watertight and wound outward, wherever it is turned."""
    rng = np.random.default_rng(3)
    R = B._rotation(rng)
    r, c = np.array([0.5, 0.2, 0.3]), np.array([0.1, -0.2, 0.3])
    m = _mesh([(c, R, r, 2.0)])
    assert m.is_watertight and m.volume > 0
    assert abs(m.volume / (4 / 3 * math.pi * r.prod()) - 1) < 0.02
    q = (np.asarray(m.vertices) - c) @ R.T / r
    assert np.abs(np.linalg.norm(q, axis=1) - 1).max() < 0.02


def test_a_high_exponent_component_is_a_rounded_box():
    """Exponent 6: the volume lies between the inscribed ellipsoid's and the box's (8 abc)."""
    r = np.array([0.3, 0.2, 0.1])
    m = _mesh([(np.zeros(3), np.eye(3), r, 6.0)])
    assert 4 / 3 * math.pi * r.prod() * 1.2 < m.volume < 8 * r.prod()


def test_a_union_is_one_closed_piece_that_holds_its_parts():
    """Two overlapping ellipsoids: one watertight piece whose volume is at least the larger part's and at
    most the sum plus the fillet, with both centres inside (field < 1)."""
    a = (np.zeros(3), np.eye(3), np.array([0.3, 0.3, 0.3]), 2.0)
    b = (np.array([0.35, 0.0, 0.0]), np.eye(3), np.array([0.15, 0.15, 0.15]), 2.0)
    m = _mesh([a, b])
    va, vb = (4 / 3 * math.pi * p[2].prod() for p in (a, b))
    assert m.is_watertight and len(m.split(only_watertight=False)) == 1
    assert va < m.volume < 1.2 * (va + vb)
    assert (B.field(np.array([a[0], b[0]]), [a, b]) < 1).all()


def test_random_blobs_are_closed_and_seeded():
    import trimesh

    for seed in range(3):
        v, f, desc = B.blob_mesh(np.random.default_rng(seed))
        v2, f2, _ = B.blob_mesh(np.random.default_rng(seed))
        assert np.array_equal(v, v2) and np.array_equal(f, f2)
        m = trimesh.Trimesh(v, f, process=False)
        assert m.is_watertight and m.volume > 0 and 2 <= desc["components"] <= 6


def test_blob_fraction_keeps_the_sets_made_before_it_and_mixes_blobs_in():
    """At 0 the config hash is that of the two-depth set made before blobs existed (session 19's record:
    29b98419b39a5155), so existing caches and records stand; at 0.3 the hash moves and about 30 % of the
    shapes are blobs, canonical (resting on y = 0)."""
    before = "29b98419b39a5155"
    assert DD.DepthDataConfig(base=D.DataConfig(n_shapes=6400)).hash() == before
    assert DD.DepthDataConfig(base=D.DataConfig(n_shapes=6400, blob_fraction=0.3)).hash() != before
    kinds = []
    for i in range(40):
        v, f, desc, _ = D.build_shape(0, i, 0.6, 0.3)
        kinds.append(desc["kind"])
        if desc["kind"] == "blob":
            assert abs(v[:, 1].min()) < 1e-9 and len(desc["geometry_sha256"]) == 16
    assert 4 <= kinds.count("blob") <= 22
    # the shipped set's first three shapes (their geometry hashes in its cache's meta.json, session 22)
    assert [D.build_shape(0, i)[2]["geometry_sha256"] for i in range(3)] == \
        ["073671f8f1f78241", "a178dbef7478a755", "6ddf77c41cbef621"]
