"""Confined paths under a run folder, and the run folder's lock.

Every file the harness writes under a run folder (records, work dirs, logs, caches) is named by
:func:`run_path`: each component (a method label, a protocol name, an item id) goes through
:func:`safe_name`, a reversible escaping into one file-name component, and the joined path is checked
(symlinks resolved) to lie inside the run folder.

``safe_name`` and ``unsafe_name`` live in :mod:`svrbench.bench.core.paths` (the render cache uses them too).
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

from svrbench.bench.core.errors import InputError
from svrbench.bench.core.paths import MAX_NAME, safe_name, unsafe_name  # noqa: F401 (re-exported)


def confine(root: Path, path: Path) -> Path:
    """``path`` when it lies inside ``root`` after resolving symlinks and ``..``; else InputError."""
    r = Path(root).resolve()
    p = Path(path)
    resolved = (p if p.is_absolute() else r / p).resolve()
    if resolved != r and r not in resolved.parents:
        raise InputError(path, f"resolves to {resolved}, outside the run folder {r}; refusing to write there")
    return p


def run_path(out: Path, area: str, *names: str, suffix: str = "", filename: str | None = None) -> Path:
    """``out/area/<safe_name(n)>.../[filename]`` checked to lie inside ``out``; ``suffix`` is appended to
    the last escaped name (e.g. ``".log"``). ``area`` and ``filename`` are the harness's own constants."""
    parts = [safe_name(n) for n in names]
    if parts and suffix:
        parts[-1] += suffix
    p = Path(out) / area / Path(*parts) if parts else Path(out) / area
    if filename:
        p = p / filename
    return confine(out, p)


def make_output_dir(path: str | Path, what: str = "output folder") -> Path:
    """Create ``path`` (and parents); InputError naming it when it cannot be (a file is there, read-only,
    /proc, ...)."""
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise InputError(p, f"cannot create the {what}: a file (not a folder) is in the way") from None
    except OSError as e:
        raise InputError(p, f"cannot create the {what}: {e.strerror or type(e).__name__}") from None
    if not p.is_dir():
        raise InputError(p, f"cannot create the {what}: it is not a folder")
    if not os.access(p, os.W_OK | os.X_OK):
        raise InputError(p, f"cannot write in the {what}: permission denied")
    return p


class RunLock:
    """An exclusive ``fcntl.flock`` on ``OUT/.lock`` held while a run writes its folder; a second run of
    the same folder raises InputError at once. Released on exit and when the process dies."""

    def __init__(self, out: Path):
        self.out = Path(out)
        self._fd: int | None = None

    def __enter__(self) -> "RunLock":
        import fcntl

        make_output_dir(self.out, "run folder")
        path = self.out / ".lock"
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
        except OSError as e:
            raise InputError(path, f"cannot open the run lock: {e.strerror or type(e).__name__}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            os.close(fd)
            if e.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise InputError(self.out, "another svrbench run is using this run folder (it holds .lock); "
                                           "wait for it to finish or choose another --out") from None
            raise InputError(path, f"cannot lock the run folder: {e.strerror or type(e).__name__}") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing releases the flock
            self._fd = None
