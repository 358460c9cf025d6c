"""A robustness sweep as data: a run config plus a ``[robustness]`` table of perturbation kinds and levels.

```toml
[robustness]              # kind = [levels]; kinds and ranges: datasets/perturbed.py
elevation = [-30, -15, 0, 15, 30]
jpeg = [90, 50, 20]
occlusion = [0.0, 0.2, 0.4]
```

Each (kind, level) is an ordinary run of the same methods and protocols on the ``perturbed`` dataset wrapping
the config's ``[dataset]`` (GT kept, input view perturbed), written to ``<run.out>/<kind>/<level>``; its
dataset table is part of every record's cache key, so levels never share records and a rerun resumes.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from pathlib import Path

from svrbench.bench.core.errors import InputError
from svrbench.bench.core.jsonio import read_toml


@dataclass(frozen=True)
class SweepLevel:
    kind: str
    level: float
    config: object  # RunConfig

    @property
    def out(self):
        return self.config.out


def level_name(level: float) -> str:
    return f"{level:g}"


def parse_sweep(data: dict, source: str, base_dir: Path) -> list[SweepLevel]:
    """One :class:`SweepLevel` per (kind, level) of ``data["robustness"]``, in the table's order."""
    from svrbench.bench.harness.config import parse_config
    from svrbench.datasets.perturbed import KINDS

    table = data.get("robustness")
    if not isinstance(table, dict) or not table:
        raise InputError(f"{source}: robustness", "a sweep needs a [robustness] table: kind = [levels]")
    base = {k: v for k, v in data.items() if k != "robustness"}
    ds = dict(base.get("dataset") or {})
    if "name" not in ds:
        raise InputError(f"{source}: dataset.name", "missing")
    out_root = str((base.get("run") or {}).get("out", "runs/" + Path(source).stem))
    levels = []
    for kind, values in table.items():
        if kind not in KINDS:
            raise InputError(f"{source}: robustness.{kind}", f"unknown kind; known: {', '.join(KINDS)}")
        if not isinstance(values, list) or not values or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in values):
            raise InputError(f"{source}: robustness.{kind}", "must be a non-empty list of numbers (the levels)")
        for v in values:
            d = copy.deepcopy(base)
            opts = {"base": ds["name"], "kind": kind, "level": float(v), "base_options": dict(ds.get("options") or {})}
            new_ds = {"name": "perturbed", "options": opts}
            for k in ("path", "frame", "limit", "seed"):
                if k in ds:
                    new_ds[k] = ds[k]
            d["dataset"] = new_ds
            d.setdefault("run", {})["out"] = f"{out_root}/{kind}/{level_name(float(v))}"
            try:
                cfg = parse_config(d, f"{source} [robustness.{kind} = {v:g}]", base_dir)
            except InputError as e:
                raise InputError(f"{source}: robustness.{kind}", f"level {v!r}: {e}") from None
            levels.append(SweepLevel(kind, float(v), cfg))
    return levels


def load_sweep(path: str | Path) -> list[SweepLevel]:
    from svrbench.bench.core.inputs import MAX_JSON_BYTES, check_input_file

    path = check_input_file(path, MAX_JSON_BYTES, "sweep file")
    return parse_sweep(read_toml(path), str(path), path.resolve().parent)


def run_sweep(levels: list[SweepLevel], executor: str = "pool", progress: bool = True,
              retry_failed: bool = False) -> list[dict]:
    """Run every level (resumable); ``[{"kind", "level", "out", "counts", "wall_s"}]``."""
    from svrbench.bench.harness.backends import make_executor
    from svrbench.bench.harness.runner import Runner

    done = []
    for lv in levels:
        s = Runner(lv.config, executor=make_executor(executor, lv.config.workers, None), progress=progress,
                   retry_failed=retry_failed).run()
        done.append({"kind": lv.kind, "level": lv.level, "out": str(lv.out), "counts": dict(s.counts), "wall_s": s.wall_s})
    return done
