"""Whole-array expressions of the pairs path computed in cache-sized blocks, with the same bits.

A 10M-pair fit is memory-bound: each whole-array temporary is a fresh 80-240 MB that the kernel must
fault in and zero, and each numpy expression a pass over memory. The functions here walk the arrays once,
in blocks of ``BLOCK`` rows that stay in the cache, and give exactly the numbers of the expressions they
replace (each says which, and why the bits cannot differ):

- elementwise operations (``+``, ``-``, ``*``, ``sqrt``, ``abs``, ``maximum``) round each element on its own;
- ``x @ M`` with a (d, d) ``M`` forms each row from that row alone (BLAS gemm, the same kernel for every
  block of a multiple of its tile height, and for the tail; but never a one-row block, which numpy hands to
  gemv: :func:`blocks`; tests compare against the whole-array product);
- ``np.add.reduce`` of a contiguous 1-D array is numpy's pairwise sum, whose recursion splits ``n`` at
  ``n // 2`` rounded down to a multiple of 8: :func:`pairwise_sum` follows the same splits down to blocks
  and lets numpy sum those, so the tree, and the sum, are the same;
- ``np.add.reduce(x, axis=0)`` of a C-ordered (n, d) array adds the rows one after the other (numpy's
  inner loop runs along a row): :func:`row_sums` makes the same additions, in the same order, with
  ``np.add.accumulate`` down each column;
- min and max do not depend on the order of their operands.
"""

from __future__ import annotations

import mmap
import threading
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

from ..geometry.transform import FloatArray, Transform

BLOCK = 1 << 16  # rows per block: a (65536, 3) float64 block is 1.5 MB
_PAIRWISE_LEAF = 1 << 16  # numpy's pairwise sum below this many values is left to numpy
_TILE = 1024  # row groups for the column-wise min/max (see column_reach)


_POPULATE_FROM = 1 << 24  # bytes: smaller arrays come from numpy's allocator (its cache, glibc's heap)
_POPULATE = getattr(mmap, "MAP_POPULATE", 0)  # Linux
_SPARE: list[FloatArray] = []  # a buffer that a pass is done with, for the next that needs that shape
_RECYCLING = [0]  # inside recycling(): released buffers are kept for the next populated() of their shape
_SPARE_LOCK = threading.Lock()


def populated(shape: int | tuple[int, ...]) -> FloatArray:
    """``np.empty(shape)`` (float64) for an array that is about to be written whole. Inside
    :func:`recycling`, a buffer of that shape that a pass released is handed on (no fresh memory: each
    fresh page costs a fault and the kernel's zeroing, about 0.5-1 s of CPU per GB on this machine);
    else, from 16 MiB on, its pages are mapped in one call (``MAP_POPULATE``) instead of one page fault per
    4 KiB on first touch (240 MB: 0.12-0.14 s of CPU instead of 0.17-0.19 s, measured 2026-12-22 at
    load 16). The values are the same either way: only where the memory comes from differs."""
    shape = (shape,) if isinstance(shape, int) else tuple(shape)
    with _SPARE_LOCK:  # use cases on other threads share the slot
        if _SPARE and _SPARE[0].shape == shape:
            return _SPARE.pop()
    count = int(np.prod(shape, dtype=np.int64))
    if not _POPULATE or count * 8 < _POPULATE_FROM:
        return np.empty(shape)
    try:
        memory = mmap.mmap(-1, count * 8, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS | _POPULATE)
    except OSError:  # no memory for it now: numpy's allocator says so in its own words
        return np.empty(shape)
    return np.frombuffer(memory, dtype=np.float64, count=count).reshape(shape)


def release(buffer: FloatArray) -> None:
    """``buffer`` is no longer used by its caller: inside :func:`recycling` the next :func:`populated` of
    its shape may have it (only the last one released is kept)."""
    with _SPARE_LOCK:
        if _RECYCLING[0]:
            _SPARE[:] = [buffer]


@contextmanager
def recycling() -> Iterator[None]:
    """A use case that passes one big buffer from stage to stage (the fit's copy of the points to the
    adjustment's residuals); nothing is kept after it."""
    with _SPARE_LOCK:
        _RECYCLING[0] += 1
    try:
        yield
    finally:
        with _SPARE_LOCK:
            _RECYCLING[0] -= 1
            if not _RECYCLING[0]:
                _SPARE.clear()


def recycling_active() -> bool:
    """Inside :func:`recycling`: the pairs use case, whose strided views stand for C-ordered sides."""
    return bool(_RECYCLING[0])


def rows_of(points: FloatArray) -> np.ndarray:
    """(n,) items of ``d`` float64 each, one per row of (n, d) points whose rows are contiguous (a strided
    view of a wider table): a copy of the points is then one strided copy of n items, not n loops of d."""
    return points.view(np.dtype((np.void, 8 * points.shape[1]))).reshape(points.shape[0])


def row_strided(points: object) -> bool:
    """(n, d) float64 points whose rows are contiguous, C-ordered or a view of a wider C-ordered table."""
    return (
        isinstance(points, np.ndarray)
        and points.dtype == np.float64
        and points.ndim == 2
        and points.strides[1] == 8
        and points.strides[0] >= 8 * points.shape[1]
        and points.strides[0] % 8 == 0
    )


def blocks(n: int, size: int = BLOCK) -> list[tuple[int, int]]:
    """(start, end) of ``size``-row blocks of ``n`` rows, the last one of at least two rows: numpy answers a
    one-row product by another kernel (gemv), whose rounding differs from gemm's."""
    starts = list(range(0, n, size))
    if not starts:
        return []
    if len(starts) > 1 and n - starts[-1] < 2:
        starts.pop()
    return list(zip(starts, [*starts[1:], n], strict=True))


def _add_rows(block: FloatArray, offset: FloatArray) -> None:
    """``block += offset`` for (m, d) rows and a d-vector, over rows of ``_TILE`` points against a tiled
    offset (a d-long inner loop is slow); the same elementwise additions."""
    m, d = block.shape
    bulk = (m // _TILE) * _TILE
    if bulk:
        view = block[:bulk].reshape(-1, d * _TILE)
        np.add(view, np.tile(offset, _TILE), out=view)
    if bulk < m:
        np.add(block[bulk:], offset, out=block[bulk:])


def residuals_and_squares(
    transform: Transform, source: FloatArray, target: FloatArray, out: FloatArray, squares: FloatArray
) -> None:
    """``out = target - (source @ (s R)^T + t)`` and ``squares = einsum("ij,ij->i", out, out)`` in one pass
    (C-ordered float64 inputs; ``out`` (n, d) and ``squares`` (n,) C-ordered, ``out`` may hold anything)."""
    n = source.shape[0]
    matrix = (transform.scale * transform.rotation).T
    translation = np.asarray(transform.translation, dtype=np.float64)
    for start, end in blocks(n):
        block = out[start:end]
        np.matmul(source[start:end], matrix, out=block)
        _add_rows(block, translation)
        np.subtract(target[start:end], block, out=block)
        np.einsum("ij,ij->i", block, block, out=squares[start:end])


def row_sums(points: FloatArray, scratch: FloatArray | None = None) -> FloatArray:
    """``np.add.reduce(points, axis=0)`` of (n, d) float64 points: the rows added in order
    (x_0 + x_1 + ...), as ``np.add.accumulate`` down each column makes them (numpy's own loop runs d values
    per call: slow). ``scratch`` is any (n,) float64 buffer for the running sums (its values are lost)."""
    n, d = points.shape
    if n == 0:
        return np.zeros(d)  # numpy's sum of no rows
    running = np.empty(n) if scratch is None else scratch
    sums = np.empty(d)
    for j in range(d):
        np.add.accumulate(points[:, j], out=running)
        sums[j] = running[n - 1]
    return sums


def column_reach(points: FloatArray) -> FloatArray:
    """``np.maximum(-points.min(axis=0), points.max(axis=0))`` for (n, d) C-ordered points (n > 0), over rows
    of ``_TILE`` points (min and max are exact, in any order)."""
    n, d = points.shape
    bulk = (n // _TILE) * _TILE
    lows, highs = [], []
    if bulk:
        view = points[:bulk].reshape(-1, d * _TILE)
        lows.append(view.min(axis=0).reshape(_TILE, d).min(axis=0))
        highs.append(view.max(axis=0).reshape(_TILE, d).max(axis=0))
    if bulk < n:
        lows.append(points[bulk:].min(axis=0))
        highs.append(points[bulk:].max(axis=0))
    low = np.min(lows, axis=0)
    high = np.max(highs, axis=0)
    return np.maximum(-low, high)


def pairwise_leaves(n: int) -> list[tuple[int, int]]:
    """The (start, end) of the leaves of numpy's pairwise-sum tree of ``n`` values cut at ``_PAIRWISE_LEAF``,
    in order."""
    leaves: list[tuple[int, int]] = []

    def split(start: int, count: int) -> None:
        if count <= _PAIRWISE_LEAF:
            leaves.append((start, start + count))
            return
        half = count // 2
        half -= half % 8
        split(start, half)
        split(start + half, count - half)

    split(0, n)
    return leaves


def combine_leaves(n: int, sums: list[float]) -> float:
    """The pairwise sum of ``n`` values from its leaves' sums (:func:`pairwise_leaves`' order)."""
    values = iter(sums)

    def total(count: int) -> float:
        if count <= _PAIRWISE_LEAF:
            return next(values)
        half = count // 2
        half -= half % 8
        left = total(half)
        return left + total(count - half)

    return total(n)
