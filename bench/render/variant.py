"""Mitsuba variant choice: ``llvm_ad_rgb`` when its LLVM is usable, else ``scalar_rgb``.

A wrong LLVM (e.g. libLLVM 15/16 without 19) aborts the whole process with SIGABRT on the first
render, which no ``try`` can catch. So the LLVM variant is first tried in a *subprocess* that renders
a 4x4 image; its exit status decides. The answer is cached for the life of the process.
``SVRBENCH_MITSUBA_VARIANT`` (``llvm_ad_rgb`` or ``scalar_rgb``) skips the probe.
"""

from __future__ import annotations

import os
import subprocess
import sys

from svrbench.bench.core.errors import InputError
from svrbench.bench.core.threads import cap_drjit

VARIANTS = ("llvm_ad_rgb", "scalar_rgb")
_PROBE = """
import mitsuba as mi
mi.set_variant("llvm_ad_rgb")
s = mi.load_dict({"type": "scene", "integrator": {"type": "path", "max_depth": 2},
                  "shape": {"type": "sphere"}, "emitter": {"type": "constant"},
                  "sensor": {"type": "perspective", "film": {"type": "hdrfilm", "width": 4, "height": 4}}})
img = mi.render(s, spp=1)
assert img.shape[0] == 4
"""
_cached: str | None = None


def probe_llvm(timeout_s: float = 120.0) -> tuple[bool, str]:
    """Try an ``llvm_ad_rgb`` render in a subprocess. Returns (usable, one-line reason)."""
    try:
        r = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return False, f"llvm probe timed out after {timeout_s:.0f} s"
    if r.returncode == 0:
        return True, "llvm probe rendered"
    tail = (r.stderr or "").strip().splitlines()[-1:] or [""]
    return False, f"llvm probe exited with status {r.returncode}: {tail[0][:200]}"


def choose_variant() -> str:
    """The variant for this process (probed once, then cached)."""
    global _cached
    if _cached is None:
        forced = os.environ.get("SVRBENCH_MITSUBA_VARIANT", "").strip()
        if forced:
            if forced not in VARIANTS:
                raise InputError("SVRBENCH_MITSUBA_VARIANT", f"unknown variant {forced!r}; use one of {', '.join(VARIANTS)}")
            _cached = forced
        else:
            ok, _ = probe_llvm()
            _cached = "llvm_ad_rgb" if ok else "scalar_rgb"
    return _cached


def set_variant():
    """Import mitsuba, set the chosen variant (once), cap drjit's threads to the process's budget
    (``bench.core.threads``) and return the module."""
    import mitsuba as mi

    cap_drjit()
    v = choose_variant()
    if mi.variant() != v:
        mi.set_variant(v)
    return mi

