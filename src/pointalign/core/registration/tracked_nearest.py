"""Nearest neighbours of a query set that moves a little from one call to the next (ICP's source under one
pose after another): the previous answer is kept where the triangle inequality proves it still right, and
only the other queries go to the k-d tree. Every answer is the one ``NearestTree.nearest`` gives.

For a query whose nearest point ``c`` was at distance d1 and whose second nearest at d2: after the query moves
by s, every other point is at least d2 - s away, so ``c`` is still the one nearest point when its new distance
is below d2 - s (a lower bound carried from call to call, each move taken off). A query with no point within
the search distance ``r`` keeps ``r - s`` as a lower bound of every point's distance: while that stays at or
above the new search distance, it still finds none. Late in an ICP level the pose moves by micrometres and
nearly every query is proved this way (the fine level of the 1M-point LiDAR pair: 55 % at its second step,
98 % at its last), so a step queries the tree for a few hundred points instead of 15k.

The new distance is computed as pykdtree computes it (the squared coordinate differences added axis by axis,
then the square root), so it is the same double; queries within a relative 1e-9 of a bound are given to the
tree, so rounding never decides an answer."""

from __future__ import annotations

import numpy as np

from ..geometry.transform import FloatArray
from .nearest import NearestTree

_MARGIN = 1e-9  # relative: a proof needs this much room (far above the rounding of the distances)


class TrackedNearest:
    """``nearest(queries, bound)`` of one set of queries (the same rows each call, moved), on ``tree``."""

    def __init__(self, tree: NearestTree) -> None:
        self.tree = tree
        self._last: FloatArray | None = None  # the queries at the last call
        self._index = np.empty(0, dtype=np.intp)  # each query's nearest point then (tree.n: none within _bound)
        self._bound = np.empty(0)  # a lower bound of the distance to every other point (all, for tree.n)

    def nearest(self, queries: FloatArray, bound: float) -> tuple[FloatArray, np.ndarray]:
        """What ``tree.nearest(queries, bound)`` returns (the same distances and indices)."""
        q = np.ascontiguousarray(queries, dtype=np.float64)
        n = self.tree.n
        if self._last is None or self._last.shape != q.shape or n < 2 or not np.isfinite(bound):
            return self._ask(q, np.arange(q.shape[0]), bound, fresh=True)
        moved = _norm(q - self._last)
        self._bound -= moved * (1.0 + _MARGIN)
        distances = np.full(q.shape[0], np.inf)
        indices = np.full(q.shape[0], n, dtype=np.intp)
        has = self._index < n
        at = np.flatnonzero(has)
        squared = _squared(q[at] - self.tree.data[self._index[at]])
        near = np.sqrt(squared)
        limit = bound * bound
        proved = (near * (1.0 + _MARGIN) < self._bound[at]) & (np.abs(squared - limit) > _MARGIN * limit)
        inside = proved & (squared < limit)  # pykdtree finds a point only strictly within the bound
        distances[at[inside]] = near[inside]
        indices[at[inside]] = self._index[at[inside]]
        # no point within the last search distance, and still none within this one
        none = np.flatnonzero(~has)
        empty = self._bound[none] >= bound * (1.0 + _MARGIN)
        rest = np.concatenate([at[~proved], none[~empty]])
        if rest.size:
            rest.sort()
            found, index = self._ask(q[rest], rest, bound)
            distances[rest], indices[rest] = found, index
        self._last = q.copy()
        return distances, indices

    def _ask(self, q: FloatArray, rows: np.ndarray, bound: float, fresh: bool = False) -> tuple[FloatArray, np.ndarray]:
        """The tree's two nearest points within ``bound`` of ``q`` (the queries ``rows``): the answer, and the
        state for the next call."""
        found, index = self.tree.neighbourhoods(q, 2, bound)
        if fresh:
            self._last = q.copy()
            self._index = np.full(q.shape[0], self.tree.n, dtype=np.intp)
            self._bound = np.zeros(q.shape[0])
        if found.shape[1] < 2:  # a tree of one point
            self._last = None
            return found[:, 0], index[:, 0]
        first, nearest = found[:, 0], index[:, 0]
        tie = np.flatnonzero(np.isfinite(first) & (found[:, 1] == first))
        if tie.size:  # two points equally near: the one a single-neighbour query names (pykdtree's order of search)
            first[tie], nearest[tie] = self.tree.nearest(q[tie], bound)
        self._index[rows] = nearest
        # the second point's distance (none: at least the search distance); none at all: at least that for every point
        self._bound[rows] = np.where(np.isfinite(found[:, 1]), found[:, 1], bound)
        return first, nearest


def _squared(difference: FloatArray) -> FloatArray:
    """Squared lengths of the rows, added axis by axis as pykdtree adds them."""
    total = difference[:, 0] * difference[:, 0]
    for axis in range(1, difference.shape[1]):
        total += difference[:, axis] * difference[:, axis]
    return total


def _norm(difference: FloatArray) -> FloatArray:
    return np.sqrt(_squared(difference))
