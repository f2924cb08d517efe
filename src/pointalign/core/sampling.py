"""Voxel-grid downsampling and spacing estimates (numpy and one k-d tree)."""

from __future__ import annotations

from typing import Any

import numpy as np

from .moments import rowwise
from .transform import FloatArray

_SPACING_SAMPLE = 20_000
_DENSE_CELLS = 1 << 24  # a grid of at most this many cells (or _DENSE_PER_POINT per point) is counted densely
_DENSE_PER_POINT = 4


_CHUNK = 1 << 18  # points whose cells are computed at once: temporaries of a few MB, reused, not 10M-point arrays


def extent(points: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(lowest, highest) coordinate of each column. Column by column: numpy's ``min(axis=0)`` over an
    (N, 3) array walks it with a stride and takes 5x as long (0.26 s against 0.05 s at 10M points)."""
    if points.shape[0] == 0:
        return points.min(axis=0), points.max(axis=0)  # numpy's own error for an empty array
    columns = range(points.shape[1])
    return (
        np.array([points[:, k].min() for k in columns], dtype=points.dtype),
        np.array([points[:, k].max() for k in columns], dtype=points.dtype),
    )


def _cells(points: FloatArray, origin: FloatArray, voxel: float) -> np.ndarray:
    """Each point's integer cell, ``floor((p - origin) / voxel)``, computed in chunks (the same numbers)."""
    cells = np.empty(points.shape, dtype=np.int64)
    for start in range(0, points.shape[0], _CHUNK):
        block = rowwise(np.subtract, points[start : start + _CHUNK], origin)
        block /= voxel
        cells[start : start + _CHUNK] = np.floor(block, out=block)
    return cells


def _keys(points: FloatArray, origin: FloatArray, voxel: float, extent_cells: np.ndarray) -> np.ndarray:
    """Each point's row-major cell key (``np.ravel_multi_index`` of its cell), chunk by chunk: the (N, d)
    cells are never held at once."""
    keys = np.empty(points.shape[0], dtype=np.int64)
    for start in range(0, points.shape[0], _CHUNK):
        cells = _cells(points[start : start + _CHUNK], origin, voxel)
        keys[start : start + _CHUNK] = np.ravel_multi_index(cells.T, extent_cells)
    return keys


def voxel_downsample(points: FloatArray, voxel: float) -> tuple[FloatArray, np.ndarray]:
    """Centroids of the occupied cells of a ``voxel``-sized grid, in a deterministic order (sorted
    by cell), and for each input point the index of its centroid (int32 below 2**31 cells)."""
    origin, highest = extent(points)
    # floor((p - origin) / voxel) never decreases as p grows: the highest point of each axis has its highest cell
    extent_cells = np.floor((highest - origin) / voxel).astype(np.int64) + 1
    size = float(np.prod(extent_cells.astype(float)))
    if size <= max(_DENSE_CELLS, _DENSE_PER_POINT * points.shape[0]):
        # A dense count over the grid's cells, O(N): the occupied cells in key order are the sorted unique
        # keys, so the same inverse as the sort below (and, summed by the same bincount, the same centroids).
        keys = _keys(points, origin, voxel, extent_cells)
        occupied = np.zeros(int(size), dtype=bool)  # a flag per cell: 1 byte, not bincount's 8-byte count
        occupied[keys] = True
        inverse = (np.cumsum(occupied) - 1)[keys]
        del keys, occupied
    elif size < 2**62:
        _, inverse = np.unique(_keys(points, origin, voxel, extent_cells), return_inverse=True)
    else:  # a huge grid: fall back to unique rows
        _, inverse = np.unique(_cells(points, origin, voxel), axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    counts = np.bincount(inverse)
    centroids = np.column_stack([np.bincount(inverse, weights=points[:, k]) for k in range(points.shape[1])])
    if counts.size < 2**31:  # each point's cell is kept as long as the grid: half the bytes
        inverse = inverse.astype(np.int32)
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
    if not points.size:
        return 0.0
    low, high = extent(points)
    return float(np.linalg.norm(high - low))
