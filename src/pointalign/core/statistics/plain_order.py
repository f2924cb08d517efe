"""``np.median``, ``np.quantile`` and ``np.percentile`` (method "linear") of a 1-D float64 array: the same
floats, without importing ``numpy.ma``.

numpy's median asks ``np.ma.isMaskedArray`` of its NaN check, and its linear quantiles partition at
``np.unique`` of the indices, which asks ``np.ma.is_masked``: the first call imports ``numpy.ma`` (about 12 ms
of CPU, a solved pair's only use of it). Here the same partition gives the same order statistics, averaged
(median: ``np.mean`` of the one or two middle values, its sum and division) or interpolated (numpy's ``_lerp``) as
numpy does. Anything else (another dtype or shape, an empty array, a NaN) goes to numpy itself.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..geometry.transform import FloatArray


def _plain(values: FloatArray) -> bool:
    return isinstance(values, np.ndarray) and values.ndim == 1 and values.dtype == np.float64 and values.size > 0


def median(values: FloatArray, overwrite_input: bool = False) -> float:
    """``float(np.median(values, overwrite_input=...))``."""
    if not _plain(values):
        return float(np.median(values, overwrite_input=overwrite_input))
    n = values.size
    middle = [n // 2 - 1, n // 2] if n % 2 == 0 else [(n - 1) // 2]
    part = values if overwrite_input else values.copy()
    part.partition([*middle, -1])  # numpy's kth: the middle and the last (a NaN sorts there)
    if np.isnan(part[-1]):
        return float(np.median(values))  # the NaN's answer and warning are numpy's
    middle_values = part[middle[0] : middle[-1] + 1]
    return float(np.add.reduce(middle_values) / middle_values.size)  # np.mean's sum (from +0.0) and division


def percentiles(values: FloatArray, percents: Sequence[float]) -> list[float]:
    """``np.percentile(values, percents)`` (a list of percents, method "linear") as floats."""
    q = np.true_divide(np.asarray(percents, dtype=np.float64), 100)
    found = _linear(values, q) if _plain(values) else None
    return found if found is not None else [float(v) for v in np.percentile(values, list(percents))]


def quantile(values: FloatArray, q: float) -> float:
    """``float(np.quantile(values, q))`` of one quantile ``q`` in [0, 1] (method "linear")."""
    found = _linear(values, np.asarray([q], dtype=np.float64)) if _plain(values) else None
    return found[0] if found is not None else float(np.quantile(values, q))


def _linear(values: FloatArray, q: np.ndarray) -> list[float] | None:
    """numpy 2's ``_quantile`` for "linear": the virtual index (n - 1) q, its floor and the next index (the
    last value beyond the end), one partition at those and the ends, then ``_lerp``. None where numpy
    answers otherwise (a quantile out of range: its error; a NaN: its NaN)."""
    n = values.size
    if not (q.min() >= 0.0 and q.max() <= 1.0):
        return None
    virtual = (n - 1) * q
    previous = np.floor(virtual)
    following = previous + 1
    above = virtual >= n - 1
    previous[above] = following[above] = -1  # numpy's index of the last value (and its gamma's)
    previous_i, following_i = previous.astype(np.intp), following.astype(np.intp)
    part = values.copy()
    part.partition(sorted({0, n - 1, *(previous_i % n).tolist(), *(following_i % n).tolist()}))
    if np.isnan(part[-1]):
        return None
    a, b = part[previous_i], part[following_i]
    gamma = virtual - previous
    diff_b_a = b - a
    lerp = np.add(a, diff_b_a * gamma)
    np.subtract(b, diff_b_a * (1 - gamma), out=lerp, where=gamma >= 0.5)
    return [float(v) for v in lerp]
