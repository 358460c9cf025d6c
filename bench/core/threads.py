"""How many CPU threads one process's own parallel loops use: KD-tree queries and OpenMP libraries.

``$SVRBENCH_THREADS`` (a positive integer) caps them; unset, they use every core (scipy's
``workers=-1``). The local executors set it in each worker to ``cores // workers`` (at least 1), with
``OMP_NUM_THREADS`` to match unless the user set that, so two workers on two cores run two threads, not
four spinning ones. Results do not depend on it (nearest-neighbour queries are exact; open3d's ICP
gives bit-equal results at 1 and 2 threads).
"""

from __future__ import annotations

import os

ENV = "SVRBENCH_THREADS"


def query_workers() -> int:
    """scipy's ``workers`` for a KD-tree query: ``$SVRBENCH_THREADS``, or -1 (all cores) when unset or bad."""
    try:
        n = int(os.environ.get(ENV, ""))
    except ValueError:
        return -1
    return n if n >= 1 else -1


def per_worker(workers: int) -> int:
    """Threads each of ``workers`` processes gets on this machine: ``cores // workers``, at least 1."""
    return max(1, (os.cpu_count() or 1) // max(1, int(workers)))


def limit(threads: int) -> None:
    """Cap this process (call before importing open3d or torch): ``$SVRBENCH_THREADS`` and
    ``OMP_NUM_THREADS``, each unless already set."""
    os.environ.setdefault(ENV, str(int(threads)))
    os.environ.setdefault("OMP_NUM_THREADS", str(int(threads)))
