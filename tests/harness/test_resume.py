"""Determinism and kill-and-resume: records byte-identical (timings aside) across runs, worker counts and
executors; after ``kill -9`` of the driver, of a worker, or of the driver's whole process group mid-run,
nothing is left running and a re-run computes only what is missing and equals an uninterrupted run."""

from __future__ import annotations

import os
import signal

import pytest

from hostile_kit import wait_dead
from resume_kit import ITEMS, build, comparable_run, open_gates, pid_of, start_driver, stat_records, wait_for
from svrbench.bench.harness.config import load_config
from svrbench.bench.harness.executors import LocalProcessExecutor
from svrbench.bench.harness.pool import WorkerPool
from svrbench.bench.harness.runner import TRANSIENT, Runner

N_RECORDS = len(ITEMS) * 3 * 2  # items x (oracle, ellipsoid, gated) x (tiny, tiny_aligned)


@pytest.fixture(autouse=True)
def _no_variant_probe(monkeypatch):
    monkeypatch.setenv("SVRBENCH_MITSUBA_VARIANT", "scalar_rgb")  # geometry-only protocols never render


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    return tmp_path_factory.mktemp("resume")


def run(root, name, workers=1, executor=None, **kw):
    cfg, out = build(root, workers=workers, out_name=name)
    open_gates(out)
    s = Runner(load_config(cfg), executor=executor, progress=False, **kw).run()
    return s, out


@pytest.fixture(scope="module")
def reference(root):
    s, out = run(root, "reference", workers=1)
    assert s.counts == {"ok": N_RECORDS}, s.counts
    recs = comparable_run(out)
    assert len(recs) == N_RECORDS
    return recs


def test_records_identical_across_runs_worker_counts_and_executors(root, reference):
    s, out = run(root, "pool2", workers=2, executor=WorkerPool(2))
    assert s.counts == {"ok": N_RECORDS}
    assert comparable_run(out) == reference  # a second run, with 2 workers
    s, out = run(root, "process2", workers=2, executor=LocalProcessExecutor(2))
    assert comparable_run(out) == reference  # the fresh-process executor
    s, _ = run(root, "process2", workers=2)
    assert s.cached == N_RECORDS and not s.counts  # and a re-run computes nothing


def _resume(root, name, before: dict, reference: dict) -> None:
    """Re-run ``name`` with every gate open: the records present before are untouched, every other one
    is computed, and the whole equals the uninterrupted reference run."""
    cfg, out = build(root, workers=2, out_name=name)
    open_gates(out)
    kept = {k: v for k, v in before.items()}
    s = Runner(load_config(cfg), progress=False).run()
    assert s.cached == len(kept) and sum(s.counts.values()) == N_RECORDS - len(kept), (s.cached, s.counts)
    after = stat_records(out)
    assert all(after[k] == v for k, v in kept.items())  # not rewritten: same bytes, same mtime
    assert comparable_run(out) == reference


def _ok_records(out) -> dict:
    import json

    return {k: v for k, v in stat_records(out).items() if json.loads(v[1])["status"] == "ok"}


@pytest.mark.parametrize("what", ["driver", "group"])
def test_kill_9_of_the_driver_or_its_process_group_then_resume(root, reference, what):
    """Two workers, both blocked in the gated method (on ball and ball2): SIGKILL the driver (or its
    whole process group, as ^\\ of a shell job would); workers and external commands die; a re-run
    computes what is missing."""
    name = f"kill_{what}"
    cfg, out = build(root, workers=2, out_name=name)
    log = root / f"{name}.log"
    driver = start_driver(cfg, "--quiet", log=log)
    try:
        pids = wait_for(lambda: (pid_of(out, "ball"), pid_of(out, "ball2")) if pid_of(out, "ball") and pid_of(out, "ball2")
                        else None, 120, "both workers in the gated method", driver, log)
        before = stat_records(out)
        assert 0 < len(before) < N_RECORDS
        if what == "group":
            os.killpg(driver.pid, signal.SIGKILL)
        else:
            driver.send_signal(signal.SIGKILL)
        driver.wait()
        for ext, worker in pids:
            assert wait_dead(worker, 10.0), f"worker {worker} outlived the killed driver"
            assert wait_dead(ext, 10.0), f"external command {ext} outlived the killed driver"
    finally:
        if driver.poll() is None:
            driver.kill()
    assert all(not p.name.startswith(".") for p in (out / "records").rglob("*") if p.is_file())  # no temp files
    _resume(root, name, before, reference)


def test_kill_9_of_a_worker_costs_its_task_and_a_rerun_recomputes_it(root, reference):
    """SIGKILL of the worker running gated/ball: that task's records are "failed" (naming the signal)
    and marked transient, the pool replaces the worker, the run finishes; a re-run recomputes only them."""
    import json

    name = "kill_worker"
    cfg, out = build(root, workers=1, out_name=name)
    log = root / f"{name}.log"
    driver = start_driver(cfg, "--quiet", log=log)
    try:
        ext, worker = wait_for(lambda: pid_of(out, "ball"), 120, "the gated method on ball", driver, log)
        os.kill(worker, signal.SIGKILL)
        assert wait_dead(ext, 10.0), "the external command outlived its killed worker"
        open_gates(out)
        assert driver.wait(120) == 0, log.read_text()[-3000:]
    finally:
        if driver.poll() is None:
            driver.kill()
    recs = {k: json.loads(v[1]) for k, v in stat_records(out).items()}
    assert len(recs) == N_RECORDS
    killed = {k: r for k, r in recs.items() if r["status"] != "ok"}
    assert sorted(k.split("/")[1:4:2] for k in killed) == [["gated", "ball"], ["gated", "ball"]], sorted(killed)
    for r in killed.values():
        assert r["status"] == "failed" and "SIGKILL" in r["error"] and TRANSIENT in r["notes"]
    _resume(root, name, _ok_records(out), reference)
