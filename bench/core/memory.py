"""Peak resident memory of this process over one task, in MB (MiB).

A long-lived pool worker runs many tasks, so the process's lifetime peak (``ru_maxrss``) is a running
maximum over all of them. On Linux (>= 4.0) :func:`reset_peak` sets the kernel's high-water mark
(``VmHWM``) back to the current RSS, and :func:`peak_rss_mb` then reads the peak since that reset.
"""

from __future__ import annotations

import re
import resource

_STATUS, _CLEAR = "/proc/self/status", "/proc/self/clear_refs"


def reset_peak() -> bool:
    """Reset this process's peak-RSS mark to its current RSS; False where the platform cannot."""
    try:
        with open(_CLEAR, "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def peak_rss_mb() -> float:
    """Peak RSS in MB since the last :func:`reset_peak` (``VmHWM``), else over the process's life."""
    try:
        with open(_STATUS) as f:
            m = re.search(r"^VmHWM:\s+(\d+)\s+kB", f.read(), re.M)
        if m:
            return int(m.group(1)) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


__all__ = ["reset_peak", "peak_rss_mb"]
