"""The hostile-input corpus, CLI part: every command exits 2 with exactly one stderr line naming the
file or flag (output folders that cannot be created, special files, bounds)."""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path

import numpy as np
import pytest
import trimesh

from svrbench.bench.core.errors import InputError
from hostile_kit import SPECIAL, ball, one_error, outside, snapshot, special_file, write_run
from hostile_kit import corpus_hygiene  # noqa: F401  (autouse: leftover processes, outside writes)


@pytest.fixture(autouse=True)
def _no_variant_probe(monkeypatch):
    monkeypatch.setenv("SVRBENCH_MITSUBA_VARIANT", "scalar_rgb")  # geometry-only protocols never render


# ---- CLI: output folders that cannot be created -----------------------------------------------------
def _argv(command: str, tmp_path: Path) -> list:
    """The command line of ``command`` on a valid input (its output folder is appended by the test)."""
    if command == "run":
        cfg, _ = write_run(tmp_path, '[[methods]]\nid = "oracle"\n', items=("ball",))
        return ["run", cfg, "--quiet", "--inline"]
    mesh = ball(tmp_path / "ball.ply")
    return ["render", mesh, "--rig", "reference"] if command == "render" else ["reconstruct", "ellipsoid", "--gt", mesh]


@pytest.mark.parametrize("where", ["proc", "file"])
@pytest.mark.parametrize("command", ["run", "render", "reconstruct"])
def test_output_folder_not_creatable(tmp_path, capsys, command, where):
    argv = _argv(command, tmp_path)
    target = Path("/proc/svrbench-x") if where == "proc" else tmp_path / "afile"
    if where == "file":
        target.write_text("x")
    line = one_error(capsys, *argv, "--out", target)
    assert str(target) in line and "cannot create" in line


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores file permissions")
def test_reconstruct_read_only_parent(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir(mode=0o555)
    line = one_error(capsys, "reconstruct", "ellipsoid", "--gt", ball(tmp_path / "b.ply"), "--out", ro / "x")
    assert "cannot create" in line


# ---- CLI: hostile input files -----------------------------------------------------------------------

@pytest.mark.parametrize("kind", sorted(SPECIAL))
def test_compare_images_refuses_special_files(tmp_path, capsys, kind):
    from svrbench.bench.core.imageio import write_png

    good = tmp_path / "good.png"
    write_png(good, np.ones((8, 8, 3)))
    bad = special_file(tmp_path, kind)
    line = one_error(capsys, "compare-images", good, bad)
    assert str(bad) in line and SPECIAL[kind] in line, line


@pytest.mark.parametrize("kind", ["fifo", "loop", "bomb"])
def test_reconstruct_refuses_special_images(tmp_path, capsys, kind):
    bad = special_file(tmp_path, kind)
    before = snapshot(tmp_path)
    line = one_error(capsys, "reconstruct", "ellipsoid", "--image", bad, "--out", tmp_path / "o")
    assert str(bad) in line and SPECIAL[kind] in line
    assert not outside(before, snapshot(tmp_path), "o")


@pytest.mark.parametrize("kind", ["fifo", "loop", "broken", "dir", "device"])
def test_evaluate_refuses_special_meshes(tmp_path, capsys, kind):
    bad = special_file(tmp_path, kind)
    if kind != "device":
        bad = bad.rename(bad.with_suffix(".ply")) if not bad.is_symlink() else bad
    line = one_error(capsys, "evaluate", ball(tmp_path / "p.ply"), bad)
    assert str(bad) in line and SPECIAL[kind] in line, line


def test_evaluate_1e300_coordinates_are_not_an_empty_mesh(tmp_path, capsys):
    line = one_error(capsys, "evaluate", ball(tmp_path / "far.obj", 1e300), ball(tmp_path / "g.ply"))
    assert "far.obj" in line and "magnitude" in line and "empty" not in line


def test_newline_in_a_path_keeps_one_line(tmp_path, capsys):
    weird = tmp_path / "two\nlines.ply"
    line = one_error(capsys, "evaluate", weird, ball(tmp_path / "g.ply"))
    assert "not found" in line and "lines.ply" in line


@pytest.mark.parametrize("argv,flag", [
    (["--samples", "1000000000"], "--samples"), (["--samples", "0"], "--samples"),
    (["--fscore-thresholds", "nan"], "--fscore-thresholds"), (["--fscore-thresholds", "0.01,inf"], "--fscore-thresholds"),
])
def test_evaluate_bounds(tmp_path, capsys, argv, flag):
    m = ball(tmp_path / "m.ply")
    assert flag in one_error(capsys, "evaluate", m, m, *argv)


def test_render_bounds_and_special_mesh(tmp_path, capsys):
    m = ball(tmp_path / "m.ply")
    assert "--size" in one_error(capsys, "render", m, "--rig", "reference", "--out", tmp_path / "o", "--size", "0")
    assert "--size" in one_error(capsys, "render", m, "--rig", "reference", "--out", tmp_path / "o", "--size", "100000")
    fifo = tmp_path / "f.ply"
    os.mkfifo(fifo)
    assert "FIFO" in one_error(capsys, "render", fifo, "--rig", "reference", "--out", tmp_path / "o")
    assert not (tmp_path / "o").exists()


def test_glb_with_an_absurd_accessor_count_is_one_line(tmp_path, capsys):
    glb = trimesh.creation.box().export(file_type="glb")
    n = struct.unpack("<I", glb[12:16])[0]
    js = json.loads(glb[20:20 + n])
    js["accessors"][0]["count"] = 10 ** 12
    body = json.dumps(js).encode()
    body += b" " * (-len(body) % 4)
    data = glb[:12] + struct.pack("<I", len(body)) + glb[16:20] + body + glb[20 + n:]
    bad = tmp_path / "absurd.glb"
    bad.write_bytes(data[:8] + struct.pack("<I", len(data)) + data[12:])
    line = one_error(capsys, "evaluate", bad, ball(tmp_path / "g.ply"))
    assert "absurd.glb" in line and "cannot be read as a mesh" in line


def test_guard_silences_numpy_warnings_and_names_the_file(capfd):
    import warnings

    from svrbench.bench.cli._guard import one_line_errors

    with warnings.catch_warnings():
        warnings.simplefilter("default")
        with one_line_errors():
            np.float64(1.0) / np.zeros(2)  # divide by zero: no warning line
            warnings.warn("overflow encountered", RuntimeWarning)
    assert capfd.readouterr().err == ""
    with pytest.raises(InputError, match=r"/no/such/dir/x.png: No such file"):
        with one_line_errors():
            open("/no/such/dir/x.png")


@pytest.mark.parametrize("argv, expect", [(["evalute", "a.ply"], "did you mean 'evaluate'?"),
                                          (["zzzz"], "known: app, check-method")])
def test_unknown_command_is_one_line_with_a_suggestion(capsys, argv, expect):
    line = one_error(capsys, *argv)
    assert line.startswith(f"svrbench: unknown command {argv[0]!r}") and expect in line
