"""Process hygiene (Linux; no-ops elsewhere): parent-death signals, child subreapers, and killing a
whole process tree, including descendants that started a session of their own (``setsid``).

A process tree is read from ``/proc/<pid>/task/<tid>/children``; a subreaper (``PR_SET_CHILD_SUBREAPER``)
keeps orphaned grandchildren (double forks) in its tree so that the walk still finds them.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys

_PR_SET_PDEATHSIG = 1
_PR_SET_CHILD_SUBREAPER = 36


def _load_prctl():
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None


# resolved at import, in the parent: a preexec_fn then only calls it (no dlopen between fork and exec)
_PRCTL = _load_prctl()


def _prctl(option: int, arg: int) -> bool:
    return _PRCTL is not None and _PRCTL(option, ctypes.c_ulong(arg), ctypes.c_ulong(0), ctypes.c_ulong(0),
                                         ctypes.c_ulong(0)) == 0


def die_with_parent(sig: int = signal.SIGKILL) -> bool:
    """Ask the kernel to send ``sig`` to this process when the thread that started it exits.
    Usable as ``preexec_fn``; True when set."""
    return _prctl(_PR_SET_PDEATHSIG, int(sig))


def become_subreaper(enable: bool = True) -> bool:
    """Orphaned descendants of this process re-parent to it (not to init), so :func:`descendants` sees them
    (``enable=False``: no longer). True when set."""
    return _prctl(_PR_SET_CHILD_SUBREAPER, int(bool(enable)))


def start_time(pid: int) -> str | None:
    """The start time (clock ticks since boot) of ``pid``, or None when no such process: with the pid
    it identifies a process even after its pid is reused."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return None


def descendants(pid: int) -> list[int]:
    """Every live descendant of ``pid`` (children of each of its threads, recursively; [] without /proc)."""
    found: list[int] = []
    todo = [pid]
    while todo:
        p = todo.pop()
        try:
            tids = os.listdir(f"/proc/{p}/task")
        except OSError:
            continue
        for t in tids:
            try:
                with open(f"/proc/{p}/task/{t}/children") as fh:
                    kids = [int(k) for k in fh.read().split()]
            except (OSError, ValueError):
                continue
            for k in kids:
                if k not in found:
                    found.append(k)
                    todo.append(k)
    return found


def signal_tree(pgid: int | None, pids: list[int], sig: int) -> None:
    """Send ``sig`` to process group ``pgid`` (when given) and to each of ``pids``; gone ones are ignored."""
    if pgid is not None:
        try:
            os.killpg(pgid, sig)
        except (ProcessLookupError, PermissionError):
            pass
    for p in pids:
        try:
            os.kill(p, sig)
        except (ProcessLookupError, PermissionError):
            pass


def freeze_tree(root: int, pgid: int | None = None) -> list[int]:
    """SIGSTOP ``root``'s group and tree, then walk again (nothing can fork while stopped); the descendants."""
    tree = descendants(root)
    signal_tree(pgid, [root, *tree], signal.SIGSTOP)
    return list(dict.fromkeys(tree + [d for p in [root, *tree] for d in descendants(p)]))
