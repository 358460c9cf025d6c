"""The hostile-input corpus for files named inside other files (issue 25, item 2): MTL files and
textures, glTF buffers and images, ONNX models and training records, dataset indexes (gzip inflated with a
cap), nested TOML/JSON. Each goes through the one input guard (:mod:`svrbench.bench.core.inputs`): regular
files only (a FIFO is refused, never opened, so nothing hangs), size and pixel bounds from the header
before decoding. Each case asserts its exit status and one-line message, or the InputError it raises."""

from __future__ import annotations

import base64
import gzip
import json
import os

import numpy as np
import pytest
import trimesh

from svrbench.bench.core.errors import InputError
from hostile_kit import ball, one_error, png_header
from hostile_kit import corpus_hygiene  # noqa: F401  (autouse: leftover processes, outside writes)


@pytest.fixture(autouse=True)
def _scalar_variant(monkeypatch):
    monkeypatch.setenv("SVRBENCH_MITSUBA_VARIANT", "scalar_rgb")


TET = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\nf 1/1 4/3 2/2\nf 1/1 3/2 4/3\nf 2/1 4/2 3/3\n"


def textured_obj(tmp_path, texture: str = "tex.png", mtl: str = "tex.mtl"):
    (tmp_path / "tex.obj").write_text(f"mtllib {mtl}\nusemtl m\n{TET}")
    if not os.path.lexists(tmp_path / mtl):
        (tmp_path / mtl).write_text(f"newmtl m\nKd 1 1 1\nmap_Kd {texture}\n")
    return tmp_path / "tex.obj"


def _render(capsys, tmp_path, mesh):
    return one_error(capsys, "render", mesh, "--rig", "reference", "--out", tmp_path / "o", "--size", "16", "--spp", "1")


# ---- OBJ: MTL and textures ---------------------------------------------------------------------------
@pytest.mark.parametrize("what", ["texture", "mtl"])
def test_fifo_named_by_an_obj_is_refused_not_read(tmp_path, capsys, what):
    if what == "texture":
        os.mkfifo(tmp_path / "tex.png")
    else:
        os.mkfifo(tmp_path / "tex.mtl")
    line = _render(capsys, tmp_path, textured_obj(tmp_path))
    name = "tex.png" if what == "texture" else "tex.mtl"
    assert name in line and "FIFO" in line, line
    assert not (tmp_path / "o").exists() or not list((tmp_path / "o").iterdir())


@pytest.mark.parametrize("w,h", [(9000, 9000), (100_000, 100_000), (8193 * 8193, 1)])
def test_texture_over_the_pixel_bound_is_refused_from_its_header(tmp_path, capsys, w, h):
    png_header(tmp_path / "tex.png", w, h)
    line = _render(capsys, tmp_path, textured_obj(tmp_path))
    assert "tex.png" in line and "pixel" in line, line


@pytest.mark.parametrize("kind,problem", [("dir", "is a directory"), ("loop", "symbolic link loop")])
def test_texture_that_is_not_a_regular_file_is_refused(tmp_path, capsys, kind, problem):
    if kind == "dir":
        (tmp_path / "tex.png").mkdir()
    else:
        os.symlink(tmp_path / "tex.png", tmp_path / "tex.png")
    line = _render(capsys, tmp_path, textured_obj(tmp_path))
    assert "tex.png" in line and problem in line, line


def test_evaluate_reads_no_texture(tmp_path, capsys):
    """Geometry-only reads skip materials: a FIFO texture is never looked at (exit 0)."""
    os.mkfifo(tmp_path / "tex.png")
    from hostile_kit import cli

    m = textured_obj(tmp_path)
    rc, out, err = cli(capsys, "evaluate", m, m, "--samples", "2000", "--json", "--no-align")
    assert rc == 0 and json.loads(out)["status"] == "ok", err


def test_a_good_texture_still_loads(tmp_path):
    from PIL import Image

    from svrbench.bench.core.meshio import read_scene

    Image.new("RGB", (8, 8), (200, 10, 10)).save(tmp_path / "tex.png")
    parts = read_scene(textured_obj(tmp_path))
    assert parts[0].geometry.visual.material.image.size == (8, 8)


# ---- glTF: buffers and images ------------------------------------------------------------------------
def _gltf(tmp_path, buffer_uri=None, image_uri=None) -> "os.PathLike":
    box = trimesh.creation.box()
    files = box.export(file_type="gltf")
    js = json.loads(files["model.gltf"])
    for name, data in files.items():
        if name != "model.gltf":
            (tmp_path / name).write_bytes(data)
    if buffer_uri is not None:
        js["buffers"][0]["uri"] = buffer_uri
    if image_uri is not None:
        js["images"] = [{"uri": image_uri}]
        js["textures"] = [{"source": 0}]
        js["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
        js["meshes"][0]["primitives"][0]["material"] = 0
    p = tmp_path / "m.gltf"
    p.write_text(json.dumps(js))
    return p


def test_gltf_buffer_that_is_a_fifo_is_refused(tmp_path, capsys):
    os.mkfifo(tmp_path / "evil.bin")
    p = _gltf(tmp_path, buffer_uri="evil.bin")
    line = one_error(capsys, "evaluate", p, ball(tmp_path / "g.ply"))
    assert "evil.bin" in line and "FIFO" in line


def test_gltf_image_that_is_a_fifo_is_refused(tmp_path, capsys):
    os.mkfifo(tmp_path / "img.png")
    line = _render(capsys, tmp_path, _gltf(tmp_path, image_uri="img.png"))
    assert "img.png" in line and "FIFO" in line


def test_gltf_embedded_image_over_the_bound_is_refused(tmp_path, capsys):
    png = png_header(tmp_path / "h.png", 9000, 9000).read_bytes()
    uri = "data:image/png;base64," + base64.b64encode(png).decode()
    line = _render(capsys, tmp_path, _gltf(tmp_path, image_uri=uri))
    assert "m.gltf" in line and "embedded image of 81000000 pixels" in line, line


# ---- the guard itself --------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["fifo", "device", "dir", "loop", "over"])
def test_read_input_refuses_without_blocking(tmp_path, kind):
    from svrbench.bench.core.inputs import read_input

    p = tmp_path / "x"
    if kind == "fifo":
        os.mkfifo(p)
    elif kind == "device":
        p = "/dev/zero"
    elif kind == "dir":
        p.mkdir()
    elif kind == "loop":
        os.symlink(p, p)
    else:
        p.write_bytes(b"x" * 101)
    with pytest.raises(InputError, match={"fifo": "FIFO", "device": "character device", "dir": "directory",
                                          "loop": "loop", "over": "over the 100-byte limit"}[kind]):
        read_input(p, 100)


@pytest.mark.parametrize("case", ["bomb", "truncated", "corrupt", "two-members"])
def test_gzip_is_inflated_with_a_cap(tmp_path, case):
    from svrbench.bench.core.inputs import inflate_gzip

    p = tmp_path / "x.json.gz"
    full = gzip.compress(b"0" * 3_000_000)
    p.write_bytes({"bomb": full, "truncated": gzip.compress(os.urandom(5000))[:-100], "corrupt": b"\x1f\x8b" + b"\0" * 40,
                   "two-members": gzip.compress(b"ab") + gzip.compress(b"cd")}[case])
    if case == "two-members":
        assert inflate_gzip(p) == b"abcd"
        return
    with pytest.raises(InputError, match={"bomb": "inflates to over 1000000 bytes", "truncated": "truncated",
                                          "corrupt": "cannot be inflated|truncated"}[case]):
        inflate_gzip(p, max_inflated=1_000_000)


def test_objaverse_index_gzip_bomb_is_refused(tmp_path, monkeypatch, capsys):
    from svrbench.bench.core import inputs
    from svrbench.datasets.registry import load_dataset

    monkeypatch.setattr(inputs, "MAX_INFLATED_BYTES", 1 << 20)
    (tmp_path / "glbs" / "000-000").mkdir(parents=True)
    ball(tmp_path / "glbs" / "000-000" / "u1.glb")
    (tmp_path / "object-paths.json.gz").write_bytes(gzip.compress(b" " * (4 << 20) + b"{}"))
    with pytest.raises(InputError, match="object-paths.json.gz: inflates to over 1048576 bytes"):
        load_dataset("objaverse", root=str(tmp_path)).items()


# ---- ONNX models and training records ----------------------------------------------------------------
def _onnx_spec(tmp_path, model="m.onnx", record=None, extra=""):
    rec = f'record = "{record}"\n' if record else ""
    (tmp_path / "spec.toml").write_text(f'''id = "tiny"
model = "{model}"
{rec}[input]
size = 32
{extra}
[output]
kind = "occupancy"
bounds = 0.5
threshold = 0.5
''')
    return tmp_path / "spec.toml"


def test_onnx_model_that_is_a_fifo_is_refused(tmp_path):
    from svrbench.methods.registry import get_method

    os.mkfifo(tmp_path / "m.onnx")
    with pytest.raises(InputError, match="m.onnx.*FIFO"):
        get_method("onnx", spec=str(_onnx_spec(tmp_path)))


def test_training_record_that_is_a_fifo_is_refused(tmp_path):
    from svrbench.methods.learned import spec as learned_spec
    from svrbench.methods.learned.onnx_method import OnnxMethod

    weights = os.path.join(os.path.dirname(learned_spec.__file__), "weights")
    os.symlink(os.path.join(weights, "occnet-procedural-ours.onnx"), tmp_path / "occnet-procedural-ours.onnx")
    os.mkfifo(tmp_path / "occnet-procedural-ours.json")
    (tmp_path / "spec.toml").write_text(open(os.path.join(weights, "occnet-procedural-ours.toml")).read())
    with pytest.raises(InputError, match="occnet-procedural-ours.json.*FIFO"):
        OnnxMethod(spec=str(tmp_path / "spec.toml"))


@pytest.mark.parametrize("extra,key", [("size = inf", "size"), ("size = nan", "size"), ("size = 1e300", "size")])
def test_onnx_spec_non_finite_values_are_one_line(tmp_path, extra, key):
    from svrbench.methods.learned.onnx_spec import load_spec

    p = _onnx_spec(tmp_path, extra="")
    p.write_text(p.read_text().replace("size = 32", extra))
    with pytest.raises(InputError, match=key):
        load_spec(p)


def test_onnx_spec_nan_upsample_is_one_line(tmp_path):
    from svrbench.methods.learned.onnx_spec import load_spec

    p = _onnx_spec(tmp_path)
    p.write_text(p.read_text() + "upsample = nan\n")
    with pytest.raises(InputError, match="upsample"):
        load_spec(p)


# ---- nested TOML / JSON inputs -----------------------------------------------------------------------
def test_deeply_nested_run_config_is_one_line(tmp_path, capsys):
    p = tmp_path / "run.toml"
    p.write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")
    line = one_error(capsys, "run", p)
    assert "run.toml" in line and "nested too deeply" in line


def test_deeply_nested_camera_json_is_one_line(tmp_path, capsys):
    from PIL import Image

    Image.new("RGB", (32, 32), (255, 255, 255)).save(tmp_path / "i.png")
    (tmp_path / "c.json").write_text("[" * 100_000 + "]" * 100_000)
    line = one_error(capsys, "reconstruct", "hull1v", "--image", tmp_path / "i.png", "--camera", tmp_path / "c.json",
                     "--out", tmp_path / "o")
    assert "c.json" in line and "nested too deeply" in line


def test_camera_json_declaring_a_huge_image_is_one_line(tmp_path, capsys):
    from PIL import Image

    Image.new("RGB", (32, 32), (255, 255, 255)).save(tmp_path / "i.png")
    (tmp_path / "c.json").write_text(json.dumps({"elevation": 20, "azimuth": 0, "radius": 2, "width": 10 ** 6,
                                                 "height": 10 ** 6}))
    line = one_error(capsys, "reconstruct", "hull1v", "--image", tmp_path / "i.png", "--camera", tmp_path / "c.json",
                     "--out", tmp_path / "o")
    assert "c.json" in line and "pixel" in line


# ---- the remaining stated bounds ---------------------------------------------------------------------
def test_onnx_output_grid_times_upsample_is_bounded(tmp_path, monkeypatch):
    from svrbench.methods.learned import onnx_method
    from svrbench.methods.registry import get_method

    monkeypatch.setattr(onnx_method, "MAX_GRID_SIDE", 40)  # the shipped model: 32^3 x upsample 2 = 64 a side
    m = get_method("occnet-procedural-ours")
    out = np.zeros((32, 32, 32), np.float32)
    with pytest.raises(InputError, match=r"x upsample 2 is over 40 cells a side"):
        m.mesh_model_frame(out)


def test_onnx_model_over_the_size_bound_is_refused(tmp_path, monkeypatch):
    from svrbench.bench.core import inputs
    from svrbench.methods.registry import get_method

    (tmp_path / "m.onnx").write_bytes(b"\0" * 2048)
    monkeypatch.setattr(inputs, "MAX_MODEL_BYTES", 1024)
    with pytest.raises(InputError, match="m.onnx: is 2048 bytes, over the 1024-byte limit"):
        get_method("onnx", spec=str(_onnx_spec(tmp_path)))


@pytest.mark.parametrize("size", [0, 5000, 1.5, True])
def test_onnx_segmenter_size_is_bounded(tmp_path, size):
    from svrbench.bench.cli.app.segment import make_segmenter

    (tmp_path / "seg.onnx").write_bytes(b"x")
    with pytest.raises(InputError, match="segmenter onnx size"):
        make_segmenter("onnx", path=str(tmp_path / "seg.onnx"), size=size)


def test_record_over_the_json_bound_is_a_miss_not_read(tmp_path, monkeypatch):
    from svrbench.bench.core import inputs
    from svrbench.bench.harness.store import read_json_at

    p = tmp_path / "record.json"
    p.write_text(json.dumps({"schema": 4, "pad": "x" * 5000}))
    assert read_json_at(p)["schema"] == 4
    monkeypatch.setattr(inputs, "MAX_JSON_BYTES", 1000)
    assert read_json_at(p) is None
    os.mkfifo(tmp_path / "fifo.json")
    assert read_json_at(tmp_path / "fifo.json") is None
