"""GSO evaluation subsets as id lists (``gso_subsets.toml``, validated at load) and their selection.

A subset is either ``ids`` (folder names that must all be present; SyncDreamer's GSO30) or
``all = true`` with an ``expected`` count (the full 1,030-object release: every folder, and exactly
that many, so a partial download is not reported as the full set).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Mapping

from svrbench.bench.core.errors import InputError

SUBSETS_FILE = Path(__file__).with_name("gso_subsets.toml")
_KEYS = {"paper", "source", "expected", "ids", "all", "gt_rotate_deg"}


@dataclass(frozen=True)
class GSOSubset:
    name: str
    paper: str
    source: str
    expected: int
    ids: tuple[str, ...] = ()
    all: bool = False
    gt_rotate_deg: Mapping[str, float] = field(default_factory=dict)


def _parse(name: str, d: dict, where: str) -> GSOSubset:
    at = f"{where}: {name}"
    if not isinstance(d, dict):
        raise InputError(at, "must be a table")
    extra = set(d) - _KEYS
    if extra:
        raise InputError(f"{at}.{sorted(extra)[0]}", f"unknown key; known: {', '.join(sorted(_KEYS))}")
    for k in ("paper", "source", "expected"):
        if k not in d:
            raise InputError(f"{at}.{k}", "missing")
    exp, ids, every = d["expected"], d.get("ids", []), d.get("all", False)
    if not isinstance(exp, int) or isinstance(exp, bool) or exp < 1:
        raise InputError(f"{at}.expected", f"must be a positive integer, got {exp!r}")
    if not isinstance(every, bool) or bool(ids) == every:
        raise InputError(at, "give either a non-empty `ids` list or `all = true`")
    if not isinstance(ids, list) or not all(isinstance(i, str) and i for i in ids):
        raise InputError(f"{at}.ids", "must be a list of folder names")
    if len(set(ids)) != len(ids) or (ids and len(ids) != exp):
        raise InputError(f"{at}.ids", f"must be {exp} distinct names, got {len(ids)} ({len(set(ids))} distinct)")
    rot = d.get("gt_rotate_deg", {})
    if not isinstance(rot, dict) or not all(k in ids and isinstance(v, (int, float)) for k, v in rot.items()):
        raise InputError(f"{at}.gt_rotate_deg", "must map ids of the subset to degrees")
    return GSOSubset(name, d["paper"], d["source"], exp, tuple(ids), every, {k: float(v) for k, v in rot.items()})


@lru_cache(maxsize=4)
def load_subsets(path: str | Path = SUBSETS_FILE) -> dict[str, GSOSubset]:
    from svrbench.bench.core.jsonio import read_toml

    data = read_toml(Path(path))
    return {name: _parse(name, d, str(path)) for name, d in data.items()}


def select(subset: str, found: Mapping[str, object], root: Path) -> tuple[GSOSubset, list[str]]:
    """(subset, the ids to load, in the subset's order) from ``found`` (id -> anything, the object folders
    with a mesh); InputError naming ``root`` when ids are missing or the count is not the expected one."""
    import difflib

    subsets = load_subsets()
    if subset not in subsets:
        close = difflib.get_close_matches(subset, list(subsets), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise InputError("dataset gso", f"unknown subset {subset!r}{hint} known: {', '.join(subsets)}")
    s = subsets[subset]
    if s.all:
        if len(found) != s.expected:
            raise InputError(root, f"subset {subset} expects all {s.expected} GSO objects, the folder has "
                                   f"{len(found)} with a mesh (leave `subset` unset to load a partial folder)")
        return s, sorted(found)
    missing = [i for i in s.ids if i not in found]
    if missing:
        shown = ", ".join(missing[:8]) + (f" and {len(missing) - 8} more" if len(missing) > 8 else "")
        raise InputError(root, f"subset {subset} needs {s.expected} objects; {len(missing)} missing: {shown}")
    return s, list(s.ids)


__all__ = ["GSOSubset", "SUBSETS_FILE", "load_subsets", "select"]
