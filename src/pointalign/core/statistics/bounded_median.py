"""The median of a big array's values within a bound, without copying them out or partitioning them all.

``np.median`` partitions a copy of the values (10M residuals: a 76 MB copy and 0.2 s). The two middle order
statistics it averages can be found in a small window of the values instead: a strided sample's order
statistics bracket them, one count places the window's first rank, and a partition of the window alone gives
them; they are then averaged as np.median averages them (``np.mean`` of the one or two middle values), so the
result is the same float. When the bracket misses (a sample unlike the whole, heavy ties), np.median itself.
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry.transform import FloatArray
from .plain_order import median

_DIRECT_BELOW = 100_000  # values: fewer go straight to np.median
_SAMPLE = 4096  # about this many values in the strided sample
_SIGMAS = 5.0  # the bracket's half-width in standard deviations of a sample rank's error (binomial)


def median_within(values: FloatArray, bound: float) -> float | None:
    """``float(np.median(values[values <= bound]))``, the same float; None when no value is within ``bound``.
    ``values`` is one-dimensional and holds no NaN (infinities are fine: beyond any finite bound)."""
    inside = values <= bound
    n = int(np.count_nonzero(inside))
    if n == 0:
        return None
    if values.size < _DIRECT_BELOW:
        return median(values[inside], overwrite_input=True)
    del inside
    first, second = (n - 1) // 2, n // 2  # the middle ranks among the values within the bound
    strided = values[:: max(1, values.size // _SAMPLE)]
    sample = np.sort(strided[strided <= bound])
    m = sample.size
    if m < 64:
        return _direct(values, bound)
    share = first / n
    margin = int(_SIGMAS * math.sqrt(m * share * (1.0 - share))) + 8
    a, b = int(share * m) - margin, int(share * m) + 1 + margin
    low = sample[a] if a > 0 else -np.inf
    high = sample[b] if b < m - 1 else bound
    below = int(np.count_nonzero(values < low))
    window = values[(values >= low) & (values <= high)]
    if not (below <= first and second < below + window.size):
        return _direct(values, bound)  # the bracket missed the middle
    part = np.partition(window, [first - below, second - below])
    return float(np.mean(part[first - below : second - below + 1]))


def _direct(values: FloatArray, bound: float) -> float:
    return median(values[values <= bound], overwrite_input=True)
