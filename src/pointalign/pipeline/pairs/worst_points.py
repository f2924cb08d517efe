"""Which pairs can be among the result document's worst points, without every pair's redundancy numbers.

The document lists the ``limit`` pairs of largest w (Baarda's w, or Pope's tau with sigma0), then residual.
Pair i's w is ``max_j |v_ij| / (sigma sqrt(r_ij / p_i))`` and every redundancy number r_ij lies in
``[r_min, 1]`` (core.estimators.leverage bounds r_min without computing any r_ij; for a fit of many pairs it is close to
1). So ``|v_ij| sqrt(p_i) / sigma <= w_i <= |v_ij| sqrt(p_i) / (sigma sqrt(r_min))``: the pairs whose upper
bound reaches the ``limit``-th largest lower bound are the only ones that can be listed. Their exact w (the
same bits as when every pair is computed) then decide, exactly as for all pairs. For a million pairs that is a
few thousand rows of work instead of a million.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

# Below this many pairs every pair is computed (milliseconds): the bound only pays for big fits.
BOUNDED_FROM = 20_000
# The bound is used only when it is informative: r_min at least this (it is 1 - O(u / N) for N pairs).
_SMALLEST_NUMBER = 0.5
# Relative slack on both bounds, far above the few roundings between them and a computed w.
_SLACK = 1e-9


def candidates(survey: Any, limit: int) -> np.ndarray | None:
    """Ascending indices of the pairs that can be among the ``limit`` worst, or None: compute every pair
    (a small fit, no sigma to scale w, or a bound too loose to narrow the pairs down)."""
    adj = survey.adjustment
    v = adj.residuals
    n = v.shape[0]
    sigma = survey.sigma
    if n < BOUNDED_FROM or n <= limit or sigma is None or not (math.isfinite(sigma) and sigma > 0):
        return None
    if adj.information is not None:  # a weight matrix per pair: the bound below is for one weight per pair
        return None
    smallest = adj.leverage.smallest_number()
    if smallest < _SMALLEST_NUMBER:
        return None
    if adj.leverage.unweighted and not survey.removed and bool(adj.used.all()):  # one scale for every pair
        chosen = _largest_components_above(v, limit, (1.0 - _SLACK) * math.sqrt(smallest) / (1.0 + _SLACK))
        return chosen if chosen.shape[0] <= max(8 * limit, n // 16) else None
    largest = _largest_component(v)
    scale = np.sqrt(adj.weights) / sigma  # 0 for pairs outside the adjustment
    lower = largest * scale
    upper = lower * ((1.0 + _SLACK) / math.sqrt(smallest))
    lower *= 1.0 - _SLACK
    outside = ~adj.used
    lower[outside] = upper[outside] = -1.0  # w is NaN there: ranked as -1
    for removal in survey.removed:  # a removed pair keeps the w it was removed with
        lower[removal.index] = upper[removal.index] = removal.w
    if not (np.isfinite(lower).all() and np.isfinite(upper).all()):
        return None
    cut = np.partition(lower, n - limit)[n - limit]  # the limit-th largest lower bound
    chosen = np.flatnonzero(upper >= cut)
    if chosen.shape[0] > max(8 * limit, n // 16):
        return None
    return chosen


def _largest_component(v: np.ndarray) -> np.ndarray:
    """max_j |v_ij| of each row."""
    largest = np.abs(v[:, 0])
    for k in range(1, v.shape[1]):
        np.maximum(largest, np.abs(v[:, k]), out=largest)
    return largest


# Rows per block of the one pass below, and the pool size past which it is pruned.
_BLOCK = 1 << 16
_POOL = 1 << 14


def _largest_components_above(v: np.ndarray, limit: int, factor: float) -> np.ndarray:
    """Ascending indices of the rows whose largest |component| is at least ``factor`` times the ``limit``-th
    largest of all rows' (``0 < factor <= 1``): the same rows as ``flatnonzero(largest >= kth * factor)`` over
    the whole ``largest`` array, in one pass of blocks and without it. A pool keeps every row at or above
    ``factor`` times the pool's own ``limit``-th largest, which never exceeds the final one's, so the pool
    holds every row the answer needs and its ``limit``-th largest is the overall one (the same value)."""
    n = v.shape[0]
    values: list[np.ndarray] = []
    indices: list[np.ndarray] = []
    pooled = 0
    floor = -np.inf
    for start in range(0, n, _BLOCK):
        largest = _largest_component(v[start : start + _BLOCK])
        keep = np.flatnonzero(largest >= floor)
        values.append(largest[keep])
        indices.append(keep + start)
        pooled += keep.shape[0]
        if pooled > _POOL and pooled >= limit:
            pool, where = np.concatenate(values), np.concatenate(indices)
            floor = np.partition(pool, pool.shape[0] - limit)[pool.shape[0] - limit] * factor
            kept = pool >= floor
            values, indices = [pool[kept]], [where[kept]]
            pooled = values[0].shape[0]
    pool, where = np.concatenate(values), np.concatenate(indices)
    cut = np.partition(pool, pool.shape[0] - limit)[pool.shape[0] - limit] * factor
    return where[pool >= cut]
