"""How many CPU threads one process's own parallel code uses: its thread budget.

The budget is ``OMP_NUM_THREADS``. The local executors set it in each worker to ``cores // workers`` (at
least 1) unless the user set it, so two workers on two cores run two threads, not four spinning ones. It
caps every thread pool svrbench's work runs on:
- OpenMP and OpenBLAS (torch; numpy's matrix products in the alignment) read the variable themselves;
- TBB (open3d's nearest-neighbour search, ``metrics.nearest``): :func:`import_open3d` applies it;
- drjit's pool (mitsuba's LLVM renders): :func:`cap_drjit`, called by ``render.variant.set_variant``;
- onnxruntime's intra-op pool (the learned ONNX method): its session options read :func:`budget`.
embree (trimesh's ray tests in the volume IoU) follows the variable as well: at budget 1 a 300k-point inside test
ran at CPU/wall 1.0, without a budget at 1.2-1.4 (2 cores, session 9).
With no budget set (one process, e.g. ``--inline`` or ``svrbench render``) each library uses every core.
Results do not depend on it: the alignment is bit-equal at 1 and 2 threads, nearest-neighbour queries are
exact, mitsuba's samples are indexed by pixel and sample, not by thread, and the shipped ONNX model's outputs
are bit-equal at 1 and 2 threads (``tests/core/test_threads.py``).
"""

from __future__ import annotations

import os

_capped: set[str] = set()


def per_worker(workers: int) -> int:
    """Threads each of ``workers`` processes gets on this machine: ``cores // workers``, at least 1."""
    return max(1, (os.cpu_count() or 1) // max(1, int(workers)))


def limit(threads: int) -> None:
    """Set this process's budget (call before importing open3d, torch or mitsuba), unless already set."""
    os.environ.setdefault("OMP_NUM_THREADS", str(int(threads)))


def budget() -> int | None:
    """This process's thread budget: ``OMP_NUM_THREADS`` when it is a positive integer, else None."""
    try:
        n = int(os.environ.get("OMP_NUM_THREADS", ""))
    except ValueError:
        return None
    return n if n >= 1 else None


def import_open3d():
    """The ``open3d`` module, its TBB pool capped to :func:`budget` (once per process)."""
    import open3d as o3d

    if "open3d" not in _capped:
        _capped.add("open3d")
        n = budget()
        if n is not None and hasattr(o3d.utility, "set_max_threads"):  # open3d >= 0.20
            o3d.utility.set_max_threads(n)
    return o3d


def cap_drjit() -> None:
    """Cap drjit's thread pool (mitsuba's LLVM variant) to :func:`budget` (once per process)."""
    if "drjit" not in _capped:
        _capped.add("drjit")
        n = budget()
        if n is not None:
            import drjit as dr

            dr.set_thread_count(n)
