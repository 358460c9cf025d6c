"""How many CPU threads one process's own parallel loops use (OpenMP libraries: open3d's ICP, torch).

The local executors set ``OMP_NUM_THREADS`` in each worker to ``cores // workers`` (at least 1) unless the
user set it, so two workers on two cores run two threads, not four spinning ones.
Results do not depend on it (open3d's ICP gives bit-equal results at 1 and 2 threads; nearest-neighbour
queries are exact). Not capped by it: open3d's nearest-neighbour search (``metrics.nearest``) runs on TBB,
which uses every core the process may run on.
"""

from __future__ import annotations

import os


def per_worker(workers: int) -> int:
    """Threads each of ``workers`` processes gets on this machine: ``cores // workers``, at least 1."""
    return max(1, (os.cpu_count() or 1) // max(1, int(workers)))


def limit(threads: int) -> None:
    """Cap this process's OpenMP threads (call before importing open3d or torch), unless already set."""
    os.environ.setdefault("OMP_NUM_THREADS", str(int(threads)))
