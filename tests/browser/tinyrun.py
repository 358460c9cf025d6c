"""A tiny real run for the browser tests: a folder of two meshes (one with a hostile file name), the
oracle and hull1v (with a hostile label), protocols onet and one2345_approx, run in-process."""

from __future__ import annotations

import json
from pathlib import Path

import trimesh

EVIL_LABEL = 'hull"\'</table><script>window.__pwned=1</script>'
EVIL_ITEM_FILE = 'ball"\'<b>&<script>window.__pwned=2'


def tiny_run(tmp: Path) -> Path:
    """The run under ``tmp`` (``tmp/out``). Called again on the same folder (several test modules of one
    session share ``getbasetemp() / "tinyrun"``), the runner finds every record cached and computes nothing."""
    from svrbench.bench.harness.config import load_config
    from svrbench.bench.harness.executors import InlineExecutor
    from svrbench.bench.harness.runner import Runner

    meshes = tmp / "meshes"
    meshes.mkdir(parents=True, exist_ok=True)
    trimesh.creation.icosphere(2, 0.5).export(meshes / f"{EVIL_ITEM_FILE}.ply")
    trimesh.creation.box((1.0, 0.5, 0.3)).export(meshes / "brick.obj")
    cfg = tmp / "run.toml"
    cfg.write_text(f"""
[run]
out = "{tmp / 'out'}"
[dataset]
name = "folder"
path = "meshes"
[[methods]]
id = "oracle"
[[methods]]
id = "hull1v"
label = {json.dumps(EVIL_LABEL)}
[protocols]
names = ["onet", "one2345_approx"]
""")
    Runner(load_config(cfg), executor=InlineExecutor(), progress=False).run()
    return tmp / "out"
