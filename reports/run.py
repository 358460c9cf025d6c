"""Reading a run directory for tables: every ``record.json`` through the harness's one record schema
(:class:`svrbench.bench.harness.records.Record`), flattened into :class:`Row` values. A run folder is a
path or an fsspec URL (read through :mod:`svrbench.bench.harness.store`; a URL run's row and corrupt
paths are then URL strings).

Unreadable or malformed record files never stop a report: each becomes a :class:`Corrupt` entry
(path + reason) and is counted. Metric dicts keyed by threshold (``{"fscore": {"0.05": 80.0}}``)
are flattened to ``"fscore@0.05"``; the string ``"inf"`` becomes ``float("inf")``; NaN becomes null.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Mapping

from svrbench.bench.core.errors import InputError
from svrbench.bench.harness.records import Record, RunInfo, finite_timings


@dataclass(frozen=True)
class TracePoint:
    """One intermediate mesh of an iterative method: elapsed time (s) and its flattened metrics."""

    elapsed_s: float
    label: str
    metrics: Mapping[str, float | None]


@dataclass(frozen=True)
class Row:
    """One (method, item, protocol) result for tables. ``metrics`` is flat (``"fscore@0.05"``); None = null."""

    path: Path | str  # a URL string for a URL run
    method: str
    item: str
    protocol: str
    status: str
    metrics: Mapping[str, float | None] = field(default_factory=dict)
    skipped: Mapping[str, str] = field(default_factory=dict)
    timings: Mapping[str, float] = field(default_factory=dict)
    error: str | None = None
    category: str | None = None
    dataset: str | None = None
    approximate: bool = False
    paper: str | None = None
    protocol_version: int | None = None
    trace: tuple[TracePoint, ...] = ()
    aligned: bool = False  # the record carries an alignment (the protocol aligned this cell)
    converged: bool | None = None  # alignment.converged; None: the record does not say
    on_bound: bool | None = None  # alignment.on_bound (the fitted scale on a search bound); None: not said
    frame_plausible: bool | None = None  # notes.frame_check.plausible (the native placement); None: not said

    @property
    def run_time_s(self) -> float | None:
        """``timings.reconstruct_s``, else ``timings.total_s``, else None (seconds)."""
        for key in ("reconstruct_s", "total_s"):
            v = self.timings.get(key)
            if v is not None:
                return v
        return None

    def null_reason(self, metric: str) -> str:
        """Why ``metric`` (flat key) is null: the record's ``skipped`` entry, else a stated default."""
        base = metric.split("@", 1)[0]
        return self.skipped.get(metric) or self.skipped.get(base) or "no reason given"


@dataclass(frozen=True)
class Corrupt:
    """A record file that could not be used, and why."""

    path: Path | str
    reason: str


@dataclass(frozen=True)
class Run:
    """A run directory read back: usable records, corrupt files, ``run.json`` and warnings."""

    run_dir: Path | str  # a URL string for a URL run
    records: tuple[Row, ...]
    corrupt: tuple[Corrupt, ...] = ()
    info: RunInfo | None = None
    warnings: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        """The run folder's last name (of a path or a URL)."""
        return self.run_dir.name if isinstance(self.run_dir, Path) else self.run_dir.rstrip("/").rsplit("/", 1)[-1]

    def relative(self, path: Path | str) -> str:
        """``path`` relative to the run folder when under it, else as it is."""
        if isinstance(path, Path) and isinstance(self.run_dir, Path):
            return str(path.relative_to(self.run_dir)) if path.is_relative_to(self.run_dir) else str(path)
        base = str(self.run_dir).rstrip("/") + "/"
        return str(path)[len(base):] if str(path).startswith(base) else str(path)

    @property
    def protocols(self) -> tuple[str, ...]:
        return tuple(sorted({r.protocol for r in self.records}))

    @property
    def methods(self) -> tuple[str, ...]:
        return tuple(sorted({r.method for r in self.records}))


def _number(value: object) -> float | None:
    """A metric value as float; None for null/NaN. Raises ValueError for anything else."""
    if value is None:
        return None
    if isinstance(value, bool):
        raise ValueError(f"boolean metric value {value!r}")
    if isinstance(value, (int, float)):
        v = float(value)
    elif isinstance(value, str) and value.strip().lower() in ("inf", "+inf", "infinity", "-inf", "nan"):
        v = float(value.strip().lower())
    else:
        raise ValueError(f"metric value {value!r} is not a number")
    return None if math.isnan(v) else v


def _threshold_key(thr: str) -> str:
    try:
        return str(float(thr))
    except ValueError:
        return str(thr)


def flatten_metrics(metrics: Mapping[str, object]) -> dict[str, float | None]:
    """``{"fscore": {"0.05": 80}}`` -> ``{"fscore@0.05": 80.0}``; a null dict metric stays ``"fscore": None``."""
    flat: dict[str, float | None] = {}
    for key, value in metrics.items():
        if isinstance(value, Mapping):
            for thr, v in value.items():
                flat[f"{key}@{_threshold_key(thr)}"] = _number(v)
        else:
            flat[str(key)] = _number(value)
    return flat


def _trace(raw: object) -> tuple[TracePoint, ...]:
    if not isinstance(raw, list):
        return ()
    out = []
    for step in raw:
        if not isinstance(step, Mapping) or not isinstance(step.get("metrics"), Mapping):
            continue
        try:
            out.append(TracePoint(float(step["elapsed_s"]), str(step.get("label", "")),
                                  flatten_metrics(step["metrics"])))
        except (KeyError, TypeError, ValueError):
            continue
    return tuple(out)


def _flag(alignment: Mapping | None, key: str) -> bool | None:
    v = alignment.get(key) if alignment else None
    return v if isinstance(v, bool) else None


def parse_record(data: object, path: Path) -> Row:
    """A :class:`Row` from decoded JSON (validated by ``Record.from_json``). Raises ValueError naming what is wrong."""
    rec = Record.from_json(data)
    alignment = rec.alignment if isinstance(rec.alignment, Mapping) and rec.alignment else None
    return Row(
        path=path, method=rec.label, item=rec.item["id"], protocol=rec.protocol["name"], status=rec.status,
        metrics=flatten_metrics(rec.metrics),
        skipped={str(k): str(v) for k, v in rec.skipped.items()},
        timings=finite_timings(rec.timings),
        error=None if rec.error is None else str(rec.error),
        category=rec.item.get("category") if isinstance(rec.item.get("category"), str) else None,
        dataset=rec.item.get("dataset") if isinstance(rec.item.get("dataset"), str) else None,
        approximate=bool(rec.protocol.get("approximate", False)),
        paper=rec.protocol.get("paper") if isinstance(rec.protocol.get("paper"), str) else None,
        protocol_version=rec.protocol.get("version") if isinstance(rec.protocol.get("version"), int) else None,
        trace=_trace(list(rec.trace)),
        aligned=alignment is not None, converged=_flag(alignment, "converged"), on_bound=_flag(alignment, "on_bound"),
        frame_plausible=_flag(rec.notes.get("frame_check") if isinstance(rec.notes, Mapping) else None, "plausible"),
    )


def iter_records(run_dir) -> Iterator[Row | Corrupt]:
    """Every ``record.json`` under ``RUN_DIR/records`` in sorted path order, parsed or :class:`Corrupt`
    (``run_dir``: a path, a URL or a store)."""
    from svrbench.bench.harness.store import open_store

    store = open_store(run_dir, "RUN_DIR")
    for path in store.find("records", "record.json"):
        if not store.is_file(path):  # a FIFO there would block the read, a folder cannot be one
            yield Corrupt(path, "not a regular file")
            continue
        try:
            text = store.read_text(path)
            yield parse_record(json.loads(text), path)
        except OSError as e:
            yield Corrupt(path, f"unreadable: {e.strerror or e}")
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            yield Corrupt(path, f"not valid JSON: {e}")
        except (ValueError, TypeError, AttributeError) as e:
            yield Corrupt(path, f"not a schema-{Record.SCHEMA} record: {e}")


def load_run(run_dir: str | Path) -> Run:
    """Read a run directory (a path, or an fsspec URL). Raises InputError naming the directory when it
    holds no usable record."""
    from svrbench.bench.harness.store import open_store, parse_out

    run_dir = parse_out(run_dir, "RUN_DIR") if isinstance(run_dir, str) else Path(run_dir)
    store = open_store(run_dir, "RUN_DIR")
    if not store.exists():
        raise InputError(run_dir, "no such run directory")
    records, corrupt, warnings, seen = [], [], [], {}
    for r in iter_records(store):
        if isinstance(r, Corrupt):
            corrupt.append(r)
        elif (key := (r.method, r.item, r.protocol)) in seen:  # two files claim one cell: neither is averaged twice
            corrupt.append(Corrupt(r.path, f"duplicate of {seen[key]} (method, item, protocol) = {key}"))
        else:
            seen[key] = r.path
            records.append(r)
    if not records:
        extra = f" ({len(corrupt)} record file(s) unreadable)" if corrupt else ""
        raise InputError(run_dir, f"no readable records under records/*/*/*/record.json{extra}")
    info: RunInfo | None = None
    run_json = store.file("run.json")
    if run_json.exists() if isinstance(run_json, Path) else store.is_file(run_json):
        try:
            info = RunInfo.from_json(json.loads(store.read_text(run_json)))
        except (OSError, ValueError, TypeError) as e:
            warnings.append(f"run.json unreadable ({e}); ignored")
    return Run(run_dir, tuple(records), tuple(corrupt), info, tuple(warnings))
