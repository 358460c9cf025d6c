"""Feed-forward image-to-3D methods run by onnxruntime (no torch): the generic ``onnx`` adapter and
the shipped ``occnet-procedural-ours``, ``pifu-procedural-ours`` and ``depthhull-procedural-ours`` models.

Pipeline for one view (spec fields in ``onnx_spec``):

1. Crop: mask -> bbox -> square of side ``bbox / fg_ratio`` -> ``size``² (``preprocess``), then
   ``(x - mean) / std`` per channel, RGB (+ mask for ``channels = "rgba"``).
2. Run the model; the grid output (x, y, z) is upsampled ``upsample`` times (trilinear) and meshed
   by marching cubes at ``threshold`` (``methods._output.occupancy_mesh``, padded so the surface is closed).
   ``points`` outputs are splatted into a 64³ grid over their bbox, closed, filled, then meshed.
   ``query_logits`` (implicit) models get the view vector of the input camera (``pifu_data.view_vector``)
   and the ``grid``³ voxel centres as query points, in chunks; the logits grid is meshed as above.
   ``depth_interval`` models return near / far depth maps of the crop; ``depth_carve`` cuts the view's
   silhouette cone to them on a ``grid``³ lattice, smoothed by :data:`DEPTH_SMOOTH` voxels and meshed.
3. Placement in the canonical frame (+Y up). The model's frame is normalised: the object's bbox
   centred at the origin, its longest side 1. ``frame = "view-aligned"``: world up kept, the input
   camera at azimuth 0 (+Z), so the mesh is rotated by the view camera's azimuth about +Y;
   ``"object"``: already canonically oriented. The origin goes to the camera target (the benchmark's
   cameras look at the object's bbox centre). Scale (world units per model unit = the object's
   longest side): with ``radius_over_side`` in the spec (the shipped model: the training set's median
   of fitted camera radius / longest side, 1.45, 5-95% range 1.24-1.70), ``camera.radius /
   radius_over_side`` -- the benchmark frames every view by that same rule (``fit_camera``, fill
   0.85), and it does not depend on the predicted shape being complete. Without it, the fill rule:
   the mask's extent gives the fill, the prediction framed by ``fit_camera`` at that fill needs radius
   ``r1`` at unit size, so the scale is ``camera.radius / r1`` (exact for a correct, complete shape).
   Without a camera the mesh stays in the model's frame at unit size, and ``Reconstruction.camera``
   is the predicted-elevation camera at azimuth 0 framed by the fill rule.
4. ``Reconstruction.meta``: the predicted elevation (deg), the ONNX file's sha256, and the training
   record's id and sha256 (when the spec names a record).

A missing model file raises :class:`WeightsUnavailable` (the shipped model: with the command that
rebuilds it); a file onnxruntime cannot load, or with the wrong inputs, raises :class:`InputError`
naming it.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from svrbench.bench.core.errors import InputError, WeightsUnavailable
from svrbench.bench.core.threads import budget

from .onnx_spec import OnnxSpec, load_spec, parse_spec
from .preprocess import crop_to_input, to_tensor
from svrbench.bench.core.camera import REFERENCE_FILL, fit_camera
from svrbench.bench.core.errors import MethodFailed
from svrbench.bench.core.frames import view_aligned_turn
from svrbench.bench.core import inputs
from svrbench.bench.core.inputs import read_input  # inputs.MAX_MODEL_BYTES read at call time (tests patch it)
from svrbench.bench.core.timing import Stopwatch
from svrbench.methods._output import occupancy_mesh, write_mesh_glb
from svrbench.methods.base import MethodInfo, Reconstruction

SHIPPED_ID = "occnet-procedural-ours"
SHIPPED_SPEC = Path(__file__).resolve().parent / "weights" / f"{SHIPPED_ID}.toml"
PIFU_ID = "pifu-procedural-ours"
DEPTH_ID = "depthhull-procedural-ours"
DEPTH_SMOOTH = 0.7  # voxels: the Gaussian on a depth_interval carve before marching cubes (as hull1v's)


#: largest grid side after upsampling (cells): 512^3 float32 is 0.5 GB
MAX_GRID_SIDE = 512


def _sha256(path: Path) -> str:
    return hashlib.sha256(read_input(path, inputs.MAX_MODEL_BYTES, "model file")).hexdigest()


def _session(spec: OnnxSpec):
    import onnxruntime as ort

    path = spec.model
    if not path.exists() and not path.is_symlink():
        raise WeightsUnavailable(path, f"ONNX model file {path} not found (named by {spec.where})")

    model = read_input(path, inputs.MAX_MODEL_BYTES, "ONNX model")  # a FIFO or device is refused, not read
    if spec.sha256 is not None and hashlib.sha256(model).hexdigest() != spec.sha256.lower():
        raise InputError(path, f"sha256 differs from the one in {spec.where}; the file changed")
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = budget() or 0  # 0: onnxruntime's default (every core)
    opts.inter_op_num_threads = 1
    opts.log_severity_level = 4
    try:
        sess = ort.InferenceSession(model, sess_options=opts, providers=["CPUExecutionProvider"])
    except Exception as e:  # onnxruntime raises its own exception types for a bad file
        msg = str(e).splitlines()[0][:200] if str(e) else type(e).__name__
        raise InputError(path, f"onnxruntime cannot load this ONNX model ({type(e).__name__}: {msg})") from None
    ins = {i.name: i for i in sess.get_inputs()}
    outs = [o.name for o in sess.get_outputs()]
    in_name = spec.input_name or next(iter(ins))
    if in_name not in ins:
        raise InputError(path, f"has no input {in_name!r} (inputs: {', '.join(ins)})")
    shape = ins[in_name].shape
    want = [len(spec.channels), spec.size, spec.size]
    if len(shape) != 4 or any(isinstance(s, int) and s != w for s, w in zip(shape[1:], want)):
        raise InputError(path, f"input {in_name!r} has shape {shape}, the spec needs (batch, {want[0]}, {want[1]}, {want[2]})")
    for name in (spec.view_input, spec.points_input):
        if spec.kind == "query_logits" and name not in ins:
            raise InputError(path, f"has no input {name!r} (inputs: {', '.join(ins)})")
    out_name = spec.output_name or outs[0]
    for name in (out_name, spec.elevation_output):
        if name is not None and name not in outs:
            raise InputError(path, f"has no output {name!r} (outputs: {', '.join(outs)})")
    return sess, in_name, out_name


def _upsample(grid: np.ndarray, factor: int, bounds: float) -> tuple[np.ndarray, float, float]:
    """Trilinear resampling at ``factor`` x the resolution; returns (grid, origin, step)."""
    from scipy.ndimage import map_coordinates

    n = grid.shape[0]
    if factor <= 1:
        step = 2 * bounds / n
        return grid, -bounds + step / 2, step
    m = n * factor
    t = (np.arange(m) + 0.5) / factor - 0.5  # new centres in old index coordinates
    coords = np.stack(np.meshgrid(t, t, t, indexing="ij"), 0)
    out = map_coordinates(grid.astype(np.float32), coords, order=1, mode="nearest")
    step = 2 * bounds / m
    return out, -bounds + step / 2, step


def _points_grid(pts: np.ndarray, n: int = 64) -> tuple[np.ndarray, np.ndarray, float]:
    """Occupancy (n,n,n) of a point cloud: splat, dilate by one voxel, fill the inside."""
    from scipy.ndimage import binary_dilation, binary_fill_holes

    lo, hi = pts.min(0), pts.max(0)
    step = float((hi - lo).max()) / (n - 3)
    origin = 0.5 * (lo + hi) - step * (n - 1) / 2
    idx = np.clip(np.round((pts - origin) / step).astype(int), 0, n - 1)
    occ = np.zeros((n, n, n), bool)
    occ[idx[:, 0], idx[:, 1], idx[:, 2]] = True
    occ = binary_fill_holes(binary_dilation(occ, iterations=1))
    return occ.astype(np.float32), origin, step


def mask_fill(mask: np.ndarray) -> float:
    """The largest |offset| of the mask's pixel edges from the image centre, as a fraction of the
    half-width / half-height (what ``fit_camera`` calls ``fill``)."""
    vv, uu = np.nonzero(mask)
    h, w = mask.shape
    fu = max(abs(uu.min() - w / 2), abs(uu.max() + 1 - w / 2)) / (w / 2)
    fv = max(abs(vv.min() - h / 2), abs(vv.max() + 1 - h / 2)) / (h / 2)
    return float(min(max(fu, fv), 0.999))


class OnnxMethod:
    """A method declared by an ONNX spec (``spec``: a TOML path or a dict with ``base_dir``).
    ``fill``: force the fill rule at this fill (ignores the spec's ``radius_over_side``)."""

    def __init__(self, spec: str | Path | dict | None = None, base_dir: str | None = None, fill: float | None = None):
        if spec is None:
            raise InputError("method 'onnx'", "option 'spec' (a TOML file or table) is required")
        if isinstance(spec, (str, Path)):
            self.spec = load_spec(spec)
        else:
            self.spec = parse_spec(spec, base_dir or ".", where="method 'onnx' spec")
        self.fill = fill
        self._sess, self._in, self._out = _session(self.spec)
        self.model_sha256 = _sha256(self.spec.model)
        self.record, self.record_sha256 = None, None
        if self.spec.record is not None:
            from svrbench.bench.core.inputs import MAX_JSON_BYTES, read_input

            raw = read_input(self.spec.record, MAX_JSON_BYTES, f"training record named by {self.spec.where}")
            self.record_sha256 = hashlib.sha256(raw).hexdigest()
            try:
                self.record = json.loads(raw)
            except (ValueError, RecursionError) as e:
                raise InputError(self.spec.record, f"not valid JSON ({e})") from None

    def info(self):
        desc = self.spec.description or f"ONNX model {self.spec.model.name} ({self.spec.kind}, {self.spec.frame} frame)"
        return MethodInfo(id=self.spec.id, version=f"1+{self.model_sha256[:12]}", needs=("mask", "camera"),
                          output_frame="y-up", resources={"gpu": 0, "ram_gb": 0.5},
                          description=f"{desc}; model frame {self.spec.frame}, output canonical y-up (rotated by the "
                                      "view camera's azimuth, scaled by its radius)")

    # --- pipeline --------------------------------------------------------------------------------
    def predict(self, rgb: np.ndarray, mask: np.ndarray, camera=None) -> tuple[np.ndarray, float | None]:
        """The raw model output (grid (n,n,n) or points (N,3)) and the predicted elevation (or None).
        ``camera``: the view's (query_logits models project their queries with it; without one, a
        camera at elevation 20 deg, fov 49.1 deg)."""
        s = self.spec
        if s.kind == "depth_interval":
            from .depth_carve import carve

            depth, cmask = self.depth_maps(rgb, mask)
            return carve(depth, cmask, self._view(mask, camera), mask, s.fg_ratio, s.grid, s.bounds), None
        crgb, cmask = crop_to_input(rgb, mask, s.size, s.fg_ratio, s.background)
        x = to_tensor(crgb, cmask, s.channels, s.mean, s.std)
        if s.kind == "query_logits":
            return self._query_grid(x, mask, camera), None
        names = [self._out] + ([s.elevation_output] if s.elevation_output else [])
        res = self._sess.run(names, {self._in: x})
        out = np.asarray(res[0], np.float32)
        el = float(np.asarray(res[1]).reshape(-1)[0]) if s.elevation_output else None
        if s.kind == "points":
            out = out.reshape(-1, 3)
            if len(out) < 4 or not np.isfinite(out).all():
                raise InputError(s.model, f"points output has shape {res[0].shape} or non-finite values")
        else:
            out = out.reshape(out.shape[-3:]) if out.ndim >= 3 else out
            if out.ndim != 3 or len(set(out.shape)) != 1:
                raise InputError(s.model, f"grid output {self._out!r} has shape {res[0].shape}; need (1,1,n,n,n)")
        return out, el

    def _view(self, mask: np.ndarray, camera) -> np.ndarray:
        """(4,) ``pifu_data.view_vector`` of the view's camera (without one, elevation 20 deg, fov 49.1 deg)."""
        from svrbench.bench.core.camera import Camera

        from .pifu_data import view_vector

        if camera is None:
            h, w = mask.shape
            camera = Camera(20.0, 0.0, 1.0, 49.1, w, h)
        return view_vector(camera, mask, self.spec.fg_ratio)

    def depth_maps(self, rgb: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A two-depth model's (2,S,S) float32 near / far depths of its input crop (``pifu_data``'s model
        frame and units) and that crop's mask (S,S) bool; ``predict`` carves them."""
        s = self.spec
        crgb, cmask = crop_to_input(rgb, mask, s.size, s.fg_ratio, s.background)
        x = to_tensor(crgb, cmask, s.channels, s.mean, s.std)
        out = np.asarray(self._sess.run([self._out], {self._in: x})[0], np.float32)
        if out.shape != (1, 2, s.size, s.size) or not np.isfinite(out).all():
            raise InputError(s.model, f"depth output has shape {out.shape} (need (1, 2, {s.size}, {s.size})) "
                                      "or non-finite values")
        return out[0], cmask

    def _query_grid(self, x: np.ndarray, mask: np.ndarray, camera, chunk: int = 65536) -> np.ndarray:
        """(n,n,n) logits of an implicit model at the ``grid``³ voxel centres over [-bounds, bounds]³."""
        from .data import grid_points

        s = self.spec
        view = self._view(mask, camera)[None]
        pts = grid_points(s.grid, s.bounds).astype(np.float32)
        out = np.empty(len(pts), np.float32)
        for a in range(0, len(pts), chunk):
            feed = {self._in: x, s.view_input: view, s.points_input: pts[None, a:a + chunk]}
            out[a:a + chunk] = np.asarray(self._sess.run([self._out], feed)[0], np.float32).reshape(-1)
        if not np.isfinite(out).all():
            raise InputError(s.model, "query output has non-finite values")
        return out.reshape(s.grid, s.grid, s.grid)

    def mesh_model_frame(self, out: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vertices (model frame, as the model places them) and faces of the raw output."""
        s = self.spec
        if s.kind == "depth_interval":
            step = 2 * s.bounds / s.grid
            return occupancy_mesh(out, -s.bounds + step / 2, step, DEPTH_SMOOTH, s.id)
        if s.kind == "points":
            occ, origin, step = _points_grid(out)
        else:
            field = out if s.kind != "sdf" else -out
            level = s.threshold if s.kind != "sdf" else -s.threshold
            if max(field.shape) * s.upsample > MAX_GRID_SIDE:
                raise InputError(s.where, f"output grid {field.shape} x upsample {s.upsample} is over "
                                          f"{MAX_GRID_SIDE} cells a side")
            field, origin, step = _upsample(field, s.upsample, s.bounds)
            scale = 8.0 / max(float(np.abs(field - level).max()), 1e-6)
            occ = 1.0 / (1.0 + np.exp(-np.clip((field - level) * scale, -50, 50)))  # 0.5 exactly at the level
        return occupancy_mesh(occ, origin, step, 0.0, s.id)

    def place(self, v: np.ndarray, mask: np.ndarray, camera) -> np.ndarray:
        """Model-frame vertices -> canonical world (module docstring, step 3)."""
        R = view_aligned_turn(camera.azimuth) if self.spec.frame == "view-aligned" else np.eye(3)
        vr = v @ R.T
        if self.spec.radius_over_side is not None and self.fill is None:
            return np.asarray(camera.target) + vr * (float(camera.radius) / self.spec.radius_over_side)
        fill = self.fill or mask_fill(mask)
        r1 = fit_camera(vr, camera.elevation, camera.azimuth, camera.fov_deg, camera.width, camera.height, fill).radius
        centre = 0.5 * (vr.min(0) + vr.max(0))
        return np.asarray(camera.target) + (vr - centre) * (float(camera.radius) / r1)

    def reconstruct(self, view, workdir: Path, context=None):
        sw = Stopwatch()
        mask = np.asarray(view.mask, bool)
        if mask.sum() < 3:
            raise MethodFailed(f"{self.spec.id}: the reference mask is empty (fewer than 3 object pixels)")
        out, el = self.predict(np.asarray(view.rgb, np.float32), mask, view.camera)
        sw.lap("network")
        v, f = self.mesh_model_frame(out)
        sw.lap("mesh")
        cam = view.camera
        if cam is not None:
            v = self.place(v, mask, cam)
            frame_note = "canonical (rotated by the view camera's azimuth, scaled by its radius)"
        else:
            from svrbench.bench.core.camera import Camera

            h, w = mask.shape
            cam = fit_camera(v, el if el is not None else 20.0, 0.0, 49.1, w, h, mask_fill(mask) or REFERENCE_FILL)
            cam = Camera(cam.elevation, 0.0, cam.radius, cam.fov_deg, w, h, cam.target)
            frame_note = "model frame (no camera: azimuth 0, unit size)"
        path = write_mesh_glb(Path(workdir) / "mesh.glb", v, f)
        sw.lap("write")
        meta = {"model": self.spec.model.name, "model_sha256": self.model_sha256, "output_kind": self.spec.kind,
                "model_frame": self.spec.frame, "placed_in": frame_note, "faces": int(len(f)),
                "elevation_pred_deg": el}
        if view.camera is not None and el is not None:
            meta["elevation_err_deg"] = float(el - view.camera.elevation)
        if self.record is not None:
            meta.update(training_record=self.spec.record.name, training_record_sha256=self.record_sha256,
                        training_data_hash=self.record.get("data_hash"), code_version=self.record.get("code_version"))
        return Reconstruction(mesh_path=str(path), frame="y-up", timings=sw.timings(), camera=cam, meta=meta)


def _shipped(mid: str, make_target: str, spec: str | None, fill: float | None) -> OnnxMethod:
    path = Path(spec) if spec is not None else SHIPPED_SPEC.with_name(f"{mid}.toml")
    if not path.exists():
        raise WeightsUnavailable(path, f"{mid}: spec {path} not found; rebuild it with `make {make_target}`")
    return OnnxMethod(path, fill=fill)


def ProceduralOccNet(spec: str | None = None, fill: float | None = None) -> OnnxMethod:
    """The shipped model ``occnet-procedural-ours`` (``methods/learned/weights``), or a retrained one
    (``spec``: its TOML). Raises WeightsUnavailable when the weights are not there."""
    return _shipped(SHIPPED_ID, "train-base", spec, fill)


def PixelAlignedProcedural(spec: str | None = None, fill: float | None = None) -> OnnxMethod:
    """The shipped pixel-aligned implicit model ``pifu-procedural-ours`` (``pifu_model``), or a
    retrained one (``spec``). Raises WeightsUnavailable when the weights are not there."""
    return _shipped(PIFU_ID, "train-pifu", spec, fill)


def TwoDepthProcedural(spec: str | None = None, fill: float | None = None) -> OnnxMethod:
    """The shipped two-depth silhouette model ``depthhull-procedural-ours`` (``depth_model``), or a
    retrained one (``spec``). Raises WeightsUnavailable when the weights are not there."""
    return _shipped(DEPTH_ID, "train-depth", spec, fill)
