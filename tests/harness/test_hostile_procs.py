"""The hostile-input corpus, process part: nothing is left behind — timeouts kill grandchildren that
started their own session, and a killed driver takes its workers and their external commands along."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hostile_kit import PY, alive, wait_dead, write_run
from hostile_kit import corpus_hygiene  # noqa: F401  (autouse: leftover processes, outside writes)


@pytest.fixture(autouse=True)
def _no_variant_probe(monkeypatch):
    monkeypatch.setenv("SVRBENCH_MITSUBA_VARIANT", "scalar_rgb")  # geometry-only protocols never render


def _setsid_grandchild(pidfile: str) -> None:
    """A task that starts a grandchild in a session of its own, then hangs."""
    import subprocess

    subprocess.Popen([sys.executable, "-c", "import os, time; os.setsid(); "
                      f"open({pidfile!r}, 'w').write(str(os.getpid())); time.sleep(60)"])
    time.sleep(60)


def test_external_timeout_kills_a_setsid_grandchild(tmp_path):
    from svrbench.bench.core.view import View
    from svrbench.methods.base import MethodContext
    from svrbench.methods.external import ExternalMethod
    from svrbench.bench.core.errors import MethodTimeout

    pidfile = tmp_path / "grandchild.pid"
    script = ("import os, subprocess, sys, time; "
              f"p = subprocess.Popen([sys.executable, '-c', 'import os, time; os.setsid(); "
              f"open(\"{pidfile}\", \"w\").write(str(os.getpid())); time.sleep(60)']); time.sleep(60)")
    m = ExternalMethod([PY, "-c", script], id="forker", timeout_s=1.5)
    view = View(rgb=np.ones((8, 8, 3), np.float32), mask=np.ones((8, 8), bool), camera=None)
    with pytest.raises(MethodTimeout):
        m.reconstruct(view, tmp_path / "work", MethodContext())
    pid = int(pidfile.read_text())
    for _ in range(50):  # reaped by init, possibly a moment later
        try:
            with open(f"/proc/{pid}/stat") as fh:
                state = fh.read().rsplit(")", 1)[1].split()[0]
        except OSError:
            break
        if state == "Z":
            break
        time.sleep(0.05)
    else:
        os.kill(pid, 9)
        pytest.fail(f"grandchild {pid} survived the timeout")


@pytest.mark.parametrize("executor", ["process", "pool"])
def test_executor_timeout_kills_setsid_grandchildren(tmp_path, executor):
    from svrbench.bench.harness.executors import LocalProcessExecutor
    from svrbench.bench.harness.pool import WorkerPool

    make = {"process": LocalProcessExecutor, "pool": WorkerPool}[executor]
    pidfile = str(tmp_path / "gc.pid")
    out = list(make(workers=1, poll_s=0.02).run(_setsid_grandchild, [pidfile], lambda t: 3.0))
    assert out[0].status == "timeout"
    pid = int(Path(pidfile).read_text())
    if not wait_dead(pid, 5.0):
        os.kill(pid, 9)
        pytest.fail(f"grandchild {pid} survived the task's timeout")


def test_worker_and_external_die_with_a_killed_driver(tmp_path):
    """kill -9 of `svrbench run`: its worker and the worker's external command (own session) die too."""
    import signal
    import subprocess

    pidfile = tmp_path / "ext.pid"
    script = tmp_path / "sleeper.py"
    script.write_text(f"import os, time\nopen({str(pidfile)!r}, 'w').write(str(os.getpid()))\ntime.sleep(60)\n")
    methods = f'[[methods]]\nid = "sleeper"\ncommand = ["{PY}", "{script}"]\ntimeout_s = 120\n'
    cfg, out = write_run(tmp_path, methods, items=("ball",))
    log = open(tmp_path / "driver.log", "wb")
    driver = subprocess.Popen([PY, "-c", "import sys; from svrbench.bench.cli import main; sys.exit(main())",
                               "run", str(cfg), "--quiet"], stdout=log, stderr=log)
    try:
        end = time.monotonic() + 60
        while not (pidfile.exists() and pidfile.read_text()) and time.monotonic() < end and driver.poll() is None:
            time.sleep(0.05)
        assert pidfile.exists(), (tmp_path / "driver.log").read_text()[-2000:]
        ext = int(pidfile.read_text())
        driver.send_signal(signal.SIGKILL)
        driver.wait()
        assert wait_dead(ext, 10.0), f"external command {ext} outlived its driver"
    finally:
        if driver.poll() is None:
            driver.kill()
        if pidfile.exists() and pidfile.read_text() and alive(int(pidfile.read_text())):
            os.kill(int(pidfile.read_text()), 9)
