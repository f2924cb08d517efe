"""core/statistics/plain_order.py: np.median, np.quantile and np.percentile's floats, bit for bit (signed
zeros, ties, infinities, one value), without numpy.ma; a NaN and anything not a 1-D float64 array get numpy's."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from pointalign.core.statistics.plain_order import median, percentiles, quantile


def _bits(values) -> bytes:  # type: ignore[no-untyped-def]
    return np.asarray(values, dtype=np.float64).tobytes()


def _arrays():  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(26)
    for trial in range(3000):
        n = int(rng.integers(1, 40)) if trial % 3 else int(rng.integers(40, 3000))
        values = rng.normal(size=n)
        kind = trial % 5
        if kind == 1:
            values = np.round(values, 1)  # ties
        elif kind == 2:
            values[rng.integers(0, n, size=max(1, n // 5))] = np.inf
        elif kind == 3:
            values = np.abs(values) * 1e-300  # subnormal-sized
        elif kind == 4:
            values[: n // 2] = 0.0
            values[: n // 4] = -0.0  # signed zeros: which one lands in the middle is numpy's
        yield values


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")  # inf - inf in the lerp: numpy warns alike
def test_the_same_bits_as_numpy() -> None:
    for values in _arrays():
        assert _bits(median(values)) == _bits(np.median(values))
        given = values.copy()
        assert _bits(median(given, overwrite_input=True)) == _bits(np.median(values.copy(), overwrite_input=True))
        for q in (0.0, 0.25, 0.75, 1.0):
            assert _bits(quantile(values, q)) == _bits(np.quantile(values, q))
        assert _bits(percentiles(values, (50.0, 95.0))) == _bits(np.percentile(values, [50.0, 95.0]))
        assert _bits(percentiles(values, (0.0, 100.0))) == _bits(np.percentile(values, [0.0, 100.0]))


def test_numpy_answers_what_is_not_plain() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        nan = np.array([1.0, np.nan, 2.0])
        assert np.isnan(median(nan)) and np.isnan(quantile(nan, 0.75)) and np.isnan(percentiles(nan, (50.0,))[0])
        assert np.isnan(median(np.zeros(0)))
    assert median(np.arange(5, dtype=np.int64)) == 2.0  # another dtype: numpy's
    assert median(np.array([[1.0, 2.0], [3.0, 4.0]])) == 2.5  # another shape: numpy's
    with pytest.raises(ValueError):
        quantile(np.ones(3), 1.5)  # numpy's error
