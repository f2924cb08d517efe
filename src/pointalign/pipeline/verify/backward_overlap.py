"""Which of a few thousand query points have a point of a big cloud within a distance: the answers a k-d tree
of the whole cloud gives, without building one (10M points: 0.7 s and 40 MB for 6000 queries).

A k-d tree's bounded query (core.registration.nearest, pykdtree) finds a point for a query exactly when some
point's squared
distance is below the bound's square; the distance it reports is then at most the bound. So:

1. a query that finds a point in a strided sample of the cloud finds one in the whole cloud;
2. for the others, every point within the bound of one of them lies in its cell or a neighbouring one of a grid
   whose cells are at least the bound wide: a tree of just those points gives the whole cloud's answers.

Step 1 settles the queries in the overlap (most of them), step 2 is one pass over the cloud's coordinates.
"""

from __future__ import annotations

import numpy as np

from ...core.registration.nearest import NearestTree

WHOLE_TREE_BELOW = 1_000_000  # points: a smaller cloud gets its one tree
_SAMPLE_STRIDE = 16  # step 1's sample: every 16th point
_GRID_CELLS = 256  # step 2's grid: at most this many cells along each axis (a 16M-flag grid at most)
_CHUNK = 1 << 18  # points given cells at once: the temporaries stay a few MB
_MARGIN = 1e-6  # cells this much wider than the bound: rounding can never move a near point two cells away


def within(cloud: np.ndarray, queries: np.ndarray, distance: float, coherent: bool = False) -> np.ndarray:
    """For each query, whether a point of ``cloud`` lies within ``distance`` as the bounded nearest-neighbour
    query of a k-d tree of ``cloud`` answers it (``NearestTree(cloud).nearest(queries, distance)`` finite).
    ``coherent``: the cloud's points are already in a local order (core.registration.nearest's Z-order, say)."""
    n = cloud.shape[0]
    if n < WHOLE_TREE_BELOW or queries.shape[0] == 0:
        return np.isfinite(NearestTree(cloud, coherent=coherent).nearest(queries, distance)[0])
    found = np.isfinite(NearestTree(cloud[::_SAMPLE_STRIDE], coherent=coherent).nearest(queries, distance)[0])
    rest = np.flatnonzero(~found)
    if rest.size:
        near = _near_cells(cloud, queries[rest], distance)
        if near.size:
            tree = NearestTree(cloud[near], coherent=coherent)
            found[rest] = np.isfinite(tree.nearest(queries[rest], distance)[0])
    return found


def _near_cells(cloud: np.ndarray, queries: np.ndarray, distance: float) -> np.ndarray:
    """The indices of the points of ``cloud`` in the cells (of a grid at least ``distance`` wide over the
    queries' box) of the queries and their neighbours: every point within ``distance`` of a query is among
    them. Cells beyond the box are clipped onto a border of unmarked cells around it."""
    d = cloud.shape[1]
    low, high = queries.min(axis=0), queries.max(axis=0)
    cell = max(distance * (1.0 + _MARGIN), float((high - low).max()) / (_GRID_CELLS - 4), 1e-300)
    origin = low - 2.0 * cell  # the queries' cells start at 2: their neighbours at 1, the border at 0
    shape = np.floor((high - origin) / cell).astype(np.int64) + 3
    strides = np.cumprod(np.concatenate([[1], shape[::-1][:-1]]))[::-1]  # a cell's row-major flat index
    marked = np.zeros(int(np.prod(shape)), dtype=bool)
    scale = 1.0 / cell
    query_cells = np.floor((queries - origin) * scale).astype(np.int64)
    for offset in np.ndindex(*([3] * d)):  # each query's cell and its 3**d - 1 neighbours
        marked[(query_cells + np.array(offset) - 1) @ strides] = True
    picked = []
    for start in range(0, cloud.shape[0], _CHUNK):
        block = cloud[start : start + _CHUNK]
        key = np.zeros(block.shape[0], dtype=np.int64)
        for k in range(d):
            axis = (block[:, k] - origin[k]) * scale
            np.clip(axis, 0.0, float(shape[k] - 1), out=axis)  # beyond the box: the border (never marked)
            key += axis.astype(np.int64) * strides[k]
        picked.append(start + np.flatnonzero(marked[key]))
    return np.concatenate(picked) if picked else np.zeros(0, dtype=np.intp)
