"""Run folders at fsspec URLs (bench.harness.store): workers write their records to the URL, resume and
tables read them back, work files stay in a local staging folder; a plain path is unchanged."""

from __future__ import annotations

import importlib.util
import json
from dataclasses import replace

import pytest

from hostile_kit import one_error
from resume_kit import build, comparable
from svrbench.bench.core.errors import InputError
from svrbench.bench.harness.config import load_config
from svrbench.bench.harness.executors import InlineExecutor
from svrbench.bench.harness.paths import unsafe_name
from svrbench.bench.harness.pool import WorkerPool
from svrbench.bench.harness.runner import Runner
from svrbench.bench.harness.store import FsspecStore, open_store, parse_out, staging_dir

needs_fsspec = pytest.mark.skipif(importlib.util.find_spec("fsspec") is None,
                                  reason="fsspec is not installed (the optional extra svrbench[fsspec])")

N = 2 * 2  # items x (oracle, ellipsoid), one protocol


@pytest.fixture(autouse=True)
def _env(monkeypatch, tmp_path):
    monkeypatch.setenv("SVRBENCH_MITSUBA_VARIANT", "scalar_rgb")  # geometry-only protocol: nothing renders
    monkeypatch.setenv("SVRBENCH_CACHE", str(tmp_path / "cache"))  # staging folders land here


def tiny(tmp, out):
    """The resume kit's run cut to 2 items x (oracle, ellipsoid) x the tiny protocol, at ``out``."""
    cfg, _ = build(tmp, gated=False)
    c = load_config(cfg)
    return replace(c, out=parse_out(str(out)), dataset=replace(c.dataset, limit=2), protocols=c.protocols[:1])


def stored(out) -> dict:
    """(method, protocol, item) -> comparable record JSON, read through the run folder's store."""
    store = open_store(out)
    recs = {}
    for loc in store.find("records", "record.json"):
        parts = str(loc).split("/records/", 1)[1].split("/")[:3]
        recs[tuple(unsafe_name(p) for p in parts)] = comparable(json.loads(store.read_text(loc)))
    return recs


@pytest.fixture
def local_reference(tmp_path):
    s = Runner(tiny(tmp_path, tmp_path / "local"), executor=InlineExecutor(), progress=False).run()
    assert s.counts == {"ok": N}, s.counts
    return stored(tmp_path / "local")


@needs_fsspec
def test_file_url_with_the_pool_equals_a_local_run_and_resumes_from_the_url(tmp_path, local_reference):
    url = f"file://{tmp_path}/remote/run"
    cfg = tiny(tmp_path, url)
    s = Runner(cfg, executor=WorkerPool(2), progress=False).run()
    assert s.counts == {"ok": N}, s.counts
    assert stored(url) == local_reference and len(local_reference) == N
    remote = tmp_path / "remote" / "run"
    assert sorted(p.name for p in remote.iterdir()) == ["records", "run.json"]  # only the records went there
    assert not list(remote.rglob(".tmp-*"))  # every write was moved into place
    stage = staging_dir(cfg.out)
    assert (stage / "work").is_dir() and (stage / "logs").is_dir() and not (stage / "records").exists()
    assert json.loads((remote / "run.json").read_text())["finished"] is True
    # resume: one record removed at the URL is the only one computed; the others are read back
    gone = next(iter((remote / "records").rglob("record.json")))
    gone.unlink()
    s = Runner(cfg, executor=WorkerPool(2), progress=False).run()
    assert s.cached == N - 1 and s.counts == {"ok": 1}, (s.cached, s.counts)
    assert stored(url) == local_reference


@needs_fsspec
def test_memory_url_inline_and_table_reads_the_url(tmp_path, local_reference, capsys):
    from hostile_kit import cli

    url = f"memory://svrbench-test/{tmp_path.name}/run"
    cfg = tiny(tmp_path, url)
    with pytest.raises(InputError, match="one process only"):
        Runner(cfg, executor=WorkerPool(2), progress=False)  # workers could not see memory://
    s = Runner(cfg, executor=InlineExecutor(), progress=False).run()
    assert s.counts == {"ok": N} and stored(url) == local_reference
    assert Runner(cfg, executor=InlineExecutor(), progress=False).run().cached == N  # resume reads the URL
    rc, out, err = cli(capsys, "table", url, "--out", tmp_path / "tables", "--resamples", "10", "--paper", "none")
    assert rc == 0, err
    assert "ellipsoid" in out and (tmp_path / "tables" / "main.csv").is_file()
    assert "no record" not in " ".join(err)
    assert "give --out DIR" in one_error(capsys, "table", url)  # a URL needs --out: one line
    assert "svrbench report reads a local run folder" in one_error(capsys, "report", url)


@needs_fsspec
def test_a_label_cannot_leave_the_url_root_and_a_raw_key_is_refused(tmp_path):
    url = f"memory://svrbench-test/{tmp_path.name}/esc"
    store = FsspecStore(url)
    loc = store.record("../../x", "/abs", "..")
    assert loc.startswith(url + "/records/") and "/../" not in loc  # escaped components
    store.write_json(loc, {"a": 1})
    assert store.read_json(loc) == {"a": 1} and store.find("records", "record.json") == [loc]
    for bad in (f"{url}/records/../../x.json", f"{url}/../x.json", f"{url}x/record.json", "memory://other/r.json",
                f"{url}//r.json"):
        with pytest.raises(InputError, match="outside the run folder"):
            store.write_json(bad, {})
    assert not store.fs.exists(f"/svrbench-test/{tmp_path.name}/x.json")


@needs_fsspec
@pytest.mark.parametrize("out, needle", [
    ("bogus://x/run", "Protocol not known: bogus"),
    ("memory://", "needs a folder"),
    ("memory://a/../b", "needs a folder"),
])
def test_a_bad_url_is_exit_2_and_one_line(tmp_path, capsys, out, needle):
    cfg, _ = build(tmp_path, gated=False)
    line = one_error(capsys, "run", cfg, "--out", out, "--quiet")
    assert "--out" in line and needle in line, line
    text = cfg.read_text()
    cfg.write_text(text.replace(f'out = "{tmp_path / "out"}"', f'out = "{out}"'))
    line = one_error(capsys, "run", cfg, "--quiet")
    assert "run.out" in line and needle in line, line


def test_a_url_without_fsspec_names_run_out(tmp_path, capsys, monkeypatch):
    import builtins

    real = builtins.__import__

    def no_fsspec(name, *a, **k):
        if name == "fsspec" or name.startswith("fsspec."):
            raise ImportError("No module named 'fsspec'")
        return real(name, *a, **k)

    cfg, _ = build(tmp_path, gated=False)
    cfg.write_text(cfg.read_text().replace(f'out = "{tmp_path / "out"}"', 'out = "memory://x/run"'))
    monkeypatch.setattr(builtins, "__import__", no_fsspec)
    line = one_error(capsys, "run", cfg, "--quiet")
    assert "run.out" in line and "needs the optional package fsspec" in line, line


def test_a_plain_path_is_a_local_store(tmp_path):
    cfg = tiny(tmp_path, tmp_path / "plain")
    assert cfg.out == tmp_path / "plain" and open_store(cfg.out).work_dir == tmp_path / "plain"
    assert open_store(cfg.out).record("a/b", "p", "..") == tmp_path / "plain" / "records" / "a%2Fb" / "p" / "%2E." / "record.json"
