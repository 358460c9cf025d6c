"""Builders for the determinism and kill-and-resume tests: a tiny run (a few generated meshes x oracle,
ellipsoid and a *gated* external method x a tiny plain and a tiny aligned protocol), record comparison
with timings removed, and a driver started as its own process group."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

from hostile_kit import PY, TINY_PROTOCOL, records

ITEMS = ("ball", "brick", "ball2", "brick2")

TINY_ALIGNED = TINY_PROTOCOL.replace('apply = "gt"', 'apply = "each"') + """
[alignment]
enabled = true
scales = {{ min = 0.8, max = 1.25, count = 3 }}
yaw_step_deg = 45.0
coarse_points = 300
medium_points = 600
final_points = 1000
top_k = 2
"""

#: An external method that writes a fixed mesh once ``RUN/gates/<item>`` exists, after recording
#: "pid ppid" (its worker) in ``RUN/pids/<item>`` (RUN: the run folder, three levels above its work dir).
GATED = """import os, shutil, sys, time
item, out, work, mesh = sys.argv[1:5]
run = os.path.dirname(os.path.dirname(os.path.dirname(work)))
open(os.path.join(run, "pids", item), "w").write(f"{os.getpid()} {os.getppid()}")
while not os.path.exists(os.path.join(run, "gates", item)):
    time.sleep(0.02)
shutil.copy(mesh, out)
"""


def build(tmp: Path, workers: int = 1, out_name: str = "out", gated: bool = True) -> tuple[Path, Path]:
    """The config and run folder; meshes under tmp/meshes (balls and bricks of two ids each)."""
    import trimesh

    from hostile_kit import ball

    meshes = tmp / "meshes"
    meshes.mkdir(parents=True, exist_ok=True)
    for name in ITEMS:
        if name.startswith("brick"):
            trimesh.creation.box((1.0, 0.5, 0.3)).export(meshes / f"{name}.obj")
        else:
            ball(meshes / f"{name}.ply")
    (tmp / "cfg").mkdir(exist_ok=True)
    (tmp / "cfg" / "tiny.toml").write_text(TINY_PROTOCOL.format(name="tiny"))
    (tmp / "cfg" / "tiny_aligned.toml").write_text(TINY_ALIGNED.format(name="tiny_aligned"))
    (tmp / "gated.py").write_text(GATED)
    gated_entry = (f'[[methods]]\nid = "gated"\ncommand = ["{PY}", "{tmp / "gated.py"}", "{{item_id}}", "{{out}}", '
                   f'"{{workdir}}", "{meshes / "brick.obj"}"]\nout = "{{workdir}}/mesh.obj"\ntimeout_s = 120\n') if gated else ""
    out = tmp / out_name
    for d in ("gates", "pids"):
        (out / d).mkdir(parents=True, exist_ok=True)
    cfg = tmp / "cfg" / f"{out_name}.toml"
    cfg.write_text(f"""
[run]
out = "{out}"
workers = {workers}
seed = 0
[dataset]
name = "folder"
path = "{meshes}"
[[methods]]
id = "oracle"
[[methods]]
id = "ellipsoid"
{gated_entry}
[protocols]
names = ["{tmp / 'cfg' / 'tiny.toml'}", "{tmp / 'cfg' / 'tiny_aligned.toml'}"]
""")
    return cfg, out


def open_gates(out: Path, items=ITEMS) -> None:
    for i in items:
        (out / "gates" / i).touch()


def comparable(rec: dict) -> str:
    """The record's JSON bytes with what may differ between equal runs removed: timings (also a trace
    step's elapsed time) and the git commit (a shared working tree gets commits while the tests run)."""
    r = dict(rec)
    r.pop("timings", None)
    r["svrbench"] = {k: v for k, v in r.get("svrbench", {}).items() if k != "git"}
    r["trace"] = [{k: v for k, v in s.items() if k != "elapsed_s"} for s in r.get("trace") or []]
    return json.dumps(r, sort_keys=True)


def comparable_run(out: Path) -> dict:
    """(method, protocol, item) -> comparable JSON of every record of the run folder ``out``."""
    return {k: comparable(v) for k, v in records(out).items()}


def start_driver(cfg: Path, *extra: str, log: Path) -> subprocess.Popen:
    """``svrbench run CFG`` in a new session (its own process group, as a shell job would be)."""
    fh = open(log, "ab")
    return subprocess.Popen([PY, "-c", "import sys; from svrbench.bench.cli import main; sys.exit(main())",
                             "run", str(cfg), *extra], stdout=fh, stderr=fh, start_new_session=True)


def wait_for(cond, seconds: float, what: str, proc: subprocess.Popen | None = None, log: Path | None = None):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        v = cond()
        if v:
            return v
        if proc is not None and proc.poll() is not None:
            break
        time.sleep(0.02)
    tail = log.read_text()[-3000:] if log is not None and log.exists() else ""
    raise AssertionError(f"timed out waiting for {what}\n{tail}")


def pid_of(out: Path, item: str) -> tuple[int, int] | None:
    """(external command, its worker) of the gated method's task on ``item``, once it started."""
    p = out / "pids" / item
    try:
        a, b = p.read_text().split()
        return int(a), int(b)
    except (OSError, ValueError):
        return None


def stat_records(out: Path) -> dict:
    """record path -> (mtime_ns, bytes) of every record.json under ``out``."""
    return {str(p.relative_to(out)): (p.stat().st_mtime_ns, p.read_bytes()) for p in (out / "records").rglob("record.json")}

