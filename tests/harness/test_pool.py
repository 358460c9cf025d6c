"""The worker pool (bench.harness.pool): workers reused across tasks, per-task isolation, a crash or
a timeout costs one outcome and the worker is replaced, nothing a task started outlives it."""

from __future__ import annotations

import functools
import os
import random
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hostile_kit import alive, wait_dead
from svrbench.bench.harness.pool import WorkerPool


def _job(t):
    if t == "exit":
        os._exit(7)  # a crash no exception handler sees: the worker dies
    if t == "hang":
        time.sleep(60)
    if t == "raise":
        raise ValueError("on purpose")
    return os.getpid()


def test_pool_reuses_workers_contains_crashes_and_replaces_workers():
    pool = WorkerPool(workers=2, poll_s=0.01)
    tasks = ["a", "b", "exit", "c", "hang", "raise", "d", "e", "f"]
    out = {o.task: o for o in pool.run(_job, tasks, lambda t: 2.0 if t == "hang" else 60.0)}
    assert out["exit"].status == "crashed" and "code 7" in out["exit"].error
    assert out["hang"].status == "timeout" and "timed out after 2 s" in out["hang"].error
    assert out["raise"].status == "crashed" and "ValueError: on purpose" in out["raise"].error
    ok = [t for t in tasks if t not in ("exit", "hang", "raise")]
    assert all(out[t].status == "done" for t in ok)
    pids = {out[t].value for t in ok}
    assert os.getpid() not in pids
    # 6 good tasks ran in at most 2 + 2 processes: the two first workers and the replacements of the
    # crashed one (tasks were still pending) and of the timed-out one (only if tasks were still pending)
    assert len(pids) <= 4 and 3 <= pool.started <= 4, (pids, pool.started)
    for p in pids:
        assert wait_dead(p, 10.0), f"worker {p} outlived the pool"


def _state(t):
    """Reports the state a task finds, then dirties it (environment, cwd, generators, sys.path, umask)."""
    seen = (os.environ.get("SVRBENCH_POOL_PROBE"), os.getcwd(), random.random(), float(np.random.rand()),
            len(sys.path), os.umask(0o077), os.getpid())
    os.environ["SVRBENCH_POOL_PROBE"] = str(t)
    os.chdir("/")
    random.random()
    np.random.rand(5)
    sys.path.append("/nonexistent")
    return seen


def test_each_task_of_a_worker_finds_the_same_state():
    out = [o.value for o in WorkerPool(workers=1, poll_s=0.01).run(_state, [1, 2, 3], lambda t: 60.0)]
    assert len({o[-1] for o in out}) == 1  # one worker ran all three
    assert out[0][0] is None and out[0][5] != 0o077
    assert len({o[:-1] for o in out}) == 1, out


def _leaves_processes(pidfile):
    """Starts a background child and a grandchild in its own session, returns without waiting."""
    subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    subprocess.Popen([sys.executable, "-c", "import os, time; os.setsid(); "
                      f"open({pidfile!r}, 'w').write(str(os.getpid())); time.sleep(60)"])
    end = time.monotonic() + 30
    while not (os.path.exists(pidfile) and Path(pidfile).read_text()) and time.monotonic() < end:
        time.sleep(0.02)
    return [c for c in _children()]


def _leave_then_look(pidfile, t):
    return _leaves_processes(pidfile) if t == 0 else _children()


def _children():
    from svrbench.bench.core.procs import descendants

    return descendants(os.getpid())


def test_what_a_task_leaves_running_is_killed_before_the_next(tmp_path):
    pidfile = str(tmp_path / "gc.pid")
    fn = functools.partial(_leave_then_look, pidfile)
    out = list(WorkerPool(workers=1, poll_s=0.01).run(fn, [0, 1], lambda t: 60.0))
    left, seen_next = out[0].value, out[1].value
    assert len(left) >= 2, left
    assert seen_next == []  # the second task found no process of the first
    for p in left + [int(Path(pidfile).read_text())]:
        if not wait_dead(p, 5.0):
            os.kill(p, 9)
            pytest.fail(f"{p} outlived its task")


def test_closing_the_run_early_kills_busy_workers():
    gen = WorkerPool(workers=2, poll_s=0.01).run(_job, ["a", "hang", "hang"], lambda t: 60.0)
    first = next(gen)
    assert first.status == "done"
    gen.close()  # the driver stops consuming (an exception, ^C): busy workers die
    assert wait_dead(first.value, 10.0)
    assert not alive(first.value)


def _env(t):
    return os.environ.get("SVRBENCH_POOL_PROBE")


def test_tasks_see_the_drivers_current_svrbench_environment(monkeypatch):
    assert [o.value for o in WorkerPool(1).run(_env, [0], lambda t: 60.0)] == [None]  # forkserver now running
    monkeypatch.setenv("SVRBENCH_POOL_PROBE", "set after the forkserver started")
    assert [o.value for o in WorkerPool(1).run(_env, [0], lambda t: 60.0)] == ["set after the forkserver started"]
