"""Voxel-grid downsampling and spacing estimates (numpy and one k-d tree)."""

from __future__ import annotations

from typing import Any

import numpy as np

from .transform import FloatArray

_SPACING_SAMPLE = 20_000
_DENSE_CELLS = 1 << 24  # a grid of at most this many cells (or _DENSE_PER_POINT per point) is counted densely
_DENSE_PER_POINT = 4


def voxel_downsample(points: FloatArray, voxel: float) -> tuple[FloatArray, np.ndarray]:
    """Centroids of the occupied cells of a ``voxel``-sized grid, in a deterministic order (sorted
    by cell), and for each input point the index of its centroid."""
    origin = points.min(axis=0)
    cells = np.floor((points - origin) / voxel).astype(np.int64)
    extent = cells.max(axis=0) + 1
    size = float(np.prod(extent.astype(float)))
    if size <= max(_DENSE_CELLS, _DENSE_PER_POINT * points.shape[0]):
        # A dense count over the grid's cells, O(N): the occupied cells in key order are the sorted unique
        # keys, so the same inverse as the sort below (and, summed by the same bincount, the same centroids).
        keys = np.ravel_multi_index(cells.T, extent)
        occupied = np.bincount(keys, minlength=int(size)) > 0
        inverse = (np.cumsum(occupied) - 1)[keys]
    elif size < 2**62:
        _, inverse = np.unique(np.ravel_multi_index(cells.T, extent), return_inverse=True)
    else:  # a huge grid: fall back to unique rows
        _, inverse = np.unique(cells, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    counts = np.bincount(inverse)
    centroids = np.column_stack([np.bincount(inverse, weights=points[:, k]) for k in range(points.shape[1])])
    return centroids / counts[:, None], inverse


def median_spacing(points: FloatArray, sample: int = _SPACING_SAMPLE, tree: Any = None) -> float:
    """Median distance from a point to its nearest neighbour, on a strided sample of at most
    ``sample`` points (the neighbours are searched among all points)."""
    if points.shape[0] < 2:
        return 0.0
    from .nearest import NearestTree  # here, not at the top: the correspondence path never needs it

    if tree is None:
        tree = NearestTree(points)
    probe = points[:: max(1, points.shape[0] // sample)]
    distances, _ = tree.neighbourhoods(probe, 2, None)
    return float(np.median(distances[:, 1]))


def bounding_diagonal(points: FloatArray) -> float:
    return float(np.linalg.norm(points.max(axis=0) - points.min(axis=0))) if points.size else 0.0
