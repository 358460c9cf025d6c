"""The hostile-input corpus (issue 13): each case has its expected outcome — exit 2 and exactly one
stderr line for the CLI, or a per-item status and message inside a run that goes on — and nothing is
written outside the run folder (every test snapshots its tmp dir)."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from svrbench.bench.core.errors import InputError
from hostile_kit import PY, TINY_PROTOCOL, ball, cli, one_error, outside, png_header, records, snapshot, write_run
from hostile_kit import corpus_hygiene  # noqa: F401  (autouse: leftover processes, outside writes)


@pytest.fixture(autouse=True)
def _no_variant_probe(monkeypatch):
    monkeypatch.setenv("SVRBENCH_MITSUBA_VARIANT", "scalar_rgb")  # geometry-only protocols never render


# ---- safe names and confinement ---------------------------------------------------------------------
@pytest.mark.parametrize("name", ["oracle", ".", "..", "../../x", "/abs/label", "a/b", "%2E", "é ü\nline", "-rf"])
def test_safe_name_is_one_reversible_component(name):
    from svrbench.bench.harness.paths import safe_name, unsafe_name

    s = safe_name(name)
    assert "/" not in s and s not in (".", "..") and not s.startswith(".") and unsafe_name(s) == name
    assert safe_name("x" * 400) != safe_name("x" * 401) and len(safe_name("x" * 400)) <= 200
    with pytest.raises(InputError):
        safe_name("")


def test_record_path_is_confined(tmp_path):
    from svrbench.bench.harness.paths import confine
    from svrbench.bench.harness.records import record_path

    p = record_path(tmp_path, "../../x", "/etc", "..")
    assert tmp_path in p.resolve().parents and len(p.relative_to(tmp_path).parts) == 5
    (tmp_path / "records").mkdir()
    os.symlink(tmp_path.parent, tmp_path / "records" / "m")  # a symlink inside the run folder pointing out
    with pytest.raises(InputError, match="outside the run folder"):
        record_path(tmp_path, "m", "p", "i")
    with pytest.raises(InputError, match="outside the run folder"):
        confine(tmp_path, tmp_path / ".." / "x")


# ---- inside a run: names, items, inputs -------------------------------------------------------------
def test_hostile_labels_and_protocol_name_stay_inside_the_run(tmp_path, capsys):
    evil = tmp_path / "cfg" / "evil.toml"
    (tmp_path / "cfg").mkdir()
    evil.write_text(TINY_PROTOCOL.format(name="../../.."))
    absolute = tmp_path / "abs_label"
    methods = f"""
[[methods]]
id = "oracle"
label = "../../x"
[[methods]]
id = "oracle"
label = "{absolute}"
[[methods]]
id = "oracle"
label = "a/b"
"""
    cfg, out = write_run(tmp_path, methods, protocols=[str(evil)], items=("ball",))
    before = snapshot(tmp_path)
    rc, _, _ = cli(capsys, "run", cfg, "--quiet", "--inline")
    assert rc == 0
    assert not outside(before, snapshot(tmp_path), "a/b/out") and not absolute.exists()
    recs = records(out)
    assert set(recs) == {(lab, "../../..", "ball") for lab in ("../../x", str(absolute), "a/b")}
    assert all(r["status"] == "ok" and r["method"]["label"] == k[0] for k, r in recs.items())
    assert {p.name for p in (out / "work").iterdir()} == {"%2E.%2F..%2Fx", "a%2Fb", "%2F" + str(absolute)[1:].replace("/", "%2F")}


def test_item_ids_dot_and_dotdot_never_share_a_work_dir(tmp_path, capsys):
    methods = '[[methods]]\nid = "oracle"\n[[methods]]\nid = "ellipsoid"\n'
    cfg, out = write_run(tmp_path, methods, items=())
    ball(tmp_path / "meshes" / "..obj")   # item id "."
    ball(tmp_path / "meshes" / "...obj")  # item id ".."
    before = snapshot(tmp_path)
    assert cli(capsys, "run", cfg, "--quiet", "--inline")[0] == 0
    assert not outside(before, snapshot(tmp_path), "a/b/out")
    recs = records(out)
    assert set(recs) == {(m, "tiny", i) for m in ("oracle", "ellipsoid") for i in (".", "..")}
    assert all(r["status"] == "ok" for r in recs.values())
    meshes = {r["hashes"]["output"] for r in recs.values()}
    assert len(meshes) == 4  # four distinct outputs: no two cells shared a mesh file
    assert sorted(p.name for p in (out / "work" / "oracle").iterdir()) == ["%2E", "%2E."]


def test_fifo_image_fails_its_item_without_hanging(tmp_path, capsys):
    cfg, out = write_run(tmp_path, '[[methods]]\nid = "oracle"\n')
    os.mkfifo(tmp_path / "meshes" / "ball.png")
    os.mkfifo(tmp_path / "meshes" / "brick_mask.png")  # a mask without its image is never read
    before = snapshot(tmp_path)
    assert cli(capsys, "run", cfg, "--quiet")[0] == 0  # the real executor
    assert not outside(before, snapshot(tmp_path), "a/b/out")
    recs = records(out)
    bad = recs[("oracle", "tiny", "ball")]
    assert bad["status"] == "failed" and "ball.png" in bad["error"] and "FIFO" in bad["error"]
    assert recs[("oracle", "tiny", "brick")]["status"] == "ok"


@pytest.mark.parametrize("sidecar", ["fifo", "not-json", "deep", "huge-camera", "bad-camera"])
def test_bad_camera_sidecar_fails_its_item_alone(tmp_path, capsys, sidecar):
    cfg, out = write_run(tmp_path, '[[methods]]\nid = "oracle"\n')
    side = tmp_path / "meshes" / "ball.json"
    if sidecar == "fifo":
        os.mkfifo(side)
    else:
        side.write_text({"not-json": "{oops", "deep": "[" * 100_000 + "]" * 100_000,
                         "huge-camera": json.dumps({"elevation": 20, "azimuth": 0, "radius": 2, "width": 10 ** 6,
                                                    "height": 10 ** 6}),
                         "bad-camera": json.dumps({"elevation": "high", "azimuth": 0, "radius": 2})}[sidecar])
    assert cli(capsys, "run", cfg, "--quiet", "--inline")[0] == 0  # the README: an item's bad files fail it alone
    recs = records(out)
    bad = recs[("oracle", "tiny", "ball")]
    assert bad["status"] == "failed" and "ball.json" in bad["error"], bad["error"]
    assert {"fifo": "FIFO", "not-json": "cannot be read as JSON", "deep": "nested too deeply",
            "huge-camera": "over the 67108864-pixel limit", "bad-camera": "bad camera value"}[sidecar] in bad["error"]
    assert recs[("oracle", "tiny", "brick")]["status"] == "ok"


@pytest.mark.parametrize("kind", ["fifo", "broken"])
def test_special_mesh_file_in_a_folder_dataset_fails_its_item_alone(tmp_path, capsys, kind):
    cfg, out = write_run(tmp_path, '[[methods]]\nid = "oracle"\n')
    p = tmp_path / "meshes" / "odd.obj"
    os.mkfifo(p) if kind == "fifo" else os.symlink(tmp_path / "nowhere.obj", p)
    assert cli(capsys, "run", cfg, "--quiet", "--inline")[0] == 0
    recs = records(out)
    bad = recs[("oracle", "tiny", "odd")]
    assert bad["status"] == "failed" and "odd.obj" in bad["error"]
    assert ("FIFO" if kind == "fifo" else "broken symbolic link") in bad["error"]
    assert recs[("oracle", "tiny", "ball")]["status"] == "ok"


def test_huge_header_image_and_1e300_gt_fail_their_items(tmp_path, capsys):
    cfg, out = write_run(tmp_path, '[[methods]]\nid = "oracle"\n', items=("ball", "brick", "far"))
    png_header(tmp_path / "meshes" / "ball.png", 100_000, 100_000)
    (tmp_path / "meshes" / "far.ply").unlink()
    ball(tmp_path / "meshes" / "far.obj", scale=1e300)
    assert cli(capsys, "run", cfg, "--quiet", "--inline")[0] == 0
    recs = records(out)
    assert recs[("oracle", "tiny", "ball")]["status"] == "failed"
    assert "ball.png" in recs[("oracle", "tiny", "ball")]["error"]
    assert "pixel" in recs[("oracle", "tiny", "ball")]["error"]
    far = recs[("oracle", "tiny", "far")]
    assert far["status"] == "failed" and "magnitude" in far["error"] and "empty" not in far["error"]
    assert recs[("oracle", "tiny", "brick")]["status"] == "ok"


def test_unreadable_gt_fails_only_its_item(tmp_path, capsys):
    cfg, out = write_run(tmp_path, '[[methods]]\nid = "oracle"\n', items=("ball", "brick"))
    (tmp_path / "meshes" / "ball.ply").write_bytes(b"ply\nformat garbage\n\0\0\0")
    assert cli(capsys, "run", cfg, "--quiet", "--inline")[0] == 0
    recs = records(out)
    assert recs[("oracle", "tiny", "ball")]["status"] == "failed" and "ball.ply" in recs[("oracle", "tiny", "ball")]["error"]
    assert recs[("oracle", "tiny", "brick")]["status"] == "ok"


def test_record_path_that_is_a_directory_does_not_abort_a_rerun(tmp_path, capsys):
    cfg, out = write_run(tmp_path, '[[methods]]\nid = "oracle"\n')
    assert cli(capsys, "run", cfg, "--quiet", "--inline")[0] == 0
    blocked = out / "records" / "oracle" / "tiny" / "ball" / "record.json"
    blocked.unlink()
    blocked.mkdir()
    (out / "records" / "oracle" / "tiny" / "brick" / "record.json").unlink()
    rc, stdout, err = cli(capsys, "run", cfg, "--quiet", "--inline")
    assert rc == 0 and "1 records could not be written" in stdout and any(str(blocked) in e for e in err)
    assert (out / "records" / "oracle" / "tiny" / "brick" / "record.json").is_file()  # the rest went on
    assert json.loads((out / "run.json").read_text())["summary"]["unwritten"]


def test_second_concurrent_run_is_refused(tmp_path, capsys):
    from svrbench.bench.harness.paths import RunLock

    cfg, out = write_run(tmp_path, '[[methods]]\nid = "oracle"\n')
    with RunLock(out):
        line = one_error(capsys, "run", cfg, "--quiet", "--inline")
    assert "another svrbench run" in line and str(out) in line
    assert not (out / "records").exists()
    assert cli(capsys, "run", cfg, "--quiet", "--inline")[0] == 0  # released: the run goes on


# ---- external methods: confinement, no data loss, process hygiene -----------------------------------
def test_external_out_outside_the_work_dir_deletes_nothing(tmp_path, capsys):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    write = "import sys; open(sys.argv[1], 'w').write('x')"
    methods = f"""
[[methods]]
id = "dotdot"
command = ["{PY}", "-c", "{write}", "{{out}}"]
out = "{{workdir}}/../../../../../victim.txt"
"""
    cfg, out = write_run(tmp_path, methods, items=("ball",))
    before = snapshot(tmp_path)
    assert cli(capsys, "run", cfg, "--quiet", "--inline")[0] == 0
    assert victim.read_text() == "precious"
    assert not outside(before, snapshot(tmp_path), "a/b/out")
    r = records(out)[("dotdot", "tiny", "ball")]
    assert r["status"] == "failed" and "outside the work dir" in r["error"]


def test_external_absolute_out_is_a_config_error(tmp_path, capsys):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    methods = f'[[methods]]\nid = "abs"\ncommand = ["true"]\nout = "{victim}"\n'
    cfg, out = write_run(tmp_path, methods, items=("ball",))
    line = one_error(capsys, "run", cfg, "--quiet", "--inline")
    assert "methods[0]" in line and "work dir" in line
    assert victim.read_text() == "precious" and not out.exists()


# ---- config validation ------------------------------------------------------------------------------
@pytest.mark.parametrize("run,dataset,method,key", [
    ("", "limit = -1", "", "dataset.limit"),
    ("timeout_s = nan", "", "", "run.timeout_s"),
    ("timeout_s = inf", "", "", "run.timeout_s"),
    ("workers = 0", "", "", "run.workers"),
    ("seed = -3", "", "", "run.seed"),
    ("", "", "timeout_s = -1", "methods[0].timeout_s"),
    ("", "", 'label = ""', "methods[0].label"),
])
def test_config_values_are_range_checked(tmp_path, capsys, run, dataset, method, key):
    cfg, out = write_run(tmp_path, f'[[methods]]\nid = "oracle"\n{method}\n', run=run, dataset=dataset, items=("ball",))
    line = one_error(capsys, "run", cfg, "--quiet", "--inline")
    assert "run.toml" in line and key in line, line
    assert not out.exists()


def test_workers_flag_is_bounded(tmp_path, capsys):
    cfg, _ = write_run(tmp_path, '[[methods]]\nid = "oracle"\n', items=("ball",))
    assert "--workers" in one_error(capsys, "run", cfg, "--workers", "0")


# ---- more config and input cases ------------------------------------------------------------------
@pytest.mark.parametrize("entry,problem", [
    ('out = "mesh.glb"\ncwd = "/tmp"', "work dir"),                # relative out against a cwd outside it
    ('out = "/tmp/mesh.glb"', "work dir"),                         # absolute out
    ('label = "tab\\there"', "control characters"),
])
def test_external_entries_are_refused_at_load(tmp_path, capsys, entry, problem):
    cfg, out = write_run(tmp_path, f'[[methods]]\nid = "x"\ncommand = ["true"]\n{entry}\n', items=("ball",))
    line = one_error(capsys, "run", cfg, "--quiet", "--inline")
    assert "methods[0]" in line and problem in line, line
    assert not out.exists()


def test_external_cwd_outside_the_work_dir_is_never_created(tmp_path, capsys):
    elsewhere = tmp_path / "not_here"
    methods = f'[[methods]]\nid = "x"\ncommand = ["true"]\ncwd = "{elsewhere}"\n'
    cfg, out = write_run(tmp_path, methods, items=("ball",))
    assert cli(capsys, "run", cfg, "--quiet", "--inline")[0] == 0
    r = records(out)[("x", "tiny", "ball")]
    assert r["status"] == "failed" and "not an existing folder" in r["error"] and not elsewhere.exists()


def test_duplicate_protocols_are_refused(tmp_path, capsys):
    cfg, _ = write_run(tmp_path, '[[methods]]\nid = "oracle"\n', protocols=["onet", "onet"], items=("ball",))
    assert "protocols.names" in one_error(capsys, "run", cfg, "--quiet", "--inline")


def test_external_out_through_a_symlink_out_of_the_work_dir_deletes_nothing(tmp_path):
    from svrbench.bench.core.view import View
    from svrbench.methods.base import MethodContext
    from svrbench.methods.external import ExternalMethod

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "mesh.glb").write_text("precious")
    work = tmp_path / "work"
    work.mkdir()
    os.symlink(elsewhere, work / "link")
    m = ExternalMethod(["true"], id="linky", out="{workdir}/link/mesh.glb")
    view = View(rgb=np.ones((8, 8, 3), np.float32), mask=np.ones((8, 8), bool), camera=None)
    with pytest.raises(InputError, match="outside the work dir"):
        m.reconstruct(view, work, MethodContext())
    assert (elsewhere / "mesh.glb").read_text() == "precious"


@pytest.mark.parametrize("kind", ["fifo", "dir"])
def test_run_config_that_is_not_a_regular_file(tmp_path, capsys, kind):
    cfg = tmp_path / "run.toml"
    os.mkfifo(cfg) if kind == "fifo" else cfg.mkdir()
    line = one_error(capsys, "run", cfg)
    assert "run.toml" in line and ("FIFO" in line if kind == "fifo" else "directory" in line)


def test_fifo_record_in_the_run_folder_is_recomputed_not_read(tmp_path, capsys):
    cfg, out = write_run(tmp_path, '[[methods]]\nid = "oracle"\n', items=("ball",))
    rec = out / "records" / "oracle" / "tiny" / "ball" / "record.json"
    rec.parent.mkdir(parents=True)
    os.mkfifo(rec)
    assert cli(capsys, "run", cfg, "--quiet", "--inline")[0] == 0  # planned as missing, never opened
    assert rec.is_file() and json.loads(rec.read_text())["status"] == "ok"  # the atomic write replaced it
