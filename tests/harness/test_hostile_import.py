"""The hostile-input corpus for ``svrbench import`` (issue 25, items 7 and 8): it reads nothing outside
DIR (outputs that are links out of their folder are listed as missing, a preset glob that is absolute or
climbs with ``..`` is refused), an item id ``..`` stays inside ``scored/``, one unreadable output is that
item's problem, and every error is one line (``--out`` that is a file, malformed PLY headers, NaN
opacities, a 1-point cloud)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from hostile_kit import cli, one_error, outside, snapshot
from hostile_kit import corpus_hygiene  # noqa: F401  (autouse: leftover processes, outside writes)


def _gaussians(path, n=200, opacity=None, seed=0):
    """A 3DGS-layout binary PLY: x y z opacity (pre-sigmoid) of ``n`` centres on a sphere."""
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(n, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    op = np.full(n, 3.0) if opacity is None else np.asarray(opacity, float)
    rows = np.concatenate([p, op[:, None]], 1).astype("<f4")
    head = (f"ply\nformat binary_little_endian 1.0\nelement vertex {n}\nproperty float x\nproperty float y\n"
            "property float z\nproperty float opacity\nend_header\n")
    path.write_bytes(head.encode() + rows.tobytes())
    return path


def _outputs(tmp_path, items=("a", "b")):
    src = tmp_path / "outs"
    for i in items:
        (src / i).mkdir(parents=True)
        _gaussians(src / i / "gs.ply")
    return src


def _index(out):
    return json.loads((out / "imports" / "lgm" / "index.json").read_text())


def test_output_linking_out_of_dir_is_not_read(tmp_path, capsys):
    src = _outputs(tmp_path)
    (src / "a" / "gs.ply").unlink()
    os.symlink("/etc/passwd", src / "a" / "gs.ply")
    out = tmp_path / "run"
    rc, _, err = cli(capsys, "import", "lgm", src, "--out", out)
    assert rc == 0, err
    idx = _index(out)
    assert set(idx["items"]) == {"b"} and "links outside its folder" in idx["missing"]["a"]


def test_output_linking_into_another_items_folder_is_not_read(tmp_path, capsys):
    src = _outputs(tmp_path)
    (src / "a" / "gs.ply").unlink()
    os.symlink(src / "b" / "gs.ply", src / "a" / "gs.ply")
    out = tmp_path / "run"
    assert cli(capsys, "import", "lgm", src, "--out", out)[0] == 0
    assert "links outside its folder" in _index(out)["missing"]["a"]


@pytest.mark.parametrize("glob", ["/etc/*", "../*", "~/x/*", "0/../../*"])
def test_preset_glob_outside_the_item_folder_is_refused(tmp_path, capsys, glob):
    from svrbench.methods.preset_spec import PRESET_DIR

    preset = tmp_path / "lgm.toml"
    preset.write_text((PRESET_DIR / "lgm.toml").read_text().replace('glob = "*"', f'glob = "{glob}"'))
    src = _outputs(tmp_path)
    line = one_error(capsys, "import", preset, src, "--out", tmp_path / "run")
    assert "output.glob" in line and glob in line


def test_item_id_dotdot_stays_inside_scored(tmp_path, capsys):
    src = _outputs(tmp_path, items=("x",))
    (tmp_path / "m.csv").write_text("item_id,folder\n..,x\n")
    out = tmp_path / "a" / "b" / "run"
    before = snapshot(tmp_path)
    assert cli(capsys, "import", "lgm", src, "--manifest", tmp_path / "m.csv", "--out", out)[0] == 0
    assert not outside(before, snapshot(tmp_path), "a/b/run")
    mesh = _index(out)["items"][".."]["mesh"]
    assert (out / "imports" / "lgm" / "scored").resolve() in Path(mesh).resolve().parents
    assert not (out / "imports" / "lgm" / "gs.ply").exists() and not (out / "imports" / "lgm" / "mesh.ply").exists()


@pytest.mark.parametrize("bad", ["header", "nan-opacity", "one-point", "truncated", "empty"])
def test_one_unreadable_output_fails_only_its_item(tmp_path, capsys, bad):
    src = _outputs(tmp_path)
    f = src / "a" / "gs.ply"
    if bad == "header":
        f.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 99999999999\nproperty float x\n")
    elif bad == "nan-opacity":
        _gaussians(f, opacity=np.full(200, np.nan))
    elif bad == "one-point":
        _gaussians(f, n=1)
    elif bad == "truncated":
        f.write_bytes(f.read_bytes()[:300])
    else:
        f.write_bytes(b"")
    out = tmp_path / "run"
    rc, _, err = cli(capsys, "import", "lgm", src, "--out", out)
    assert rc == 0, err
    idx = _index(out)
    assert set(idx["items"]) == {"b"} and "gs.ply" in idx["missing"]["a"], idx["missing"]
    assert "\n" not in idx["missing"]["a"]


def test_out_that_is_a_file_is_one_line(tmp_path, capsys):
    src = _outputs(tmp_path)
    (tmp_path / "run").write_text("a file")
    line = one_error(capsys, "import", "lgm", src, "--out", tmp_path / "run")
    assert "run" in line


def test_manifest_folder_outside_dir_is_refused(tmp_path, capsys):
    src = _outputs(tmp_path)
    (tmp_path / "m.csv").write_text("item_id,folder\na,../../etc\n")
    line = one_error(capsys, "import", "lgm", src, "--manifest", tmp_path / "m.csv", "--out", tmp_path / "run")
    assert "lies outside" in line


def test_fifo_manifest_is_refused(tmp_path, capsys):
    src = _outputs(tmp_path)
    os.mkfifo(tmp_path / "m.csv")
    line = one_error(capsys, "import", "lgm", src, "--manifest", tmp_path / "m.csv", "--out", tmp_path / "run")
    assert "m.csv" in line and "FIFO" in line
