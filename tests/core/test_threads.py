"""The per-process thread budget (bench/core/threads.py): parsed from OMP_NUM_THREADS, applied to open3d's TBB
pool, drjit's pool and onnxruntime's, and without effect on results (nearest neighbours, renders, ONNX outputs)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from svrbench.bench.core import threads

PROBE = """
import json
from svrbench.bench.core.threads import budget, cap_drjit, import_open3d
o3d = import_open3d()
cap_drjit()
import drjit as dr
print(json.dumps({"budget": budget(), "open3d": o3d.utility.get_max_threads(), "drjit": dr.thread_count()}))
"""


@pytest.mark.parametrize("value, expected", [("3", 3), ("1", 1), ("0", None), ("-2", None), ("two", None), ("", None)])
def test_budget_reads_omp_num_threads(monkeypatch, value, expected):
    monkeypatch.setenv("OMP_NUM_THREADS", value)
    assert threads.budget() == expected


def test_budget_unset_and_limit_keeps_a_users_setting(monkeypatch):
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    assert threads.budget() is None
    threads.limit(1)
    assert threads.budget() == 1
    threads.limit(4)  # the first setting (the user's, or the executor's) stays
    assert threads.budget() == 1


def test_per_worker_share():
    cores = os.cpu_count() or 1
    assert threads.per_worker(1) == cores
    assert threads.per_worker(cores * 4) == 1


def test_budget_caps_open3d_and_drjit_in_a_fresh_process():
    pytest.importorskip("drjit")
    o3d = pytest.importorskip("open3d")
    if not hasattr(o3d.utility, "set_max_threads"):
        pytest.skip("open3d < 0.20 has no thread cap")
    env = dict(os.environ, OMP_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert json.loads(out.stdout.strip().splitlines()[-1]) == {"budget": 1, "open3d": 1, "drjit": 1}


def test_nearest_neighbours_do_not_depend_on_open3d_threads():
    o3d = pytest.importorskip("open3d")
    if not hasattr(o3d.utility, "set_max_threads"):
        pytest.skip("open3d < 0.20 has no thread cap")
    from svrbench.metrics.nearest import NearestIndex

    rng = np.random.default_rng(3)
    pts, q = rng.normal(size=(20000, 3)), rng.normal(size=(30000, 3)) * 1.3
    try:
        o3d.utility.set_max_threads(1)
        one = NearestIndex(pts).query(q)
        o3d.utility.set_max_threads(0)  # automatic: every core
        many = NearestIndex(pts).query(q)
    finally:
        o3d.utility.set_max_threads(threads.budget() or 0)
    assert np.array_equal(one[0], many[0]) and np.array_equal(one[1], many[1])


def test_renders_do_not_depend_on_drjit_threads(tmp_path):
    dr = pytest.importorskip("drjit")
    pytest.importorskip("mitsuba")
    from conftest import make_sphere

    from svrbench.bench.core.camera import Camera
    from svrbench.bench.render.mitsuba import RenderScene

    make_sphere(subdivisions=3, radius=0.5).export(tmp_path / "sphere.ply")
    scene = RenderScene.from_file(tmp_path / "sphere.ply")
    cam = Camera(elevation=20.0, azimuth=30.0, radius=2.5, fov_deg=40.0, width=48, height=40)
    before = dr.thread_count()
    try:
        dr.set_thread_count(1)
        one = scene.render(cam, spp=4, outputs=("rgb", "alpha", "mask"), seed=5)
        dr.set_thread_count(max(2, before))
        many = scene.render(cam, spp=4, outputs=("rgb", "alpha", "mask"), seed=5)
    finally:
        dr.set_thread_count(before)
    assert one.rgb_linear.max() > 0
    for a, b in ((one.rgb_linear, many.rgb_linear), (one.alpha, many.alpha), (one.mask, many.mask)):
        assert np.array_equal(a, b)


def test_the_onnx_session_takes_the_budget_and_its_outputs_do_not_depend_on_it(monkeypatch):
    pytest.importorskip("onnxruntime")
    import svrbench.methods.learned as learned
    from svrbench.methods.learned.onnx_method import _session, load_spec

    spec = load_spec(Path(learned.__file__).parent / "weights" / "occnet-procedural-ours.toml")
    outs = {}
    for n in (1, 2):
        monkeypatch.setenv("OMP_NUM_THREADS", str(n))
        sess, name, _ = _session(spec)
        assert sess.get_session_options().intra_op_num_threads == n
        shape = [d if isinstance(d, int) else 1 for d in sess.get_inputs()[0].shape]
        x = np.random.default_rng(0).random(shape, dtype=np.float32)
        outs[n] = sess.run(None, {name: x})
    assert all(np.array_equal(a, b) for a, b in zip(outs[1], outs[2]))


ALIGN_PROBE = """
import hashlib, numpy as np
from svrbench.bench.eval.align import AlignSettings, align
rng = np.random.default_rng(7)
gt = rng.normal(size=(6000, 3)) * [0.5, 0.3, 0.2]
pred = (gt[::-1] + rng.normal(0, 0.01, gt.shape)) @ np.array([[0.8, 0, 0.6], [0, 1, 0], [-0.6, 0, 0.8]]).T * 1.3
h = hashlib.sha1()
for mode in ("yaw", "so3"):
    a = align(pred, gt, AlignSettings(mode=mode, scales=(1.0,) if mode == "so3" else AlignSettings().scales,
                                      final_points=4000, medium_points=2000))
    h.update(a.matrix.tobytes())
print(h.hexdigest())
"""


def test_the_alignment_does_not_depend_on_the_thread_budget():
    """numpy's matrix products (OpenBLAS) and open3d's queries in the alignment give the same bits at 1 and 2
    threads, so records are identical across executors and worker counts."""
    out = {}
    for n in ("1", "2"):
        env = dict(os.environ, OMP_NUM_THREADS=n, OPENBLAS_NUM_THREADS=n)
        r = subprocess.run([sys.executable, "-c", ALIGN_PROBE], env=env, capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr[-2000:]
        out[n] = r.stdout.strip().splitlines()[-1]
    assert out["1"] == out["2"]
