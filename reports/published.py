"""Published paper tables as data: one TOML per table in ``reports/published/``, validated at load.

A file names its paper and table; each ``[[columns]]`` entry says which metric (a flat record key such
as ``"fscore@0.05"``, or ``"time_s"`` for the run time), unit, dataset and svrbench protocol preset it
corresponds to; each ``[[rows]]`` entry holds the values printed in the paper, copied as printed
(a number, or a string such as ``"~15min"`` when the paper prints no number). Values the authors of a
file could not verify are left out and said so in ``omitted``. Every value carries its citation
(:meth:`PublishedTable.citation`). Errors name the file and the key (:class:`InputError`).
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from svrbench.bench.core.errors import InputError
from svrbench.bench.eval.catalogue import METRICS

#: The bundled tables (package data; found relative to this module, so an editable install works too).
PUBLISHED_DIR = Path(__file__).with_name("published")
TIME_METRIC = "time_s"

_TOP = {"id", "paper", "table", "caption", "source", "notes", "omitted", "columns", "rows", "version", "subset",
        "subset_ids_sha256"}
_COLUMN = {"id", "label", "metric", "unit", "dataset", "protocol", "higher_is_better", "ours_scale",
           "no_ours", "note"}
_ROW = {"name", "values", "note", "method", "source"}


@dataclass(frozen=True)
class PublishedColumn:
    """One column of a paper table. ``dataset`` "" = the paper states none (ours then uses every item);
    ``protocol`` "" with ``no_ours`` = no preset reproduces it; ``ours_scale`` converts ours to ``unit``."""

    id: str
    label: str
    metric: str
    unit: str
    dataset: str
    protocol: str
    higher_is_better: bool | None
    ours_scale: float = 1.0
    no_ours: str = ""
    note: str = ""


@dataclass(frozen=True)
class PublishedRow:
    """One row (a method as the paper names it) and its printed values by column id."""

    name: str
    values: Mapping[str, float | str]
    note: str = ""
    method: str = ""  # the method the row reports ("" = ``name``): rows of one method from several sources
    source: str = ""  # where this row's values are printed, when not the table's own ``source``

    @property
    def of(self) -> str:
        return self.method or self.name


@dataclass(frozen=True)
class Citation:
    """Where one published value comes from and what it corresponds to in svrbench."""

    paper: str
    table: str
    row: str
    column: str
    unit: str
    protocol: str
    dataset: str
    value: float | str
    version: str = ""
    subset: str = ""
    source: str = ""

    def text(self) -> str:
        proto = f"preset {self.protocol}" if self.protocol else "no svrbench preset"
        ver = f" ({self.version})" if self.version else ""
        sub = f"; objects {self.subset}" if self.subset else ""
        src = f"; printed in {self.source}" if self.source else ""
        return (f"{self.paper}{ver}, {self.table}, row {self.row!r}, column {self.column!r}: {self.value} "
                f"{self.unit}".rstrip() + f" ({proto}; dataset {self.dataset or 'unstated'}{sub}{src})")


@dataclass(frozen=True)
class PublishedTable:
    id: str
    paper: str
    table: str
    caption: str
    source: str
    columns: tuple[PublishedColumn, ...]
    rows: tuple[PublishedRow, ...]
    notes: str = ""
    omitted: tuple[str, ...] = ()
    path: Path | None = None
    version: str = ""  # the paper's version the values are read from (e.g. "arXiv v2", "CVPR camera-ready")
    subset: str = ""  # the object subset by name, with the sha256 of its id list where known
    subset_ids_sha256: str = ""

    def column(self, cid: str) -> PublishedColumn:
        return next(c for c in self.columns if c.id == cid)

    def citation(self, row: str, cid: str) -> Citation:
        """The citation of the value in ``row`` (paper's row name) and column ``cid``; KeyError if absent."""
        r = next(x for x in self.rows if x.name == row)
        c = self.column(cid)
        sub = self.subset + (f" (ids sha256 {self.subset_ids_sha256[:12]})" if self.subset_ids_sha256 else "")
        return Citation(self.paper, self.table, r.name, c.label, c.unit, c.protocol, c.dataset, r.values[cid],
                        self.version, sub, r.source or self.source)

    def conflicts(self) -> list[tuple[str, str, list[tuple[float | str, str]]]]:
        """(method, column id, [(value, source), ...]) wherever rows of one method disagree in a column:
        every value kept, each with where it is printed."""
        out = []
        for c in self.columns:
            by: dict[str, list] = {}
            for r in self.rows:
                if c.id in r.values:
                    by.setdefault(r.of, []).append((r.values[c.id], r.source or self.source))
            out += [(m, c.id, vals) for m, vals in by.items() if len({v for v, _ in vals}) > 1]
        return out


def _need(d: Mapping[str, Any], key: str, where: str, path, typ=str, default=None, required=True):
    if key not in d:
        if required:
            raise InputError(path, f"{where}{key}: missing")
        return default
    v = d[key]
    ok = isinstance(v, typ) and not (typ in (int, float) and isinstance(v, bool))
    if typ is float:
        ok = isinstance(v, (int, float)) and not isinstance(v, bool)
    if not ok:
        raise InputError(path, f"{where}{key}: expected {getattr(typ, '__name__', typ)}, got {type(v).__name__}")
    if typ is str and required and not v.strip():
        raise InputError(path, f"{where}{key}: empty")
    return float(v) if typ is float else v


def _unknown(d: Mapping[str, Any], allowed: set[str], where: str, path) -> None:
    extra = sorted(set(d) - allowed)
    if extra:
        raise InputError(path, f"{where}{extra[0]}: unknown key (allowed: {', '.join(sorted(allowed))})")


def _check_metric(metric: str, where: str, path) -> None:
    base = metric.split("@", 1)[0]
    if metric != TIME_METRIC and base not in METRICS:
        raise InputError(path, f"{where}metric: unknown metric {metric!r} (catalogue names, or {TIME_METRIC!r})")


def parse_published(data: Mapping[str, Any], path: str | Path, protocols: set[str] | None = None) -> PublishedTable:
    """Validate decoded TOML. ``protocols``: the preset names a column may name (None: not checked)."""
    _unknown(data, _TOP, "", path)
    cols_raw = _need(data, "columns", "", path, list)
    if not cols_raw:
        raise InputError(path, "columns: empty")
    columns, seen = [], set()
    for i, c in enumerate(cols_raw):
        w = f"columns[{i}]."
        if not isinstance(c, dict):
            raise InputError(path, f"columns[{i}]: expected a table")
        _unknown(c, _COLUMN, w, path)
        cid = _need(c, "id", w, path)
        if cid in seen:
            raise InputError(path, f"{w}id: duplicate column id {cid!r}")
        seen.add(cid)
        metric = _need(c, "metric", w, path)
        _check_metric(metric, w, path)
        proto = _need(c, "protocol", w, path, required=False, default="")
        no_ours = _need(c, "no_ours", w, path, required=False, default="")
        if not proto and not no_ours:
            raise InputError(path, f"{w}protocol: missing (or say why no preset applies in no_ours)")
        if proto and protocols is not None and proto not in protocols:
            raise InputError(path, f"{w}protocol: no preset named {proto!r}")
        hib = c.get("higher_is_better")
        if hib is None and metric != TIME_METRIC:
            hib = METRICS[metric.split("@", 1)[0]].higher_is_better
        elif metric == TIME_METRIC and hib is None:
            hib = False
        if not isinstance(hib, bool):
            raise InputError(path, f"{w}higher_is_better: expected bool")
        scale = _need(c, "ours_scale", w, path, float, required=False, default=1.0)
        columns.append(PublishedColumn(cid, _need(c, "label", w, path), metric,
                                       _need(c, "unit", w, path, required=False, default=""),
                                       _need(c, "dataset", w, path, required=False, default=""), proto, hib,
                                       scale, no_ours, _need(c, "note", w, path, required=False, default="")))
    rows, names = [], set()
    for i, r in enumerate(_need(data, "rows", "", path, list, required=False, default=[])):
        w = f"rows[{i}]."
        if not isinstance(r, dict):
            raise InputError(path, f"rows[{i}]: expected a table")
        _unknown(r, _ROW, w, path)
        name = _need(r, "name", w, path)
        if name in names:
            raise InputError(path, f"{w}name: duplicate row {name!r}")
        names.add(name)
        vals = _need(r, "values", w, path, dict)
        for k, v in vals.items():
            if k not in seen:
                raise InputError(path, f"{w}values.{k}: no column with this id")
            if isinstance(v, bool) or not isinstance(v, (int, float, str)):
                raise InputError(path, f"{w}values.{k}: expected a number or the printed text")
        rows.append(PublishedRow(name, {k: (float(v) if not isinstance(v, str) else v) for k, v in vals.items()},
                                 _need(r, "note", w, path, required=False, default=""),
                                 _need(r, "method", w, path, required=False, default=""),
                                 _need(r, "source", w, path, required=False, default="")))
    omitted = _need(data, "omitted", "", path, list, required=False, default=[])
    if not rows and not omitted:
        raise InputError(path, "rows: empty (say in omitted why no value is given)")
    if not all(isinstance(o, str) for o in omitted):
        raise InputError(path, "omitted: expected a list of strings")
    return PublishedTable(_need(data, "id", "", path), _need(data, "paper", "", path), _need(data, "table", "", path),
                          _need(data, "caption", "", path), _need(data, "source", "", path), tuple(columns),
                          tuple(rows), _need(data, "notes", "", path, required=False, default=""), tuple(omitted),
                          Path(path), _need(data, "version", "", path, required=False, default=""),
                          _need(data, "subset", "", path, required=False, default=""),
                          _need(data, "subset_ids_sha256", "", path, required=False, default=""))


def _protocol_names() -> set[str]:
    from svrbench.bench.eval.protocol import protocol_names

    return set(protocol_names())


def load_published(path: str | Path) -> PublishedTable:
    """One table from a TOML file; InputError naming the file (and key) when it is malformed."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as e:
        raise InputError(path, f"unreadable: {e.strerror or e}") from e
    except tomllib.TOMLDecodeError as e:
        raise InputError(path, f"not valid TOML: {e}") from e
    t = parse_published(data, path, _protocol_names())
    if t.id != path.stem:
        raise InputError(path, f"id: {t.id!r} differs from the file name {path.stem!r}")
    return t


def published_names(directory: Path = PUBLISHED_DIR) -> list[str]:
    return sorted(p.stem for p in directory.glob("*.toml"))


def load_all(directory: Path = PUBLISHED_DIR) -> dict[str, PublishedTable]:
    """Every bundled table by id, in name order."""
    return {n: load_published(directory / f"{n}.toml") for n in published_names(directory)}
