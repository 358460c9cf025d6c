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
