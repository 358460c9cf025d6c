"""The hostile-input corpus for names (issue 25, item 4): one name, one thing. Duplicate item ids are
refused at planning with the ids named (they would overwrite each other's records); two protocols that
load under one name, or a protocol file that takes a preset's name, are refused; run.json records the
file and sha256 each protocol was loaded from, and ``svrbench report`` works for protocols given by path."""

from __future__ import annotations

import json

import pytest
import trimesh

from hostile_kit import TINY_PROTOCOL, cli, one_error, records, write_run
from hostile_kit import corpus_hygiene  # noqa: F401  (autouse: leftover processes, outside writes)


@pytest.fixture(autouse=True)
def _no_variant_probe(monkeypatch):
    monkeypatch.setenv("SVRBENCH_MITSUBA_VARIANT", "scalar_rgb")


def _dataset_run(tmp_path, table: str):
    cfg, out = write_run(tmp_path, '[[methods]]\nid = "oracle"\n', items=())
    text = cfg.read_text()
    start = text.index("[dataset]")
    cfg.write_text(text[:start] + table + text[text.index("[[methods]]"):])
    return cfg, out


def test_duplicate_3d_future_model_ids_are_refused_at_planning(tmp_path, capsys):
    root = tmp_path / "3D-FUTURE-model"
    for mid in ("m1", "m2"):
        (root / mid).mkdir(parents=True)
        trimesh.creation.box().export(root / mid / "raw_model.obj")
    info = [{"model_id": m, "super-category": "Chair", "category": "chair"} for m in ("m1", "m2", "m1")]
    (root / "model_info.json").write_text(json.dumps(info))
    cfg, out = _dataset_run(tmp_path, f'[dataset]\nname = "3d-future"\npath = "{root}"\n')
    line = one_error(capsys, "run", cfg, "--quiet", "--inline")
    assert "item ids appear more than once: 'm1'" in line
    assert not (out / "records").exists()  # refused before anything ran


def test_one_omniobject3d_name_in_two_categories_is_refused(tmp_path, capsys):
    root = tmp_path / "oo3d"
    for cat in ("toy_train", "teapot"):
        scan = root / "raw_scans" / cat / "obj_001" / "Scan"
        scan.mkdir(parents=True)
        trimesh.creation.box().export(scan / "Scan.obj")
    cfg, out = _dataset_run(tmp_path, f'[dataset]\nname = "omniobject3d"\npath = "{root}"\n')
    line = one_error(capsys, "run", cfg, "--quiet", "--inline")
    assert "'obj_001'" in line and "more than once" in line


def test_two_protocol_files_with_one_name_are_refused(tmp_path, capsys):
    (tmp_path / "p").mkdir()
    for n in ("a", "b"):
        (tmp_path / "p" / f"{n}.toml").write_text(TINY_PROTOCOL.format(name="same"))
    cfg, out = write_run(tmp_path, '[[methods]]\nid = "oracle"\n',
                         protocols=[str(tmp_path / "p" / "a.toml"), str(tmp_path / "p" / "b.toml")])
    line = one_error(capsys, "run", cfg, "--quiet", "--inline")
    assert "a.toml" in line and "b.toml" in line and "'same'" in line


@pytest.mark.parametrize("with_preset", [False, True])
def test_protocol_file_taking_a_preset_name_is_refused(tmp_path, capsys, with_preset):
    (tmp_path / "p").mkdir()
    (tmp_path / "p" / "mine.toml").write_text(TINY_PROTOCOL.format(name="onet"))
    protos = (["onet"] if with_preset else []) + [str(tmp_path / "p" / "mine.toml")]
    cfg, out = write_run(tmp_path, '[[methods]]\nid = "oracle"\n', protocols=protos)
    line = one_error(capsys, "run", cfg, "--quiet", "--inline")
    assert "mine.toml" in line and "'onet'" in line


def test_run_json_records_protocol_files_and_report_works_for_a_path_protocol(tmp_path, capsys):
    from svrbench.bench.core.jsonio import file_sha256
    from svrbench.bench.eval.protocol import PROTOCOL_DIR

    cfg, out = write_run(tmp_path, '[[methods]]\nid = "oracle"\n', items=("ball",))
    tiny = tmp_path / "cfg" / "tiny.toml"
    assert cli(capsys, "run", cfg, "--quiet", "--inline")[0] == 0
    info = json.loads((out / "run.json").read_text())
    assert info["protocol_files"] == {"tiny": {"file": str(tiny.resolve()), "sha256": file_sha256(tiny)}}
    rc, _, err = cli(capsys, "report", out, "--no-renders", "--no-figures", "--no-viewer")
    assert rc == 0, err
    page = (out / "report" / "index.html").read_text()
    assert str(tiny.resolve()) in page
    tiny.write_text(tiny.read_text().replace("version = 1", "version = 2"))
    assert cli(capsys, "report", out, "--no-renders", "--no-figures", "--no-viewer")[0] == 0
    assert "file changed since the run" in (out / "report" / "index.html").read_text()
    from svrbench.bench.harness.runner import _load_protocols

    _, files = _load_protocols(["onet"])  # a preset is recorded with its own file
    assert files == {"onet": {"file": str(PROTOCOL_DIR / "onet.toml"), "sha256": file_sha256(PROTOCOL_DIR / "onet.toml")}}


def test_duplicate_ids_are_named_even_when_many(tmp_path):
    from types import SimpleNamespace

    from svrbench.bench.core.errors import InputError
    from svrbench.bench.harness.runner import _refuse_duplicate_ids

    items = [SimpleNamespace(id=f"x{i % 12}") for i in range(30)]
    with pytest.raises(InputError, match=r"12 item ids appear more than once: 'x0', 'x1', .* \.\.\."):
        _refuse_duplicate_ids(items, "folder")
    _refuse_duplicate_ids([SimpleNamespace(id="a"), SimpleNamespace(id="A")], "folder")  # case matters: distinct


def test_records_of_a_path_protocol_carry_its_name(tmp_path, capsys):
    cfg, out = write_run(tmp_path, '[[methods]]\nid = "oracle"\n', items=("ball",))
    assert cli(capsys, "run", cfg, "--quiet", "--inline")[0] == 0
    assert set(records(out)) == {("oracle", "tiny", "ball")}
