"""Nearest neighbours on a cloud: one k-d tree (pykdtree) behind the three queries the clouds path asks.

pykdtree builds 2.2-2.5x faster than scipy's cKDTree and answers bounded k=1 queries about 5x faster; it
is imported here, not ``scipy.spatial`` (258 ms of imports that two clouds never need). Its queries run
in parallel (OpenMP) over the query points, each query on its own: the answers are the same bytes
whatever the number of threads.
"""

from __future__ import annotations

import numpy as np

from .transform import FloatArray

_BLOCK = 1 << 21  # query points answered at once: bounds the (block, k) result arrays


class NearestTree:
    """A k-d tree over ``points`` (N, d). Queries return (distances, indices) with the indices as intp;
    a query with no point within the bound gets distance ``inf`` and index N (scipy's convention)."""

    def __init__(self, points: FloatArray) -> None:
        from pykdtree.kdtree import KDTree  # a compiled extension: imported when a tree is made

        self.data = np.ascontiguousarray(points, dtype=np.float64)
        self.n = int(self.data.shape[0])
        self._tree = KDTree(self.data) if self.n else None

    def _query(self, queries: FloatArray, k: int, bound: float | None) -> tuple[FloatArray, np.ndarray]:
        q = np.ascontiguousarray(queries, dtype=np.float64)
        m = q.shape[0]
        distances = np.full((m, k), np.inf)
        indices = np.full((m, k), self.n, dtype=np.intp)
        if self._tree is None or m == 0 or k == 0:
            return distances, indices
        upper = None if bound is None or not np.isfinite(bound) else float(bound)
        for start in range(0, m, _BLOCK):
            d, i = self._tree.query(q[start : start + _BLOCK], k=k, distance_upper_bound=upper)
            stop = start + d.shape[0]
            distances[start:stop] = d.reshape(-1, k)
            found = np.isfinite(distances[start:stop])
            indices[start:stop] = np.where(found, i.reshape(-1, k), self.n)
        return distances, indices

    def nearest(self, queries: FloatArray, bound: float | None = None) -> tuple[FloatArray, np.ndarray]:
        """Each query's nearest point: (distances (M,), indices (M,)); only points nearer than ``bound``
        count (``None``: no bound)."""
        distances, indices = self._query(queries, 1, bound)
        return distances[:, 0], indices[:, 0]

    def neighbourhoods(self, queries: FloatArray, k: int, radius: float | None) -> tuple[FloatArray, np.ndarray]:
        """Hybrid search: each query's (at most) ``k`` nearest points nearer than ``radius``, nearest
        first, as (M, min(k, N)) arrays."""
        return self._query(queries, min(k, self.n), radius)


def nearest_distances(tree: NearestTree, queries: FloatArray, near: float, exact: bool = True) -> FloatArray:
    """Distance from each query to the nearest point of ``tree``.

    One bounded pass answers the queries within ``near`` (cheap: the search stops at the bound). With
    ``exact`` the rest (the part of a scan outside the overlap) are answered by an unbounded pass on the
    same tree; without it they stay ``inf``: the statistics only use the points within ``near``.
    """
    distances, _ = tree.nearest(queries, near * (1.0 + 1e-9))  # a hair past: a point at exactly ``near`` is found
    far = ~np.isfinite(distances)
    if exact and far.any():
        distances[far] = tree.nearest(queries[far])[0]
    return distances
