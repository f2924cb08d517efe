"""A cloud voxelised while it is read: the sums and counts of its points per cell, a chunk at a time, in
at most ``limit`` cells. The grid starts fine and doubles its cell (each cell of level k+1 is exactly
eight of level k: the integer cell coordinates shifted right by one) whenever it would hold more than
``limit`` cells, so the centroids are those of a one-pass grid at the final cell, whatever the order in
which the points came. Chunk tables are reduced on arrival and merged in batches (at most ``limit``
pending cells), so memory stays within a few times ``limit`` cells and each point is sorted once."""

from __future__ import annotations

import numpy as np

_BITS = 21  # bits per axis of a packed cell key (three axes in an int64)
_HALF = 1 << (_BITS - 1)
_MASK = (1 << _BITS) - 1


def _pack(cells: np.ndarray) -> np.ndarray:
    shifted = cells + _HALF
    return (shifted[:, 0] << (2 * _BITS)) | (shifted[:, 1] << _BITS) | shifted[:, 2]


def _unpack(keys: np.ndarray) -> np.ndarray:
    return np.column_stack([(keys >> (2 * _BITS)) & _MASK, (keys >> _BITS) & _MASK, keys & _MASK]) - _HALF


def _reduce(keys: np.ndarray, sums: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One row per distinct key (ascending): the rows' sums and counts added in their order (stable sort)."""
    order = np.argsort(keys, kind="stable")
    keys = keys[order]
    starts = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])
    return keys[starts], np.add.reduceat(sums[order], starts, axis=0), np.add.reduceat(counts[order], starts)


class StreamingGrid:
    """Cell sums of points relative to ``origin`` at ``voxel * 2**level``, in at most ``limit`` cells."""

    def __init__(self, origin: np.ndarray, voxel: float, limit: int) -> None:
        self.origin, self.voxel0, self.limit = np.asarray(origin, dtype=np.float64), float(voxel), int(limit)
        self.level = 0
        self.tables: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # merged table first, then pending
        self.pending = 0

    @property
    def voxel(self) -> float:
        return self.voxel0 * 2.0**self.level

    def add(self, points: np.ndarray) -> None:
        local = points - self.origin
        cells = np.floor(local / self.voxel0).astype(np.int64) >> self.level
        while cells.size and (cells.min() < -_HALF or cells.max() >= _HALF):  # a point beyond the key's range
            self._coarsen()
            cells >>= 1
        keys, sums, counts = _reduce(_pack(cells), local, np.ones(local.shape[0], dtype=np.int64))
        self.tables.append((keys, sums, counts))
        self.pending += keys.shape[0]
        if self.pending > self.limit:
            self._merge()

    def _merge(self) -> None:
        if len(self.tables) > 1:
            keys, sums, counts = (np.concatenate([t[i] for t in self.tables]) for i in range(3))
            self.tables = [_reduce(keys, sums, counts)]
        while self.tables and self.tables[0][0].shape[0] > self.limit:
            self._coarsen()
        self.pending = 0

    def _coarsen(self) -> None:
        """Double the cell: every table's keys move to their parent cells, rows of one parent added."""
        self.level += 1
        self.tables = [_reduce(_pack(_unpack(k) >> 1), s, c) for k, s, c in self.tables]
        if len(self.tables) > 1:
            keys, sums, counts = (np.concatenate([t[i] for t in self.tables]) for i in range(3))
            self.tables = [_reduce(keys, sums, counts)]
        self.pending = 0

    def centroids(self) -> np.ndarray:
        """The occupied cells' centroids (ascending cell key), in the points' frame."""
        self._merge()
        if not self.tables:
            return np.zeros((0, 3))
        _, sums, counts = self.tables[0]
        return sums / counts[:, None] + self.origin


def starting_voxel(first: np.ndarray, total: int, limit: int) -> float:
    """A cell fine enough that ``total`` points on a surface like ``first``'s (a first chunk) occupy more
    than ``limit`` cells, from which the grid doubles: the cell at which the chunk's bounding box (its two
    widest extents) would hold ``limit`` cells of ``total / limit`` points each, divided by 32. A scan's
    points fill only part of its box (and unevenly: LiDAR is densest near the scanner), so that estimate
    is coarse by a factor of a few; each extra doubling from a finer start costs one pass over at most
    twice ``limit`` cells. Never below 2**-19 of the chunk's extent (the cell key's range)."""
    extent = np.sort(np.ptp(first, axis=0))[::-1] if first.shape[0] > 1 else np.ones(3)
    area = max(float(extent[0] * extent[1]), float(extent[0]) ** 2 * 1e-6, 1e-300)
    density = first.shape[0] / area
    voxel = float(np.sqrt(total / max(limit, 1) / density)) / 32.0
    return max(voxel, float(extent[0]) * 2.0**-19, 1e-12)
