"""What the app does, without HTTP: list a dataset's items, accept uploads (size-limited, type-checked),
segment, reconstruct in a background job with stage progress, score against the GT under a protocol,
and read run directories. The server (:mod:`svrbench.bench.cli.app.server`) only maps requests onto this.

A job: input (a dataset item or an upload) -> segmenter -> View (white outside the mask; the item's own
camera, else elevation 20, azimuth 0, radius 2, fov 49.1 as ``svrbench reconstruct --image``) -> method ->
mesh, and with a GT ``evaluate_cell`` under the chosen protocol (geometry; image metrics null with the
reason). Meshes come back decimated for the viewer, the prediction placed in the GT frame by the
protocol's alignment. One job runs at a time.
"""

from __future__ import annotations

import threading
import time
import traceback
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from svrbench.bench.core.errors import InputError, SvrbenchError

MAX_UPLOAD_BYTES = 8 << 20
MAX_UPLOAD_SIDE = 4096
UPLOAD_TYPES = {"image/png": (b"\x89PNG\r\n\x1a\n", ".png"), "image/jpeg": (b"\xff\xd8\xff", ".jpg")}
STAGES = ("segment", "reconstruct", "load mesh", "metrics", "done")
VIEWER_FACES = 6000


@dataclass
class Job:
    id: str
    state: str = "queued"  # queued | running | done | failed
    stage: str = ""
    progress: float = 0.0
    started: float = field(default_factory=time.time)
    ended: float | None = None
    error: str | None = None
    result: dict | None = None

    def to_json(self) -> dict:
        return {"id": self.id, "state": self.state, "stage": self.stage, "progress": self.progress,
                "elapsed_s": (self.ended or time.time()) - self.started, "error": self.error, "result": self.result}


def _trace(name: str, vertices, faces, colour: str, opacity: float) -> dict:
    from svrbench.reports.meshes import decimate

    v, f = decimate(np.asarray(vertices, float), np.asarray(faces), VIEWER_FACES)
    v = np.round(v, 4)
    return {"type": "mesh3d", "name": name, "x": v[:, 0].tolist(), "y": (-v[:, 2]).tolist(), "z": v[:, 1].tolist(),
            "i": f[:, 0].tolist(), "j": f[:, 1].tolist(), "k": f[:, 2].tolist(), "color": colour,
            "opacity": opacity, "flatshading": True, "showlegend": True, "hoverinfo": "name"}


class Engine:
    def __init__(self, work: Path, dataset: str | None = "synthetic", dataset_path: str | None = None,
                 runs: Path | None = None, max_upload: int = MAX_UPLOAD_BYTES):
        self.work = Path(work)
        (self.work / "uploads").mkdir(parents=True, exist_ok=True)
        (self.work / "jobs").mkdir(parents=True, exist_ok=True)
        self.dataset_name, self.dataset_path = dataset, dataset_path
        self.runs = Path(runs).resolve() if runs else None
        self.max_upload = int(max_upload)
        self._dataset = None
        self._items: dict | None = None
        self.jobs: dict[str, Job] = {}
        self._lock = threading.Lock()
        self._busy = False

    # ---- dataset --------------------------------------------------------------------------------
    def items(self) -> dict:
        if self._items is None:
            self._items = {}
            if self.dataset_name:
                from svrbench.datasets.registry import load_dataset

                opts = {"root": self.dataset_path} if self.dataset_path else {}
                self._dataset = load_dataset(self.dataset_name, **opts)
                self._items = {it.id: it for it in self._dataset.items()}
        return self._items

    def item_view(self, item_id: str):
        it = self.items().get(item_id)
        if it is None:
            raise InputError("item", f"no item {item_id!r} in dataset {self.dataset_name}")
        return it, self._dataset.reference_view(it)

    # ---- uploads --------------------------------------------------------------------------------
    def save_upload(self, body: bytes, content_type: str) -> str:
        """Check and store an uploaded image; returns its id. InputError for size, type or content."""
        from svrbench.bench.core.imageio import read_image

        ctype = (content_type or "").split(";")[0].strip().lower()
        if ctype not in UPLOAD_TYPES:
            raise InputError("upload", f"type {ctype or '(none)'} not accepted; send image/png or image/jpeg")
        if len(body) > self.max_upload:
            raise InputError("upload", f"{len(body)} bytes, over the {self.max_upload}-byte limit")
        magic, suffix = UPLOAD_TYPES[ctype]
        if not body.startswith(magic):
            raise InputError("upload", f"content is not a {ctype} file (signature mismatch)")
        uid = uuid.uuid4().hex
        path = self.work / "uploads" / f"{uid}{suffix}"
        path.write_bytes(body)
        try:
            rgb, _ = read_image(path)  # header-checked pixel bound, then decoded
            if max(rgb.shape[:2]) > MAX_UPLOAD_SIDE:
                raise InputError("upload", f"image is {rgb.shape[1]}x{rgb.shape[0]}, over {MAX_UPLOAD_SIDE} px a side")
        except InputError:
            path.unlink(missing_ok=True)
            raise
        except Exception as e:  # a corrupt body PIL cannot decode
            path.unlink(missing_ok=True)
            raise InputError("upload", f"cannot be decoded as an image ({type(e).__name__})") from None
        return uid

    def _upload_path(self, uid: str) -> Path:
        if not (isinstance(uid, str) and len(uid) == 32 and all(c in "0123456789abcdef" for c in uid)):
            raise InputError("upload", "unknown upload id")
        for suffix in (".png", ".jpg"):
            p = self.work / "uploads" / f"{uid}{suffix}"
            if p.is_file():
                return p
        raise InputError("upload", "unknown upload id")

    # ---- input view -----------------------------------------------------------------------------
    def input_view(self, source: dict):
        """(View, item or None) for ``{"kind": "item", "id": ...}`` / ``{"kind": "upload", "id": ...}``
        and ``{"segmenter": name, "options": {...}}``."""
        from dataclasses import replace

        from svrbench.bench.cli.app.segment import make_segmenter
        from svrbench.bench.core.camera import Camera
        from svrbench.bench.core.imageio import read_image
        from svrbench.bench.core.view import View

        seg = make_segmenter(str(source.get("segmenter", "alpha")), **dict(source.get("options") or {}))
        if source.get("kind") == "item":
            item, view = self.item_view(str(source.get("id")))
            rgb, alpha = view.rgb, view.mask.astype(np.float32)
            cam = view.camera or item.camera
        elif source.get("kind") == "upload":
            item = None
            rgb, alpha = read_image(self._upload_path(str(source.get("id"))))
            cam = None
        else:
            raise InputError("source", "kind must be 'item' or 'upload'")
        mask = np.asarray(seg(rgb, alpha), bool)
        if mask.shape != rgb.shape[:2] or not mask.any():
            raise InputError("segmenter", "the mask is empty: nothing to reconstruct (try another segmenter)")
        h, w = mask.shape
        if cam is None:
            cam = Camera(20.0, 0.0, 2.0, fov_deg=49.1, width=w, height=h)
        out = np.where(mask[..., None], np.asarray(rgb, np.float32), np.float32(1.0)).astype(np.float32)
        view = View(rgb=out, mask=mask, camera=cam, source="app-upload" if item is None else "dataset")
        return (replace(view, source=view.source)), item

    # ---- jobs ------------------------------------------------------------------------------------
    def start(self, request: dict) -> Job:
        with self._lock:
            if self._busy:
                raise InputError("run", "a reconstruction is already running; wait for it to finish")
            self._busy = True
        job = Job(uuid.uuid4().hex[:12])
        self.jobs[job.id] = job
        threading.Thread(target=self._run, args=(job, dict(request)), daemon=True).start()
        return job

    def _stage(self, job: Job, name: str) -> None:
        job.stage, job.progress = name, STAGES.index(name) / (len(STAGES) - 1)

    def _run(self, job: Job, req: dict) -> None:
        from svrbench.bench.core.meshio import load_mesh
        from svrbench.methods.base import MethodContext
        from svrbench.methods.registry import get_method

        job.state = "running"
        try:
            self._stage(job, "segment")
            view, item = self.input_view(req)
            method = get_method(str(req.get("method", "")), **dict(req.get("method_options") or {}))
            info = method.info()
            if "gt_mesh" in info.needs and item is None:
                raise InputError(info.id, "this method needs a GT mesh: choose a dataset item")
            self._stage(job, "reconstruct")
            ctx = MethodContext(seed=0, gt_path=item.gt_path if item is not None and "gt_mesh" in info.needs else None,
                                gt_frame=item.gt_frame if item is not None else "y-up",
                                options={"item_id": item.id if item is not None else "upload"})
            t = time.perf_counter()
            rec = method.reconstruct(view, self.work / "jobs" / job.id, ctx)
            seconds = time.perf_counter() - t
            self._stage(job, "load mesh")
            pred = load_mesh(rec.mesh_path, rec.frame)
            result = {"method": info.id, "version": info.version, "seconds": seconds, "metrics": None,
                      "skipped": {}, "protocol": None, "faces": int(len(pred.faces))}
            transform = np.eye(4)
            traces = []
            if item is not None and req.get("protocol"):
                self._stage(job, "metrics")
                from svrbench.bench.eval.cell import evaluate_cell
                from svrbench.bench.eval.protocol import load_protocol
                from svrbench.reports.run import flatten_metrics

                gt = load_mesh(item.gt_path, item.gt_frame)
                proto = load_protocol(str(req["protocol"]))
                res = evaluate_cell(pred, gt, proto)
                transform = np.asarray(res.placement.pred_to_gt, float)  # the scored placement, not recomputed
                flat = flatten_metrics(res.metrics)
                result.update(protocol=proto.name, metrics={k: ("null" if v is None else v) for k, v in flat.items()},
                              skipped={k: str(v) for k, v in res.skipped.items() if k in res.metrics or k in flat})
                traces.append(_trace("ground truth", gt.vertices, gt.faces, "#999999", 0.35))
            from svrbench.reports.meshes import apply

            traces.append(_trace(info.id, apply(transform, pred.vertices), pred.faces, "#1f77b4", 0.9))
            from svrbench.reports.site import plot_safe

            result["traces"] = plot_safe(traces)
            job.result = result
            self._stage(job, "done")
            job.state = "done"
        except (SvrbenchError, OSError, ValueError) as e:
            job.state, job.error = "failed", str(e)
        except Exception as e:  # a method's own bug: reported to the page, logged here
            traceback.print_exc()
            job.state, job.error = "failed", f"{type(e).__name__}: {e}"
        finally:
            job.ended = time.time()
            with self._lock:
                self._busy = False

    # ---- run directories ----------------------------------------------------------------------
    def run_dirs(self) -> list[str]:
        if self.runs is None or not self.runs.is_dir():
            return []
        if (self.runs / "records").is_dir():
            return ["."]
        return sorted(p.name for p in self.runs.iterdir() if (p / "records").is_dir())

    def run_dir(self, name: str) -> Path:
        if name not in self.run_dirs():
            raise InputError("run", f"no run {name!r} under {self.runs}")
        return (self.runs / name).resolve()

    def run_rows(self, name: str) -> dict:
        from svrbench.reports.run import load_run
        from svrbench.reports.site import value_text

        run = load_run(self.run_dir(name))
        keys = sorted({k for r in run.records for k in r.metrics})
        rows = [{"method": r.method, "item": r.item, "protocol": r.protocol, "status": r.status,
                 "metrics": {k: value_text(r, k) for k in keys if k in r.metrics}, "error": r.error or ""}
                for r in run.records]
        report = self.run_dir(name) / "report" / "index.html"
        return {"name": name, "metrics": keys, "rows": rows, "corrupt": len(run.corrupt),
                "report": f"/runs/{name}/report/index.html" if report.is_file() else None}
