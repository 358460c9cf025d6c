"""One stored transform: every protocol that aligns, an oracle prediction (the GT under a known similarity)
evaluated as the runner does, its record written and read back, then placed by the report's own code path
(``RunMeshes.prediction`` on a run folder, the viewer's trace, the thumbnails' scene): the placement is the
record's stored ``pred_to_gt`` applied to the mesh as loaded, and it puts the oracle back on the GT."""

from __future__ import annotations

import zlib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from svrbench.bench.core.meshio import load_mesh
from svrbench.bench.eval.cell import evaluate_cell
from svrbench.bench.eval.normalize import normalization
from svrbench.bench.eval.protocol import load_protocol, protocol_names
from svrbench.bench.harness.paths import run_path
from svrbench.bench.harness.records import PLACEMENT_KEYS, ReconstructionInfo, Record
from svrbench.reports.meshes import RunMeshes, apply
from svrbench.reports.pages import _mesh_trace, _record
from svrbench.reports.run import load_run
from conftest import make_bumped_box
from svrbench.bench.core.camera import Camera
from svrbench.bench.eval.gridsearch import GRID_MODES

ALIGNING = [n for n in protocol_names() if load_protocol(n).alignment is not None]
POINTS = 8000  # surface samples and final alignment points (the protocols' own counts are 10k-20k)
# Max distance of the placed oracle's vertices from the GT vertices they came from, in units of the GT's longest
# bbox side. The alignment limits this, not the placement: its last ICP steps take exact correspondences on two
# independent sample sets, which puts the oracle 1.3e-4 off (9.3e-4 for matchpropmesh, rotation only, each mesh
# normalised by its own box); point-to-point ICP at d24a212 gave 6e-4 .. 2.5e-3. A wrong placement is far outside
# this (the report's old re-derivation put an aligned oracle 9.5 % off on matchpropmesh_gso's gt_rotation, 26 % on
# zeroshape's normalisation); the placement itself is checked exactly above, against the stored transform and
# independently computed normalisations.
ORACLE_TOL = 2e-3
SAME_TOL = 1e-9  # the report's placement vs the stored pred_to_gt on the mesh as loaded, in GT sizes


# ZeroShape's brute force renormalises the prediction at the mean and x / y extents of its samples
# (normalize_pc), so the placed oracle is off by the sampling error of those (~ radius / sqrt(n)): 1.2e-2 of
# the GT size at n = GRID_POINTS (measured); the exhaustive grids run on fewer points (6,912 / 14,336 rotations).
GRID_POINTS = 1500
GRID_TOL = {"zeroshape_grid": 0.03}


def _fast(p):
    """The protocol with fewer points (normalisation, gt_rotation, search and ICP settings as they are)."""
    a = p.alignment
    n = GRID_POINTS if a.mode in GRID_MODES else POINTS
    counts = {"final_points": n, "medium_points": min(n, 4000), "coarse_points": 1000}
    return replace(p, sampling=replace(p.sampling, n=min(p.sampling.n, n)),
                   alignment=replace(a, **{k: v for k, v in counts.items() if hasattr(a, k)}))


def _signed_permutation(rng) -> np.ndarray:
    p = np.eye(3)[rng.permutation(3)] * rng.choice([-1.0, 1.0], 3)
    if np.linalg.det(p) < 0:
        p[:, 0] *= -1
    return p


def _oracle_rotation(a, rng) -> np.ndarray:
    """Yaw mode: a rotation about +Y. SO(3) mode: any rotation, except for a protocol that fits no scale
    (scales = [1] and rigid ICP, MatchPropMesh): each mesh's bbox normalisation is not rotation-equivariant,
    so only rotations that keep the bbox (signed axis permutations) can be undone exactly there."""
    if a.mode == "yaw":
        return Rotation.from_euler("y", rng.uniform(0, 360), degrees=True).as_matrix()
    if (tuple(a.scales) == (1.0,) and not a.icp_scale) or a.mode in GRID_MODES:  # a grid holds these exactly
        return _signed_permutation(rng)
    return Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()


def _rot_about(axis: str, deg: float) -> np.ndarray:
    return Rotation.from_euler(axis, deg, degrees=True).as_matrix()  # right-handed, about the canonical axis


@pytest.fixture(scope="module")
def gt_file(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("gt") / "gt.ply"
    make_bumped_box().export(p)
    return p


@pytest.mark.parametrize("name", ALIGNING)
def test_report_places_the_oracle_on_the_gt_by_the_stored_transform(name, gt_file, tmp_path):
    proto = load_protocol(name)
    p = _fast(proto)
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    rot = proto.gt_rotation
    item = rot.degrees[0][0] if rot is not None and rot.degrees else "item-0"  # a row of its table, if any

    # the oracle: the GT under a random similarity, written to the method's work folder as a method would
    gt = load_mesh(gt_file)
    size = float((gt.vertices.max(0) - gt.vertices.min(0)).max())
    r, s, t = _oracle_rotation(p.alignment, rng), rng.uniform(0.5, 2.0), rng.uniform(-1.0, 1.0, 3)
    cam = Camera(20.0, 30.0, 3.0)  # zeroshape measures extents along the input camera's axes
    if p.alignment.mode == "zeroshape_grid":  # a rotation its grid (in view coordinates) undoes exactly
        from svrbench.bench.eval.gridsearch import zeroshape_rotations

        A = cam.w2c_opencv()[:3, :3]
        r = A.T @ zeroshape_rotations()[int(rng.integers(6912))].T @ A
    run = tmp_path / "run"
    work = run_path(run, "work", "oracle-sim", item)
    work.mkdir(parents=True)
    m = make_bumped_box()
    m.vertices = s * np.asarray(m.vertices) @ r.T + t
    m.export(work / "pred.ply")
    ReconstructionInfo(method={"id": "oracle-sim", "version": "1", "output_frame": "y-up"},
                       mesh_path=str(work / "pred.ply")).save(work / "reconstruction.json")

    # evaluated as the runner does (the mesh as loaded, the item id), the record as the runner writes it
    pred = load_mesh(work / "pred.ply")
    res = evaluate_cell(pred, gt, p, item_id=item, camera=cam)
    Record(key="k", status="ok", method={"id": "oracle-sim", "label": "oracle-sim", "version": "1"},
           item={"id": item}, protocol={"name": p.name, "version": p.version}, metrics=res.metrics,
           alignment=res.alignment, skipped=res.skipped, timings=res.timings, notes=res.notes,
           distances=res.distances, placement=res.placement.matrices()).save(run)
    (row,) = load_run(run).records
    rec = _record(row)  # the report's reading of the record file

    # the stored placement: the evaluation's, bit for bit, and made of the protocol's normalisations
    stored = {k: np.asarray(rec.placement[k]) for k in PLACEMENT_KEYS}
    assert all(np.array_equal(stored[k], v) for k, v in res.placement.matrices().items())
    assert np.array_equal(stored["aligned"], np.asarray(rec.alignment["matrix"]))
    nz = p.normalize
    axes = cam.w2c_opencv()[:3, :3] if nz.frame == "reference_camera" else None
    n_gt = normalization(gt.vertices, nz.center, nz.scale, nz.size, faces=gt.faces, axes=axes).similarity.matrix
    if rot is not None:
        n_gt = np.block([[_rot_about(rot.axis, rot.angle(item)), np.zeros((3, 1))], [np.zeros((1, 3)), 1.0]]) @ n_gt
    n_pred = np.eye(4) if nz.apply == "gt_only" else n_gt if nz.apply == "gt" else \
        normalization(pred.vertices, nz.center, nz.scale, nz.size, faces=pred.faces, axes=axes).similarity.matrix
    assert np.allclose(stored["gt_normalization"], n_gt, rtol=0, atol=1e-12)
    assert np.allclose(stored["pred_normalization"], n_pred, rtol=0, atol=1e-12)
    composed = np.linalg.inv(stored["gt_normalization"]) @ stored["aligned"] @ stored["pred_normalization"]
    assert np.allclose(stored["pred_to_gt"], composed, rtol=0, atol=1e-12)

    # the report's placement (pages, viewer, thumbnails): the stored pred_to_gt on the mesh as loaded
    placed, why = RunMeshes(run).prediction("oracle-sim", item, rec)
    assert why == "" and placed.note == f"aligned as scored under {name}"
    assert np.array_equal(placed.transform, stored["pred_to_gt"])
    v = apply(placed.transform, load_mesh(placed.path, placed.frame).vertices)
    hom = np.c_[pred.vertices, np.ones(len(pred.vertices))] @ res.placement.pred_to_gt.T
    assert np.abs(v - hom[:, :3]).max() <= SAME_TOL * size
    trace = _mesh_trace(placed, "oracle-sim", "#000000", 1.0)
    xyz = np.c_[trace["x"], trace["z"], -np.asarray(trace["y"])]  # plotly (x, -z, y) back to canonical
    assert len(trace["i"]) == len(pred.faces) and np.abs(xyz - v).max() <= 5.0001e-5  # rounded to 4 decimals

    from svrbench.bench.render.raster import RasterScene
    from svrbench.reports.thumbs import _scene

    parts = RasterScene.from_file(placed.path, frame=placed.frame).parts
    moved = _scene(placed.path, placed.frame, placed.transform).parts
    for a, b in zip(parts, moved, strict=True):
        assert np.abs(b.vertices - apply(stored["pred_to_gt"], a.vertices)).max() <= SAME_TOL * size

    # ... and it puts the oracle on the GT: each placed vertex where the GT point it came from lies
    truth = ((pred.vertices - t) @ r) / s
    err = float(np.linalg.norm(v - truth, axis=1).max()) / size
    print(f"{name}: placed oracle off the GT by {err:.2e} of its size")
    assert err <= GRID_TOL.get(p.alignment.mode, ORACLE_TOL), f"{name}: {err:.2e} of the GT size"
