"""The hostile-input corpus for the one-line promise (issue 25, items 5 and 9): the CLI's handler around
every command turns each error class svrbench raises (and an OSError, input nested too deeply) into one
stderr line with its exit status; control characters in names are escaped; dataset options of the
wrong type name their key; ``~`` in ``dataset.path`` and ``run.out`` is the home folder."""

from __future__ import annotations

import os

import pytest

from svrbench.bench.core.errors import InputError, MethodFailed, RequirementsMissing, WeightsUnavailable
from hostile_kit import ball, cli, one_error, records, write_run
from hostile_kit import corpus_hygiene  # noqa: F401  (autouse: leftover processes, outside writes)


@pytest.fixture(autouse=True)
def _no_variant_probe(monkeypatch):
    monkeypatch.setenv("SVRBENCH_MITSUBA_VARIANT", "scalar_rgb")


@pytest.mark.parametrize("dataset,options,key", [
    ("pix3d", '{categories = "chair"}', "options.categories"),
    ("omniobject3d", '{view = "front"}', "options.view"),
    ("objaverse", '{uids = "abc"}', "options.uids"),
    ("3d-future", '{model_ids = 5}', "options.model_ids"),
    ("gso", '{ids = {a = 1}}', "options.ids"),
    ("folder", '{seed = true}', "seed"),
])
def test_dataset_options_of_the_wrong_type_are_one_line(tmp_path, capsys, dataset, options, key):
    cfg, _ = write_run(tmp_path, '[[methods]]\nid = "oracle"\n')
    text = cfg.read_text().replace('name = "folder"', f'name = "{dataset}"')
    cfg.write_text(text.replace("[[methods]]", f"options = {options}\n[[methods]]", 1))
    line = one_error(capsys, "run", cfg, "--quiet", "--inline")
    assert key in line and "must be" in line, line


def test_control_characters_in_a_path_are_escaped(tmp_path, capsys):
    bad = tmp_path / "evil\x1b[2Jname.ply"
    line = one_error(capsys, "evaluate", bad, ball(tmp_path / "g.ply"))
    assert "\x1b" not in line and "\\x1b[2Jname.ply" in line and "file not found" in line


@pytest.mark.parametrize("exc,rc,text", [
    (MethodFailed("the method\nbroke"), 1, "MethodFailed: the method broke"),
    (WeightsUnavailable("/w/x.pth"), 1, "WeightsUnavailable: missing weights file /w/x.pth"),
    (RequirementsMissing("no checkout"), 1, "RequirementsMissing: no checkout"),
    (RecursionError("maximum recursion depth exceeded"), 2, "input nested too deeply"),
    (FileNotFoundError(2, "No such file or directory", "/some/where.ply"), 2, "/some/where.ply: No such file"),
    (IsADirectoryError(21, "Is a directory", "/some/dir"), 2, "/some/dir: Is a directory"),
    (InputError("x.toml: key", "bad\x07value"), 2, "x.toml: key: bad\\x07value"),
])
def test_every_error_class_is_one_line_with_its_status(capsys, monkeypatch, exc, rc, text):
    from svrbench.bench.cli import protocols as cmd

    def boom(args):
        raise exc

    monkeypatch.setattr(cmd, "run", boom)
    got, _, err = cli(capsys, "protocols")
    assert got == rc and len(err) == 1 and err[0].startswith("svrbench protocols: ") and text in err[0], err


def test_tilde_in_dataset_path_and_run_out_is_home(tmp_path, capsys, monkeypatch):
    home = tmp_path / "home"
    (home / "meshes").mkdir(parents=True)
    ball(home / "meshes" / "ball.ply")
    monkeypatch.setenv("HOME", str(home))
    cfg, _ = write_run(tmp_path, '[[methods]]\nid = "oracle"\n', items=())
    text = cfg.read_text()
    text = text.replace(f'path = "{tmp_path / "meshes"}"', 'path = "~/meshes"')
    text = text.replace(f'out = "{tmp_path / "a" / "b" / "out"}"', 'out = "~/runs/r"')
    cfg.write_text(text)
    assert cli(capsys, "run", cfg, "--quiet", "--inline")[0] == 0
    assert records(home / "runs" / "r")[("oracle", "tiny", "ball")]["status"] == "ok"
    assert not (tmp_path / "cfg" / "~").exists() and not os.path.exists("~")


def test_app_metrics_nan_and_inf_are_text():
    from svrbench.bench.cli.app.engine import _metric_json

    assert [_metric_json(v) for v in (None, float("nan"), float("inf"), -float("inf"), 1.5)] == \
        ["null", "nan", "inf", "-inf", 1.5]


def test_names_that_are_not_utf8_or_carry_control_characters_run(tmp_path, capsys):
    cfg, out = write_run(tmp_path, '[[methods]]\nid = "oracle"\n', items=("ball",))
    ball(tmp_path / "meshes" / os.fsdecode(b"caf\xe9.ply"))  # a Latin-1 file name: not UTF-8
    ball(tmp_path / "meshes" / "esc\x1b[31mred.ply")
    ball(tmp_path / "meshes" / "new\nline.ply")
    rc, _, err = cli(capsys, "run", cfg, "--inline")  # with progress lines
    assert rc == 0
    recs = records(out)
    assert {k[2] for k in recs} == {"ball", "caf\\xe9", "esc\x1b[31mred", "new\nline"}
    assert all(r["status"] == "ok" for r in recs.values()), {k: r.get("error") for k, r in recs.items()}
    printed = "\n".join(err)
    assert "\x1b" not in printed and "esc\\x1b[31mred" in printed and "new line" in printed


def test_html_in_a_label_is_text_in_main_md(tmp_path, capsys):
    cfg, out = write_run(tmp_path, '[[methods]]\nid = "oracle"\nlabel = "<img src=x onerror=alert(1)>|x"\n',
                         items=("ball",))
    assert cli(capsys, "run", cfg, "--quiet", "--inline")[0] == 0
    assert cli(capsys, "table", out, "--paper", "none")[0] == 0
    md = (out / "tables" / "main.md").read_text()
    assert "<img" not in md and "&lt;img src=x onerror=alert(1)&gt;\\|x" in md


def test_nan_and_reasonless_null_metrics_read_as_such():
    from svrbench.reports.run import Row
    from svrbench.reports.site import value_text

    import dataclasses

    fields = {f.name for f in dataclasses.fields(Row)}
    base = {k: None for k in fields}
    base.update(method="m", item="i", protocol="p", status="ok", skipped={},
                metrics={"chamfer_l1": float("nan"), "fscore@0.05": None})
    row = Row(**{k: v for k, v in base.items() if k in fields})
    assert value_text(row, "chamfer_l1") == "nan"
    assert value_text(row, "fscore@0.05") == "null (no reason given)"
