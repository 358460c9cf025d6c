"""Executors by name, for ``svrbench run --executor``: ``pool`` (the default), ``process``, ``inline``, ``ray``."""

from __future__ import annotations

from svrbench.bench.core.errors import InputError

EXECUTORS = ("pool", "process", "inline", "ray")


def make_executor(name: str, workers: int, address: str | None = None):
    """The executor ``name``: ``pool`` (long-lived workers, :class:`~svrbench.bench.harness.pool.WorkerPool`;
    the default), ``process`` (one fresh process per task), ``inline`` (this process, no timeouts) or
    ``ray`` (:class:`~svrbench.bench.harness.rayexec.RayExecutor`, on the cluster at ``address``)."""
    if address is not None and name != "ray":
        raise InputError("--address", f"only the ray executor takes an address (executor is {name!r})")
    if name == "pool":
        from svrbench.bench.harness.pool import WorkerPool

        return WorkerPool(workers)
    if name == "process":
        from svrbench.bench.harness.executors import LocalProcessExecutor

        return LocalProcessExecutor(workers)
    if name == "inline":
        from svrbench.bench.harness.executors import InlineExecutor

        return InlineExecutor()
    if name == "ray":
        from svrbench.bench.harness.rayexec import RayExecutor

        return RayExecutor(workers, address=address)
    raise InputError("--executor", f"unknown executor {name!r}; use one of {', '.join(EXECUTORS)}")
