"""Checks applied to every case of the hostile-input corpus (``test_hostile*.py``), on top of each case's own:

- no process is left behind: this test process is a child subreaper while the case runs, so an orphan (a
  killed worker's command, a double fork, a ``setsid`` grandchild) re-parents here and is seen; after the
  case every new live descendant must be gone within :data:`GRACE_S` (multiprocessing's forkserver and
  resource tracker, kept for the session by design, excepted);
- nothing is written outside the case's ``tmp_path``: the working directory and the two folders above
  ``tmp_path`` list the same entries before and after (a relative path, or a ``../..`` escaping a run folder
  at ``tmp_path/a/b/out`` by more than the case's own check sees, lands there).
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

from hostile_kit import alive as _live
from svrbench.bench.core import procs

GRACE_S = 15.0


def _session_helper(pid: int) -> bool:
    try:
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return False
    return b"forkserver" in cmd or b"resource_tracker" in cmd


def _left(before: set[int]) -> set[int]:
    return {p for p in procs.descendants(os.getpid()) if p not in before and _live(p) and not _session_helper(p)}


def _listings(tmp_path: Path) -> dict[str, set[str]]:
    places = [Path.cwd(), *list(tmp_path.parents)[:2]]
    return {str(p): set(os.listdir(p)) for p in places if p.is_dir()}


@pytest.fixture(autouse=True)
def _corpus_hygiene(request, tmp_path):
    if not request.module.__name__.startswith("test_hostile") or not os.path.isdir("/proc"):
        yield
        return
    before = set(procs.descendants(os.getpid()))
    listed = _listings(tmp_path)
    reaper = procs.become_subreaper()
    try:
        yield
    finally:
        if reaper:
            procs.become_subreaper(False)
    end = time.monotonic() + GRACE_S
    while (left := _left(before)) and time.monotonic() < end:
        time.sleep(0.1)
    cmds = {p: Path(f"/proc/{p}/cmdline").read_bytes().replace(b"\0", b" ")[:200] for p in left if _live(p)}
    for p in left:
        try:
            os.kill(p, signal.SIGKILL)
        except OSError:
            pass
    assert not cmds, f"processes left behind by {request.node.nodeid}: {cmds}"
    after = _listings(tmp_path)
    escaped = {k: sorted(after[k] - v) for k, v in listed.items() if k in after and after[k] - v}
    assert not escaped, f"written outside tmp_path by {request.node.nodeid}: {escaped}"
