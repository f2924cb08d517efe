"""core/statistics/bounded_median.py: the same float as np.median, whatever the values."""

from __future__ import annotations

import numpy as np
import pytest

from pointalign.core.statistics.bounded_median import median_within


def _expected(values: np.ndarray, bound: float) -> float | None:
    inside = values[values <= bound]
    return float(np.median(inside)) if inside.size else None


@pytest.mark.parametrize("n", [150_000, 150_001, 1_000_003])
def test_the_same_float_as_np_median(n):
    rng = np.random.default_rng(n)
    cases = [
        (np.abs(rng.normal(0, 0.1, n)), 0.25),  # residuals: most within the bound
        (np.where(rng.random(n) < 0.3, np.inf, rng.exponential(1.0, n)), 0.5),  # far points inf
        (np.round(rng.random(n) * 20) / 20, 0.7),  # heavy ties
        (np.full(n, 0.125), 1.0),  # every value the same
        (np.sort(rng.random(n)), 0.9),  # sorted: a strided sample of a trend
        (np.sort(rng.random(n))[::-1].copy(), 0.1),
        (rng.random(n) * 1e-300, 1e-300),  # subnormal-sized
    ]
    for values, bound in cases:
        got = median_within(values, bound)
        assert got == _expected(values, bound)
        assert isinstance(got, float)


def test_few_or_no_values_within():
    rng = np.random.default_rng(5)
    values = rng.random(500_000) + 1.0
    assert median_within(values, 0.5) is None
    values[[7, 300_001, 499_999]] = [0.1, 0.3, 0.2]  # three within: too few for the sample, np.median's answer
    assert median_within(values, 0.5) == 0.2
    values[::1000] = 0.4  # the sample finds them
    assert median_within(values, 0.5) == _expected(values, 0.5)
    assert median_within(np.array([0.3, 0.1]), 1.0) == pytest.approx(0.2)


def test_the_verifications_sharpness_is_residual_sharpness():
    from pointalign.core.registration.verification_signals import residual_sharpness

    rng = np.random.default_rng(6)
    residuals = np.where(rng.random(2_000_000) < 0.1, np.inf, np.abs(rng.normal(0, 0.05, 2_000_000)))
    assert median_within(residuals, 0.13) / 0.13 == residual_sharpness(residuals, 0.13)
