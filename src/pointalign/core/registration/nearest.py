"""Nearest neighbours on a cloud: one k-d tree (pykdtree) behind the three queries the clouds path asks.

pykdtree builds 2.2-2.5x faster than scipy's cKDTree and answers bounded k=1 queries about 5x faster; it
is imported here, not ``scipy.spatial`` (258 ms of imports that two clouds never need). Its queries run
in parallel (OpenMP) over the query points, each query on its own: the answers are the same bytes
whatever the number of threads.
"""

from __future__ import annotations

import numpy as np

from ..geometry.sampling import extent
from ..geometry.transform import FloatArray

_BLOCK = 1 << 20  # query points answered at once: bounds the (block, k) gathers and result arrays
_CHUNK = 1 << 15  # points given Morton codes at once: the four buffers stay in the core's cache (1M: 35 -> 30 ms
# against 256k at once, 55 ms with a temporary array per operation)
_ORDERED = 4096  # from this many points (data or queries) on, they are put in Z-order first
_SERIAL = 100_000  # fewer (query, neighbour) answers than this run on one thread: a team of threads costs more
# (15k bounded k=1 queries, an ICP step: 0.9 s of CPU on one thread, 2.1 s on two on a busy machine, where the
# idle threads of pykdtree's OpenMP team spin after each query)

# Morton (Z-order) codes: each coordinate's bits spread apart, then interleaved (Morton 1966).
_SPREAD = {  # dimension: (bits per coordinate, the (shift, mask) steps that spread them)
    3: (
        21,
        ((32, 0x1F00000000FFFF), (16, 0x1F0000FF0000FF), (8, 0x100F00F00F00F00F), (4, 0x10C30C30C30C30C3),
         (2, 0x1249249249249249)),
    ),
    2: (
        32,
        ((16, 0x0000FFFF0000FFFF), (8, 0x00FF00FF00FF00FF), (4, 0x0F0F0F0F0F0F0F0F), (2, 0x3333333333333333),
         (1, 0x5555555555555555)),
    ),
}  # fmt: skip


def z_order(points: FloatArray) -> np.ndarray | None:
    """A permutation that puts 2-D or 3-D points in Z-order (near points near each other in memory), or
    None for other dimensions and few points. A k-d tree walks its data and its queries by locality: in
    scan or random order, a million queries on a million points take 3.5-6x the CPU (cache misses).

    Each point's key is its Morton code above its own index, in one 64-bit word: the keys are distinct, so
    any sort gives the one order (points of one code in index order, as a stable sort of the codes would),
    and numpy's vectorised sort of plain integers takes a tenth of an argsort's time (10M points: 0.1 s
    against 1.5 s). The code keeps as many bits per coordinate as the index leaves (21 up to 2M points in
    3-D, 13 at 10M: cells of a 100 m scene 1.2 cm wide, far below a tree leaf)."""
    n, d = points.shape
    if d not in _SPREAD or n < _ORDERED:
        return None
    index_bits = (n - 1).bit_length()
    most, steps = _SPREAD[d]
    bits = min(most, (64 - index_bits) // d)
    low, high = extent(points)
    span = float((high - low).max())
    scale = (2.0**bits - 1.0) / span if span > 0 else 0.0
    keys = np.empty(n, dtype=np.uint64)
    spread = [(np.uint64(shift), np.uint64(mask)) for shift, mask in _needed(steps, bits)]
    m = min(n, _CHUNK)
    coordinate, x, shifted = np.empty(m), np.empty(m, dtype=np.uint64), np.empty(m, dtype=np.uint64)
    for start in range(0, n, _CHUNK):  # chunks, each operation in place: the buffers stay in cache
        block = points[start : start + _CHUNK]
        k = block.shape[0]
        code, c, xk, sk = keys[start : start + k], coordinate[:k], x[:k], shifted[:k]
        code[:] = 0
        for axis in range(d):
            np.subtract(block[:, axis], low[axis], out=c)
            c *= scale
            xk[:] = c  # truncated to an integer, as astype(np.uint64)
            for shift, mask in spread:
                np.left_shift(xk, shift, out=sk)
                xk |= sk
                xk &= mask
            xk <<= np.uint64(axis)
            code |= xk
        code <<= np.uint64(index_bits)
        code |= np.arange(start, start + k, dtype=np.uint64)
    keys.sort()
    keys &= np.uint64((1 << index_bits) - 1)
    return keys.astype(np.int32 if n < 2**31 else np.intp)


def _needed(steps: tuple[tuple[int, int], ...], bits: int) -> tuple[tuple[int, int], ...]:
    """The spreading steps left once the leading ones that leave every ``bits``-bit value as it is are dropped
    (the mask keeps its low ``bits`` bits, and none of the ``shift``-ed copy): the same codes, fewer passes
    (1M points keep 14 bits, 10M 13: the first of the five steps of 3-D codes is one of them)."""
    low = (1 << bits) - 1
    for at, (shift, mask) in enumerate(steps):
        if mask & low != low or mask & (low << shift):
            return steps[at:]
    return ()


class _Threads:
    """The thread count of pykdtree's OpenMP runtime (found by threadpoolctl, set per query batch)."""

    def __init__(self) -> None:
        from threadpoolctl import ThreadpoolController

        found = ThreadpoolController().lib_controllers
        self.controllers = [c for c in found if c.user_api == "openmp" and "pykdtree" in c.filepath]
        self.default = max([int(c.num_threads) for c in self.controllers] or [1])

    def use(self, count: int) -> None:
        # omp_set_num_threads sets the calling thread's own count (a ctypes call, microseconds): every time,
        # because the features of the two clouds are searched from two threads
        for controller in self.controllers:
            controller.set_num_threads(count)


_threads: _Threads | None = None


def _team(work: int) -> None:
    global _threads
    if _threads is None:
        _threads = _Threads()
    _threads.use(1 if work < _SERIAL else _threads.default)


class NearestTree:
    """A k-d tree over ``points`` (N, d). Queries return (distances, indices) with the indices as intp;
    a query with no point within the bound gets distance ``inf`` and index N (scipy's convention)."""

    def __init__(self, points: FloatArray, coherent: bool = False, leafsize: int = 16) -> None:
        """``coherent``: the points are already in an order where near points sit near each other in
        memory (say a rigid motion of Z-ordered points); the tree takes them as they are. ``leafsize``:
        points per leaf (pykdtree's default 16; larger leaves make a smaller tree, quicker to build, for
        few queries)."""
        from pykdtree.kdtree import KDTree  # a compiled extension: imported when a tree is made

        self.data = np.ascontiguousarray(points, dtype=np.float64)
        self.n = int(self.data.shape[0])
        # The tree holds the points in Z-order; ``_original`` maps its indices back to the caller's.
        self._original = None if coherent else z_order(self.data)
        ordered = self.data if self._original is None else np.take(self.data, self._original, axis=0)  # 2x T[o]
        self._tree = KDTree(ordered, leafsize=leafsize) if self.n else None

    def _query(
        self, queries: FloatArray, k: int, bound: float | None, coherent: bool = False, indices_too: bool = True
    ) -> tuple[FloatArray, np.ndarray | None]:
        q = np.ascontiguousarray(queries, dtype=np.float64)
        m = q.shape[0]
        distances = np.full((m, k), np.inf)
        indices = np.full((m, k), self.n, dtype=np.intp) if indices_too else None
        if self._tree is None or m == 0 or k == 0:
            return distances, indices
        upper = None if bound is None or not np.isfinite(bound) else float(bound)
        _team(m * k)
        # each query is answered on its own: the order changes the speed, not the answers
        order = None if coherent else z_order(q)
        for start in range(0, m, _BLOCK):
            rows = slice(start, min(m, start + _BLOCK)) if order is None else order[start : start + _BLOCK]
            d, i = self._tree.query(q[rows], k=k, distance_upper_bound=upper)
            d = d.reshape(-1, k)
            distances[rows] = d
            if indices is None:
                continue
            found = np.isfinite(d)
            i = i.reshape(-1, k).astype(np.intp)
            if self._original is not None:
                i = self._original[np.where(found, i, 0)]
            indices[rows] = np.where(found, i, self.n)
        return distances, indices

    def nearest(self, queries: FloatArray, bound: float | None = None) -> tuple[FloatArray, np.ndarray]:
        """Each query's nearest point: (distances (M,), indices (M,)); only points nearer than ``bound``
        count (``None``: no bound)."""
        distances, indices = self._query(queries, 1, bound)
        assert indices is not None
        return distances[:, 0], indices[:, 0]

    def distances(self, queries: FloatArray, bound: float | None = None, coherent: bool = False) -> FloatArray:
        """Each query's distance to its nearest point nearer than ``bound`` (else ``inf``), without the
        indices; ``coherent``: the queries are already in a local order (they are not sorted again)."""
        return self._query(queries, 1, bound, coherent, indices_too=False)[0][:, 0]

    def neighbourhoods(self, queries: FloatArray, k: int, radius: float | None) -> tuple[FloatArray, np.ndarray]:
        """Hybrid search: each query's (at most) ``k`` nearest points nearer than ``radius``, nearest
        first, as (M, min(k, N)) arrays."""
        distances, indices = self._query(queries, min(k, self.n), radius)
        assert indices is not None
        return distances, indices


def nearest_distances(tree: NearestTree, queries: FloatArray, near: float, exact: bool = True) -> FloatArray:
    """Distance from each query to the nearest point of ``tree``.

    One bounded pass answers the queries within ``near`` (cheap: the search stops at the bound). With
    ``exact`` the rest (the part of a scan outside the overlap) are answered by an unbounded pass on the
    same tree; without it they stay ``inf``: the statistics only use the points within ``near``.
    """
    distances = tree.distances(queries, near * (1.0 + 1e-9))  # a hair past: a point at exactly ``near`` is found
    far = ~np.isfinite(distances)
    if exact and far.any():
        distances[far] = tree.distances(queries[far])
    return distances
