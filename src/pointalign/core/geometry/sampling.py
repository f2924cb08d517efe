"""Voxel-grid downsampling, extents and bounding diagonals (numpy only; the spacing, which needs a k-d tree, is
core.geometry.spacing)."""

from __future__ import annotations

import numpy as np

from .moments import rowwise
from .transform import FloatArray

_DENSE_CELLS = 1 << 24  # a grid of at most this many cells (or _DENSE_PER_POINT per point) is counted densely
_DENSE_PER_POINT = 4


_CHUNK = 1 << 18  # points whose cells are computed at once: temporaries of a few MB, reused, not 10M-point arrays


_EXTENT_ROWS = 1 << 16  # rows whose columns are reduced at once: a block stays in the core's cache


def extent(points: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(lowest, highest) coordinate of each column, the same numbers as ``min(axis=0)``, ``max(axis=0)`` (a bound
    of zero, when a column holds both 0.0 and -0.0, may carry either sign, as the order of a reduction decides:
    every use subtracts it from points that are then floored or takes a length).

    Column by column: numpy's ``min(axis=0)`` over an (N, 3) array walks it with a stride and takes 5x as
    long (0.26 s against 0.05 s at 10M points). Block by block: the six reductions of whole columns read the
    array from memory six times; a block of 64k rows is read once, each column copied into a buffer that stays
    in cache and reduced there (1M points: 4.0 ms against 8.3-9.7 ms, 10M 38-41 ms against 94-96, load 20; an
    align of 1M-point clouds takes about 15 extents of them)."""
    if points.shape[0] == 0:
        return points.min(axis=0), points.max(axis=0)  # numpy's own error for an empty array
    n, d = points.shape
    if n <= _EXTENT_ROWS:  # one block: already in cache
        lows = highs = points
    else:
        lows = np.empty((-(-n // _EXTENT_ROWS), d), dtype=points.dtype)
        highs = np.empty_like(lows)
        column = np.empty(_EXTENT_ROWS, dtype=points.dtype)
        for row, start in enumerate(range(0, n, _EXTENT_ROWS)):
            block = points[start : start + _EXTENT_ROWS]
            buffer = column[: block.shape[0]]
            for k in range(d):
                np.copyto(buffer, block[:, k])
                lows[row, k], highs[row, k] = buffer.min(), buffer.max()
    columns = range(d)  # a NaN in a column makes its bounds NaN, as numpy's reductions do
    return (
        np.array([lows[:, k].min() for k in columns], dtype=points.dtype),
        np.array([highs[:, k].max() for k in columns], dtype=points.dtype),
    )


def _cells(points: FloatArray, origin: FloatArray, voxel: float) -> np.ndarray:
    """Each point's integer cell, ``floor((p - origin) / voxel)``, computed in chunks (the same numbers)."""
    cells = np.empty(points.shape, dtype=np.int64)
    for start in range(0, points.shape[0], _CHUNK):
        block = rowwise(np.subtract, points[start : start + _CHUNK], origin)
        block /= voxel
        cells[start : start + _CHUNK] = np.floor(block, out=block)
    return cells


def _keys(
    points: FloatArray, origin: FloatArray, voxel: float, extent_cells: np.ndarray, dtype: type = np.int64
) -> np.ndarray:
    """Each point's row-major cell key (``np.ravel_multi_index`` of its cell), chunk by chunk: the (N, d)
    cells are never held at once. ``dtype``: int32 when the grid has fewer than 2**31 cells (half the bytes)."""
    keys: np.ndarray = np.empty(points.shape[0], dtype=dtype)
    for start in range(0, points.shape[0], _CHUNK):
        cells = _cells(points[start : start + _CHUNK], origin, voxel)
        keys[start : start + _CHUNK] = np.ravel_multi_index(cells.T, extent_cells)
    return keys


def _index_type(count: float) -> type:
    """int32 for indices below ``count`` when they fit (half the bytes of int64), else intp."""
    return np.int32 if count < 2**31 else np.intp


def voxel_downsample(points: FloatArray, voxel: float) -> tuple[FloatArray, np.ndarray]:
    """Centroids of the occupied cells of a ``voxel``-sized grid, in a deterministic order (sorted
    by cell), and for each input point the index of its centroid (int32 below 2**31 cells)."""
    origin, highest = extent(points)
    # floor((p - origin) / voxel) never decreases as p grows: the highest point of each axis has its highest cell
    extent_cells = np.floor((highest - origin) / voxel).astype(np.int64) + 1
    size = float(np.prod(extent_cells.astype(float)))
    if size <= max(_DENSE_CELLS, _DENSE_PER_POINT * points.shape[0]):
        # A dense count over the grid's cells, O(N): the occupied cells in key order are the sorted unique
        # keys, so the same inverse as the sort below (and, summed in the same order, the same centroids).
        keys = _keys(points, origin, voxel, extent_cells, _index_type(size))
        occupied = np.zeros(int(size), dtype=bool)  # a flag per cell: 1 byte, not bincount's 8-byte count
        occupied[keys] = True
        rank: np.ndarray = np.cumsum(occupied, dtype=_index_type(size))  # each occupied cell's number, plus one
        del occupied
        rank -= 1
        for start in range(0, keys.shape[0], _CHUNK):  # each key becomes its cell's number, in place
            keys[start : start + _CHUNK] = rank[keys[start : start + _CHUNK]]
        inverse = keys
        del keys, rank
    elif size < 2**62:
        inverse = _sorted_inverse(_keys(points, origin, voxel, extent_cells), size)
    else:  # a huge grid: fall back to unique rows
        _, inverse = np.unique(_cells(points, origin, voxel), axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    cells = int(inverse.max()) + 1 if inverse.size else 0
    if inverse.dtype != _index_type(cells):  # each point's cell is kept as long as the grid: half the bytes
        inverse = inverse.astype(_index_type(cells))
    return _centroids(points, inverse, cells), inverse


def _sorted_inverse(keys: np.ndarray, size: float) -> np.ndarray:
    """``np.unique(keys, return_inverse=True)[1]`` (each key's rank among the distinct keys, sorted) for keys in
    ``[0, size)``. When a key and its index fit in one 64-bit word, the words are sorted (numpy's vectorised sort
    of plain integers) instead of argsorting the keys: the words are distinct, so the order is the one a stable
    sort gives, and the ranks are the same (the fine target of a 1M-point cloud: 94 -> 29 ms)."""
    n = keys.shape[0]
    index_bits = max(1, (n - 1).bit_length())
    if n == 0 or (int(size) - 1).bit_length() + index_bits > 64:
        return np.asarray(np.unique(keys, return_inverse=True)[1])
    words = keys.astype(np.uint64)
    words <<= np.uint64(index_bits)
    words |= np.arange(n, dtype=np.uint64)
    words.sort()
    order = (words & np.uint64((1 << index_bits) - 1)).astype(np.intp)
    words >>= np.uint64(index_bits)  # the sorted keys
    new = np.empty(n, dtype=bool)  # where a distinct key starts
    new[0] = True
    np.not_equal(words[1:], words[:-1], out=new[1:])
    del words
    rank = np.cumsum(new, dtype=_index_type(n))
    rank -= 1
    inverse = np.empty(n, dtype=rank.dtype)
    inverse[order] = rank
    return inverse


def _centroids(points: FloatArray, inverse: np.ndarray, cells: int) -> FloatArray:
    """Each cell's mean point: the sums of ``np.bincount(inverse, weights=column)``, the same bits (one
    sequential sum per cell, in point order), accumulated chunk by chunk with ``np.add.at``: it adds in
    index order too, and takes the int32 inverse and the strided columns as they are, where bincount makes an
    intp copy of the inverse and a contiguous copy of the column (10M points: 152 MB) for each of its calls."""
    d = points.shape[1]
    counts = np.zeros(cells, dtype=np.int64)
    sums = np.zeros((d, cells))
    for start in range(0, points.shape[0], _CHUNK):
        index = inverse[start : start + _CHUNK]
        np.add.at(counts, index, 1)
        for k in range(d):
            np.add.at(sums[k], index, points[start : start + _CHUNK, k])
    return np.ascontiguousarray(sums.T) / counts[:, None]  # C-ordered rows, as the points are


def bounding_diagonal(points: FloatArray) -> float:
    if not points.size:
        return 0.0
    low, high = extent(points)
    return float(np.linalg.norm(high - low))
