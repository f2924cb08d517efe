"""How many cells of a voxel grid a point set occupies, for one voxel after another (the automatic voxel's
bisection): the count ``core.geometry.sampling.voxel_downsample`` would give, without its centroids and inverse."""

from __future__ import annotations

import numpy as np

from .moments import rowwise
from .sampling import extent
from .transform import FloatArray


class OccupiedCells:
    """``points`` (N, d) shifted once to their lowest corner, as ``voxel_downsample`` shifts them; each count
    then only divides, floors and counts the distinct cells (a sort of N integers).

    The cells are the same numbers as ``voxel_downsample``'s (``floor((p - origin) / voxel)``, the same
    subtraction and division), so the count is the same for every voxel; at 200k points a count costs a third
    of a full downsample (no centroids, no dense cell flags and their running sum)."""

    def __init__(self, points: FloatArray) -> None:
        self.n, self.d = int(points.shape[0]), int(points.shape[1])
        self.shifted = rowwise(np.subtract, points, extent(points)[0]) if self.n else points
        self._cells = np.empty(self.shifted.shape, dtype=np.int64)

    def count(self, voxel: float) -> int:
        """The number of occupied cells of a ``voxel``-sized grid."""
        if self.n == 0:
            return 0
        scaled = self.shifted / voxel
        np.floor(scaled, out=scaled)
        cells = self._cells
        cells[...] = scaled
        del scaled
        # the cells' row-major key (as np.ravel_multi_index): distinct cells have distinct keys
        extent_cells = np.array([cells[:, k].max() for k in range(self.d)]) + 1  # column by column: faster
        if float(np.prod(extent_cells.astype(float))) >= 2.0**62:  # too many cells for one integer key
            return int(np.unique(cells, axis=0).shape[0])
        keys = cells[:, 0].copy()
        for axis in range(1, self.d):
            keys *= extent_cells[axis]
            keys += cells[:, axis]
        keys.sort()
        return int(np.count_nonzero(keys[1:] != keys[:-1])) + 1
