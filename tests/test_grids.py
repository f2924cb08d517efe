"""Voxel grids: the dense count and the sort give the same bits; the grids' normals are computed once and
one neighbourhood search serves both normals and FPFH."""

from __future__ import annotations

import numpy as np

from pointalign.core.geometry import sampling
from pointalign.core.registration.features import estimate_normals, fpfh
from pointalign.pipeline.clouds.voxels import Grids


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


def _bincount_reference(points: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """The grid as np.unique and np.bincount give it (the centroids' sums in point order)."""
    _, inverse = np.unique(np.floor((points - points.min(axis=0)) / voxel), axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    counts = np.bincount(inverse)
    sums = np.column_stack([np.bincount(inverse, weights=points[:, k]) for k in range(points.shape[1])])
    return sums / counts[:, None], inverse


def test_centroids_are_bincounts_bits_whatever_the_chunks(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """np.add.at chunk by chunk sums each cell in point order, as bincount does: the same bits; the int32
    keys and in-place ranks give the same index."""
    rng = np.random.default_rng(9)
    points = _scan(rng, 50_000) * 37.0 + np.array([3e5, 4e6, 12.0])  # UTM-like: rounding shows in the sums
    expected = _bincount_reference(points, 0.9)
    for chunk in (sampling._CHUNK, 4096, 777):
        monkeypatch.setattr(sampling, "_CHUNK", chunk)
        centroids, inverse = sampling.voxel_downsample(points, 0.9)
        assert inverse.dtype == np.int32 and np.array_equal(inverse, expected[1])
        assert centroids.tobytes() == expected[0].tobytes()


def test_grids_keep_the_targets_index_only() -> None:
    rng = np.random.default_rng(10)
    source, target = _scan(rng, 20_000), _scan(rng, 20_000)
    grids = Grids(source, target, 0.01)
    down, kept = grids.get("source", 0.05)
    assert kept is None and np.array_equal(down, sampling.voxel_downsample(source, 0.05)[0])
    cells = grids.get("target", 0.05)[1]
    assert cells is not None and grids.get("target", 0.05)[1] is cells
    assert np.array_equal(cells, sampling.voxel_downsample(target, 0.05)[1])


def test_voxel_centroids_are_c_ordered_rows() -> None:
    points = np.random.default_rng(11).uniform(0, 10, (5000, 3))
    centroids, _ = sampling.voxel_downsample(points, 0.9)
    assert centroids.flags.c_contiguous  # rows as the points are: reductions over them keep numpy's order


def test_sorted_inverse_is_uniques_inverse() -> None:
    """The packed sort (a key and its index in one word) ranks the keys as np.unique does, duplicates and
    all; keys too wide to share a word with their index go to np.unique itself."""
    rng = np.random.default_rng(11)
    for n, size in ((1, 1), (2, 2), (1000, 50), (100_000, 2**40), (70_000, 2**62 - 1)):
        keys = rng.integers(0, size, n, dtype=np.int64)
        keys[: n // 3] = keys[n // 3 : 2 * (n // 3)]  # a third repeated
        inverse = sampling._sorted_inverse(keys, float(size))
        expected = np.unique(keys, return_inverse=True)[1].reshape(-1)
        assert np.array_equal(inverse, expected)
