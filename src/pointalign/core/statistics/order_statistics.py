"""np.percentile (method "linear") and np.mean(r * r) of a big 1-D array, the same numbers, in one pass.

np.percentile copies the array and partitions the copy; for 10M residuals that is a fresh 80 MB and several
passes. The percentiles need only a few order statistics: a strided sample brackets each one, one pass of
blocks counts the values below each bracket and gathers those inside it (a few thousand), and a partition of
those gives the exact order statistic, which numpy's linear interpolation (copied below, numpy 2.x
``_quantile`` / ``_get_indexes`` / ``_lerp``) turns into the same bits. Should a bracket miss (rare: the
sample is a guess; it is checked), or should the values hold a NaN, np.percentile answers.
The mean square follows numpy's pairwise summation tree (core.statistics.passes).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..geometry.transform import FloatArray
from .passes import BLOCK, combine_leaves, pairwise_leaves

_SAMPLE = 1 << 16  # values in the strided sample that brackets the order statistics


def mean_of_squares(r: FloatArray) -> float:
    """``np.mean(r * r)`` of a contiguous 1-D float64 array, without the (n,) temporary ``r * r``."""
    n = r.shape[0]
    sums = []
    for start, end in pairwise_leaves(n):
        part = r[start:end]
        sums.append(np.add.reduce(part * part))
    return float(combine_leaves(n, sums) / n)


def _bracket(sample: FloatArray, n: int, first: int, last: int) -> tuple[float, float]:
    """Values between which the ``first``-th to ``last``-th smallest of ``n`` values lie (almost surely),
    from a sorted sample of them."""
    m = sample.shape[0]
    margin = int(4.0 * np.sqrt(m)) + 16  # a sample rank's standard deviation is at most sqrt(m) / 2
    low_at = int(first / max(1, n - 1) * (m - 1)) - margin
    high_at = int(last / max(1, n - 1) * (m - 1)) + margin
    low = -np.inf if low_at < 0 else float(sample[low_at])
    high = np.inf if high_at >= m else float(sample[high_at])
    return low, high


def order_statistics(r: FloatArray, groups: list[tuple[int, int]]) -> dict[int, float] | None:
    """The k-th smallest values (0-based) of finite ``r`` for every k of each (first, last) group of nearby
    ranks, or None when a bracket missed."""
    n = r.shape[0]
    sample = np.sort(r[:: max(1, n // _SAMPLE)])
    brackets = [_bracket(sample, n, first, last) for first, last in groups]
    below = [0] * len(groups)
    inside: list[list[np.ndarray]] = [[] for _ in groups]
    for start in range(0, n, BLOCK):
        block = r[start : start + BLOCK]
        for i, (low, high) in enumerate(brackets):
            under = block < low
            below[i] += int(np.count_nonzero(under))
            inside[i].append(block[~under & (block <= high)])
    values: dict[int, float] = {}
    for i, (first, last) in enumerate(groups):
        gathered = np.concatenate(inside[i])
        at = sorted({first - below[i], last - below[i]})
        if at[0] < 0 or at[-1] >= gathered.shape[0]:
            return None
        parted = np.partition(gathered, at)
        for k in at:
            values[k + below[i]] = float(parted[k])
    return values


def linear_percentiles(r: FloatArray, percents: Sequence[float]) -> list[float]:
    """``np.percentile(r, percents)`` (method "linear") of a contiguous 1-D float64 array."""
    n = r.shape[0]
    q = np.true_divide(np.asarray(percents, dtype=np.float64), 100)
    virtual = (n - 1) * q  # numpy's virtual index for "linear"
    previous = np.floor(virtual)
    following = previous + 1
    above = virtual >= n - 1
    previous[above] = following[above] = n - 1  # numpy's -1: the largest value
    below = virtual < 0
    previous[below] = following[below] = 0
    previous_i, following_i = previous.astype(np.intp), following.astype(np.intp)
    groups = [(int(a), int(b)) for a, b in zip(previous_i, following_i, strict=True)]
    value = order_statistics(r, groups) if bool(np.isfinite(np.add.reduce(r))) else None
    if value is None:
        return [float(v) for v in np.percentile(r, list(percents))]
    a = np.array([value[int(i)] for i in previous_i])
    b = np.array([value[int(i)] for i in following_i])
    gamma = np.asanyarray(virtual - np.floor(virtual), dtype=virtual.dtype)
    diff_b_a = b - a  # numpy's _lerp
    lerp = np.add(a, diff_b_a * gamma)
    np.subtract(b, diff_b_a * (1 - gamma), out=lerp, where=gamma >= 0.5)
    return [float(v) for v in lerp]
