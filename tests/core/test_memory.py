import os

import numpy as np
import pytest

from svrbench.bench.core.memory import peak_rss_mb, reset_peak


@pytest.mark.skipif(not os.path.exists("/proc/self/clear_refs"), reason="needs Linux /proc/self/clear_refs")
def test_reset_peak_forgets_an_earlier_task_allocation():
    a = np.ones(200 * 2**20 // 8)  # 200 MB, touched
    high = peak_rss_mb()
    del a
    assert reset_peak()
    after = peak_rss_mb()
    assert after < high - 150  # the earlier allocation no longer counts
    b = np.ones(100 * 2**20 // 8)
    assert peak_rss_mb() >= after + 90  # a new allocation does
    del b
