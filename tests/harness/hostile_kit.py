"""Shared builders of the hostile-input corpus (tests/harness/test_hostile*.py): runs whose folder sits
at tmp/a/b/out so that an escape by ``../..`` lands where the snapshot sees it, one-line CLI checks,
PNG headers declaring huge sizes, special files (FIFO, link loop, broken link, folder, device).

:func:`corpus_hygiene` (an autouse fixture each corpus module imports) adds two checks to every case:

- no process is left behind: this test process is a child subreaper while the case runs, so an orphan (a
  killed worker's command, a double fork, a ``setsid`` grandchild) re-parents here and is seen; after the
  case every new live descendant must be gone within :data:`GRACE_S` (multiprocessing's forkserver and
  resource tracker, kept for the session by design, excepted);
- nothing is written outside the case's ``tmp_path``: the working directory and the two folders above
  ``tmp_path`` list the same entries before and after (a relative path, or a ``../..`` escaping a run folder
  at ``tmp_path/a/b/out`` by more than the case's own check sees, lands there).
"""

from __future__ import annotations

import json
import os
import signal
import struct
import sys
import time
import zlib
from pathlib import Path

import pytest
import trimesh

from svrbench.bench.cli import main
from svrbench.bench.core import procs

PY = sys.executable

TINY_PROTOCOL = """name = "{name}"
version = 1
paper = "test protocol (tiny sample count)"
[normalize]
center = "bbox"
scale = "longest_side"
size = 1.0
apply = "gt"
[sampling]
n = 2000
method = "uniform"
seed = 0
[metrics]
names = ["chamfer_l1", "fscore"]
fscore_thresholds = [0.05]
"""

def snapshot(root: Path) -> set[str]:
    """Every path under ``root`` (files, folders, links) relative to it."""
    return {str(p.relative_to(root)) for p in root.rglob("*")}


def outside(before: set[str], after: set[str], run_rel: str) -> set[str]:
    """New paths neither under the run folder ``run_rel`` nor one of its parent folders."""
    parents = {str(q) for q in Path(run_rel).parents}
    return {p for p in after - before if p != run_rel and not p.startswith(run_rel + os.sep) and p not in parents}


def cli(capsys, *argv) -> tuple[int, str, list[str]]:
    capsys.readouterr()
    rc = main([str(a) for a in argv])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err.strip().splitlines()


def one_error(capsys, *argv) -> str:
    """Run the CLI; assert exit 2 and exactly one stderr line; that line."""
    rc, _, err = cli(capsys, *argv)
    assert rc == 2 and len(err) == 1, (rc, err)
    return err[0]


def png_header(path: Path, w: int, h: int) -> Path:
    """A PNG whose IHDR declares w x h RGB pixels, with one tiny (wrong-size) IDAT."""
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 16))
                     + chunk(b"IEND", b""))
    return path


def ball(path: Path, scale: float = 1.0) -> Path:
    """A small icosphere; ``scale`` multiplies the coordinates (written as text OBJ with full precision
    when the path ends in .obj, so 1e300 survives)."""
    m = trimesh.creation.icosphere(2, 0.5)
    if path.suffix == ".obj":
        v = m.vertices * scale
        path.write_text("".join(f"v {a!r} {b!r} {c!r}\n" for a, b, c in v.tolist())
                        + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in m.faces.tolist()))
    else:
        m.vertices *= scale
        m.export(path)
    return path


def write_run(tmp_path: Path, methods: str, run: str = "", dataset: str = "", protocols: list[str] | None = None,
              items=("ball", "brick")) -> tuple[Path, Path]:
    """A config at tmp_path/cfg/run.toml, meshes in tmp_path/meshes, the run folder tmp_path/a/b/out
    (so that an escape by ``../..`` would land in tmp_path, where the snapshot sees it)."""
    meshes = tmp_path / "meshes"
    meshes.mkdir(exist_ok=True)
    for name in items:
        if name == "brick":
            trimesh.creation.box((1.0, 0.5, 0.3)).export(meshes / "brick.obj")
        else:
            ball(meshes / f"{name}.ply")
    (tmp_path / "cfg").mkdir(exist_ok=True)
    tiny = tmp_path / "cfg" / "tiny.toml"
    tiny.write_text(TINY_PROTOCOL.format(name="tiny"))
    protos = protocols or [str(tiny)]
    out = tmp_path / "a" / "b" / "out"
    cfg = tmp_path / "cfg" / "run.toml"
    cfg.write_text(f"""
[run]
out = "{out}"
{run if "workers" in run else "workers = 1" + chr(10) + run}
[dataset]
name = "folder"
path = "{meshes}"
{dataset}
{methods}
[protocols]
names = {json.dumps(protos)}
""")
    return cfg, out


def records(out: Path) -> dict[tuple[str, str, str], dict]:
    from svrbench.bench.harness.paths import unsafe_name

    return {tuple(unsafe_name(c) for c in p.relative_to(out / "records").parts[:3]): json.loads(p.read_text())
            for p in (out / "records").rglob("record.json")}


def special_file(tmp_path: Path, kind: str) -> Path:
    p = tmp_path / f"in_{kind}.png"
    if kind == "fifo":
        os.mkfifo(p)
    elif kind == "loop":
        os.symlink(p, p)
    elif kind == "broken":
        os.symlink(tmp_path / "nowhere.png", p)
    elif kind == "dir":
        p.mkdir()
    elif kind == "device":
        return Path("/dev/zero")
    elif kind == "bomb":
        png_header(p, 100_000, 100_000)  # Pillow's DecompressionBombError
    elif kind == "big":
        png_header(p, 12_000, 12_000)  # 144 Mpx: under Pillow's error, over the 64-Mpx bound
    return p


SPECIAL = {"fifo": "FIFO", "loop": "symbolic link loop", "broken": "broken symbolic link", "dir": "directory",
           "device": "character device", "bomb": "pixel", "big": "pixel"}


def alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def wait_dead(pid: int, seconds: float = 10.0) -> bool:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if not alive(pid):
            return True
        time.sleep(0.05)
    return False


GRACE_S = 15.0


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ")
    except OSError:  # gone meanwhile
        return b""


def _session_helper(pid: int) -> bool:
    cmd = _cmdline(pid)
    return b"forkserver" in cmd or b"resource_tracker" in cmd


def _left(before: set[int]) -> set[int]:
    return {p for p in procs.descendants(os.getpid()) if p not in before and alive(p) and not _session_helper(p)}


def _other_session(folder: str, name: str) -> bool:
    """``pytest-N`` (or ``garbage-<uuid>``, an old one being removed) in pytest's per-user temporary root:
    another pytest session started meanwhile on a machine shared by several test runs, not this case."""
    import re

    return Path(folder).name.startswith("pytest-of-") and re.fullmatch(r"pytest-\d+|garbage-[0-9a-f-]+", name) is not None


def _listings(tmp_path: Path) -> dict[str, set[str]]:
    places = [Path.cwd(), *list(tmp_path.parents)[:2]]
    return {str(p): set(os.listdir(p)) for p in places if p.is_dir()}


@pytest.fixture(autouse=True)
def corpus_hygiene(request, tmp_path):
    """Autouse in every test_hostile*.py (imported there): see the module docstring."""
    if not os.path.isdir("/proc"):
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
    cmds = {p: _cmdline(p)[:200] for p in left if alive(p)}
    for p in left:
        try:
            os.kill(p, signal.SIGKILL)
        except OSError:
            pass
    assert not cmds, f"processes left behind by {request.node.nodeid}: {cmds}"
    after = _listings(tmp_path)
    escaped = {k: sorted(n for n in after[k] - v if not _other_session(k, n)) for k, v in listed.items() if k in after}
    escaped = {k: v for k, v in escaped.items() if v}
    assert not escaped, f"written outside tmp_path by {request.node.nodeid}: {escaped}"
