"""core.geometry.sampling.extent, block by block: the same bounds as numpy's reductions, whatever block holds them."""

from __future__ import annotations

import numpy as np
import pytest

from pointalign.core.geometry.sampling import _EXTENT_ROWS, extent


def _numpy(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return points.min(axis=0), points.max(axis=0)


def _cloud(rows: int, columns: int = 3, seed: int = 0) -> np.ndarray:
    points = np.random.default_rng(seed).normal(size=(rows, columns))
    # each extreme in another block: the first row, either side of a block's border, the last (partial) block
    points[0, 0], points[_EXTENT_ROWS - 1, 1], points[_EXTENT_ROWS, 2 % columns] = 50.0, -60.0, 70.0
    points[-1, 0], points[-2, 1] = -80.0, 90.0
    return points


@pytest.mark.parametrize(
    "points",
    [
        _cloud(3 * _EXTENT_ROWS + 17),
        _cloud(3 * _EXTENT_ROWS + 17).astype(np.float32),
        _cloud(2 * _EXTENT_ROWS + 5, columns=2, seed=1),
        _cloud(4 * _EXTENT_ROWS + 3, seed=2)[::2],  # a strided view
        np.asfortranarray(_cloud(2 * _EXTENT_ROWS + 9, seed=3)),
        _cloud(_EXTENT_ROWS + 1, seed=4),
        np.random.default_rng(5).normal(size=(100, 3)),  # one block
    ],
)
def test_the_bounds_are_numpys(points: np.ndarray) -> None:
    low, high = extent(points)
    want_low, want_high = _numpy(points)
    assert low.dtype == points.dtype and high.dtype == points.dtype
    assert np.array_equal(low, want_low) and np.array_equal(high, want_high)


def test_a_nan_or_an_infinity_bounds_its_column_only() -> None:
    points = _cloud(2 * _EXTENT_ROWS + 11)
    points[_EXTENT_ROWS + 3, 1] = np.nan
    points[-1, 2] = np.inf
    low, high = extent(points)
    assert np.isnan(low[1]) and np.isnan(high[1])
    assert high[2] == np.inf and np.isfinite(low[2])
    assert low[0] == -80.0 and high[0] == points[:, 0].max()
