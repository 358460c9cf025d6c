"""The Ray executor on a real local Ray cluster (127.0.0.1, 2 CPUs, no dashboard): records identical to
the local pool's, per-method resource requests reach Ray, a timeout or a crash costs one outcome."""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass, field

import pytest

ray = pytest.importorskip("ray", reason="Ray is not installed (the optional extra `ray`)")

from resume_kit import build, comparable_run, open_gates  # noqa: E402
from svrbench.bench.harness.config import load_config  # noqa: E402
from svrbench.bench.harness.rayexec import RayExecutor, ray_options  # noqa: E402
from svrbench.bench.harness.runner import Runner  # noqa: E402


@pytest.fixture(scope="module")
def cluster():
    ray.init(num_cpus=2, include_dashboard=False, _node_ip_address="127.0.0.1", logging_level="ERROR",
             log_to_driver=False)
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # this test module is not importable there
    try:
        yield
    finally:
        ray.shutdown()


@pytest.fixture(autouse=True)
def _no_variant_probe(monkeypatch):
    monkeypatch.setenv("SVRBENCH_MITSUBA_VARIANT", "scalar_rgb")


@dataclass
class T:
    name: str
    resources: dict = field(default_factory=dict)


def _job(t: T):
    if t.name == "exit":
        os._exit(7)
    if t.name == "hang":
        time.sleep(60)
    if t.name == "raise":
        raise ValueError("on purpose")
    return dict(ray.get_runtime_context().get_assigned_resources()), os.environ.get("SVRBENCH_MITSUBA_VARIANT")


def test_ray_options_from_method_resources():
    assert ray_options({}) == {"num_cpus": 1.0, "num_gpus": 0.0}
    assert ray_options({"gpu": 1, "ram_gb": 2, "cpu": 4}) == {"num_cpus": 4.0, "num_gpus": 1.0, "memory": 2 * 2**30}
    assert "memory" not in ray_options({"ram_gb": 0})


def test_ray_resources_timeout_and_crash(cluster):
    tasks = [T("a", {"cpu": 2, "ram_gb": 0.25}), T("b"), T("hang"), T("exit"), T("raise")]
    out = {o.task.name: o for o in RayExecutor(2, poll_s=0.02).run(_job, tasks, lambda t: 8.0 if t.name == "hang" else 120.0)}
    assigned, variant = out["a"].value
    assert assigned["CPU"] == 2.0 and variant == "scalar_rgb"  # the request reached Ray; the driver's env too
    assert out["b"].value[0]["CPU"] == 1.0
    assert out["hang"].status == "timeout" and "timed out after 8 s" in out["hang"].error
    assert out["exit"].status == "crashed" and "died" in out["exit"].error
    assert out["raise"].status == "crashed" and "on purpose" in out["raise"].error


def test_ray_and_local_pool_give_identical_records(cluster, tmp_path):
    cfg, out = build(tmp_path, workers=2, out_name="local")
    open_gates(out)
    s = Runner(load_config(cfg), progress=False).run()
    assert s.counts == {"ok": 24}
    cfg_r, out_r = build(tmp_path, workers=2, out_name="ray")
    open_gates(out_r)
    s = Runner(load_config(cfg_r), executor=RayExecutor(2), progress=False).run()
    assert s.counts == {"ok": 24}, s.counts
    assert comparable_run(out_r) == comparable_run(out)


def test_cli_executor_ray_and_address_checks(cluster, tmp_path, capsys):
    from hostile_kit import cli, one_error

    cfg, out = build(tmp_path, workers=2, out_name="cli", gated=False)
    rc, stdout, _ = cli(capsys, "run", cfg, "--executor", "ray", "--quiet")
    assert rc == 0 and "16 records planned, 0 cached, computed: ok 16" in stdout, stdout
    rc, stdout, _ = cli(capsys, "run", cfg, "--executor", "ray", "--quiet")
    assert rc == 0 and "16 cached" in stdout
    assert "only the ray executor takes an address" in one_error(capsys, "run", cfg, "--address", "127.0.0.1:1")
