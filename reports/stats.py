"""Summary statistics for tables: mean, median and a percentile-bootstrap 95% interval of the mean.

The bootstrap is deterministic: a fixed seed (``BOOTSTRAP_SEED``) and a stated number of resamples
(``BOOTSTRAP_RESAMPLES``), so identical records give identical tables.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

BOOTSTRAP_SEED = 0
BOOTSTRAP_RESAMPLES = 10_000
CONFIDENCE = 0.95
_CHUNK = 2_000_000  # resample entries drawn per batch (bounds memory for large n)


@dataclass(frozen=True)
class Summary:
    """Mean, its bootstrap interval [lo, hi], median and n of one set of values."""

    mean: float
    lo: float
    hi: float
    median: float
    n: int


def _array(values: Sequence[float]) -> np.ndarray:
    a = np.asarray(values, dtype=np.float64).reshape(-1)
    if a.size == 0:
        raise ValueError("no values")
    return a


def mean(values: Sequence[float]) -> float:
    return float(np.mean(_array(values)))


def median(values: Sequence[float]) -> float:
    return float(np.median(_array(values)))


def bootstrap_ci(values: Sequence[float], *, resamples: int = BOOTSTRAP_RESAMPLES,
                 confidence: float = CONFIDENCE, seed: int = BOOTSTRAP_SEED) -> tuple[float, float]:
    """Percentile-bootstrap interval of the mean: ``resamples`` resamples with replacement.

    One value (or all equal) gives a zero-width interval. Deterministic for a given seed.
    """
    a = _array(values)
    if resamples < 1:
        raise ValueError("resamples must be >= 1")
    if a.size == 1 or np.all(a == a[0]):
        return float(a[0]), float(a[0])
    rng = np.random.default_rng(seed)
    per = max(1, _CHUNK // a.size)
    means = []
    left = resamples
    while left > 0:
        k = min(per, left)
        idx = rng.integers(0, a.size, size=(k, a.size))
        means.append(a[idx].mean(axis=1))
        left -= k
    m = np.concatenate(means)
    alpha = (1.0 - confidence) / 2.0
    lo, hi = np.quantile(m, [alpha, 1.0 - alpha])
    return float(lo), float(hi)


def summarize(values: Sequence[float], *, resamples: int = BOOTSTRAP_RESAMPLES,
              seed: int = BOOTSTRAP_SEED) -> Summary:
    a = _array(values)
    lo, hi = bootstrap_ci(a, resamples=resamples, seed=seed)
    return Summary(float(a.mean()), lo, hi, float(np.median(a)), int(a.size))
