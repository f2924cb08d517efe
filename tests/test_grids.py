"""Voxel grids: the dense count and the sort give the same bits; the grids' normals are computed once and
one neighbourhood search serves both normals and FPFH."""

from __future__ import annotations

import numpy as np

from pointalign.core import sampling
from pointalign.core.features import estimate_normals, fpfh
from pointalign.pipeline.voxels import Grids


def _scan(rng: np.random.Generator, n: int) -> np.ndarray:
    u, v = rng.uniform(-1, 1, (2, n))
    return np.column_stack([u, v, 0.2 * np.sin(3 * u) * np.cos(2 * v)]) + rng.normal(0, 0.002, (n, 3))


def test_dense_count_and_sort_give_the_same_centroids(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(7)
    for points, voxel in (
        (_scan(rng, 20_000), 0.05),
        (_scan(rng, 5_000) * 1e6 + 4e6, 3e4),
        (rng.normal(size=(999, 2)), 0.3),
    ):
        dense = sampling.voxel_downsample(points, voxel)
        monkeypatch.setattr(sampling, "_DENSE_CELLS", 0)
        monkeypatch.setattr(sampling, "_DENSE_PER_POINT", 0)
        sorted_ = sampling.voxel_downsample(points, voxel)
        monkeypatch.undo()
        assert np.array_equal(dense[0], sorted_[0]) and np.array_equal(dense[1], sorted_[1])
        assert dense[0].shape[0] == np.unique(np.floor((points - points.min(axis=0)) / voxel), axis=0).shape[0]
        means = np.array([points[dense[1] == c].mean(axis=0) for c in range(0, dense[0].shape[0], 97)])
        assert np.allclose(dense[0][::97], means)


def test_grid_normals_once_and_one_search_for_normals_and_features() -> None:
    rng = np.random.default_rng(8)
    source, target = _scan(rng, 30_000), _scan(rng, 30_000)
    voxel = 0.05
    shared, separate = Grids(source, target, 0.01, features=True), Grids(source, target, 0.01)
    normals = shared.normals("target", voxel)
    assert shared.normals("target", voxel) is normals  # computed once, for the features and the ICP
    down = shared.get("target", voxel)[0]
    expected = estimate_normals(down, 2.0 * voxel, 30)
    assert np.array_equal(normals, expected) and np.array_equal(separate.normals("target", voxel), expected)
    found = shared.neighbourhood("target", voxel)
    assert np.array_equal(fpfh(down, normals, 5.0 * voxel, 100, found=found), fpfh(down, normals, 5.0 * voxel, 100))
