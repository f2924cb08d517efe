"""The source moved by a pose and its residuals against the target's tree, for one pose after another
(the registration's answer, then any fallback pose the verification tries).

The source is put in Z-order once; each pose moves it in that order (a rigid motion keeps near points
near), so the residual pass queries the target's tree in a cache-friendly order without sorting 10M
queries again, and the verification's backward overlap (pipeline/verify/backward_overlap.py) reads the same
moved points, already in order. Every answer is each point's own exact distance: the order changes the
speed, never the numbers.
"""

from __future__ import annotations

import threading

import numpy as np

from ...core.geometry.moments import rowwise
from ...core.geometry.transform import Transform
from ...core.registration.nearest import NearestTree, z_order
from ...core.statistics.passes import blocks

_CHUNK = 1 << 18  # points moved at once: the temporaries stay a few MB
_EARLY = 1 << 20  # from this many source points on, the sort and gather run early, on a second thread


class MovedSource:
    """``source`` (N, d) in the registration's local frame, moved by one pose at a time."""

    def __init__(self, source: np.ndarray, early: bool = False) -> None:
        """``early``: sort and gather the source on a second thread now (numpy releases the GIL), while the
        caller builds the target's tree and registers; the first pose then only moves the gathered points."""
        self.source = source
        self.n = int(source.shape[0])
        self._order: np.ndarray | None = None
        self._ordered = False
        self._pose: Transform | None = None
        self._moved: np.ndarray | None = None  # the moved points, or (``_pose`` None) the source in Z-order
        self._early: threading.Thread | None = None
        self._failure: BaseException | None = None
        if early and self.n >= _EARLY:
            self._early = threading.Thread(target=self._gather, daemon=True)
            self._early.start()

    def _gather(self) -> None:
        try:
            order = self.order()
            if order is not None:
                gathered = np.empty_like(self.source, dtype=np.float64)
                for start in range(0, self.n, _CHUNK):
                    gathered[start : start + _CHUNK] = np.take(self.source, order[start : start + _CHUNK], axis=0)
                self._moved = gathered
        except BaseException as exc:  # raised again where the points are needed
            self._failure = exc

    def _wait(self) -> None:
        if self._early is not None:
            self._early.join()
            self._early = None
            if self._failure is not None:
                raise self._failure

    def order(self) -> np.ndarray | None:
        """The source's Z-order (None: the points stay as they are, too few to sort)."""
        if self._early is not None and threading.current_thread() is not self._early:
            self._wait()
        if not self._ordered:
            self._order, self._ordered = z_order(self.source), True
        return self._order

    def moved(self, pose: Transform) -> np.ndarray:
        """The source points moved by ``pose``, in Z-order."""
        self._wait()
        if self._pose is not pose:
            order = self.order()
            gathered = self._pose is None and self._moved is not None  # the early thread's gathered source
            moved = self._moved if self._moved is not None else np.empty_like(self.source, dtype=np.float64)
            for start, stop in blocks(self.n, _CHUNK):  # never a one-row product: the same bits as pose.apply
                if gathered:
                    rows = moved[start:stop]
                else:
                    rows = self.source[start:stop] if order is None else np.take(self.source, order[start:stop], axis=0)
                _apply(pose, rows, moved[start:stop])
            self._pose, self._moved = pose, moved
        assert self._moved is not None
        return self._moved

    def distances(self, tree: NearestTree, pose: Transform, near: float, exact: bool = True) -> np.ndarray:
        """Each source point's distance to the nearest target point (``tree``), in the source's order.

        One bounded pass answers the points within ``near`` (the search stops at the bound); with
        ``exact`` the rest (the part of a scan outside the overlap) are answered by an unbounded pass on the
        same tree; without it they stay ``inf``: the statistics only use the points within ``near``."""
        if self.n >= _EARLY:
            release_free_memory()  # the peak of a big run comes next: the residual pass and the verification
        moved, order = self.moved(pose), self.order()
        bound = near * (1.0 + 1e-9)  # a hair past: a point at exactly ``near`` is found
        if order is None:
            distances = tree.distances(moved, bound, coherent=True)
        else:  # block by block, each block's answers put straight in the caller's order
            distances = np.empty(self.n)
            for start in range(0, self.n, _CHUNK):
                stop = min(self.n, start + _CHUNK)
                distances[order[start:stop]] = tree.distances(moved[start:stop], bound, coherent=True)
        far = np.flatnonzero(~np.isfinite(distances))
        if exact and far.size:
            distances[far] = tree.distances(self.rows(pose, far))
        return distances

    def rows(self, pose: Transform, index: np.ndarray) -> np.ndarray:
        """The moved points of the source points ``index`` (the caller's numbering)."""
        moved, order = self.moved(pose), self.order()
        if order is None:
            return moved[index]
        wanted = np.zeros(self.n, dtype=bool)
        wanted[index] = True
        at = np.flatnonzero(wanted[order])  # where the wanted points sit in Z-order...
        at = at[np.argsort(order[at], kind="stable")]  # ...listed by their own number
        return moved[at[np.searchsorted(order[at], index)]]

    def release(self) -> None:
        """Drop the moved points (the Z-order stays)."""
        self._wait()
        self._pose = self._moved = None


def _apply(pose: Transform, points: np.ndarray, out: np.ndarray) -> None:
    """``out[:] = pose.apply(points)``, the same numbers (the same product, then the same additions), with
    the translation added over long rows (``rowwise``) instead of a 3-long broadcast."""
    np.matmul(np.asarray(points, dtype=np.float64), (pose.scale * pose.rotation).T, out=out)
    rowwise(np.add, out, pose.translation, out=out)


def release_free_memory() -> None:
    """Give the C heap's free memory back to the system (glibc's ``malloc_trim``; elsewhere nothing).

    numpy's temporaries of a few MB come from the heap, and glibc keeps what they free for reuse: after
    the grids and the ICP of two 10M-point clouds that is about 110 MB, still counted as resident. The
    same call as dask.distributed's worker memory trimming (``ctypes.CDLL("libc.so.6").malloc_trim(0)``).
    """
    import ctypes
    import sys

    if not sys.platform.startswith("linux"):
        return
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):  # musl and other C libraries: no malloc_trim
        pass
