"""The common big ``.npy`` of pairs, read in one pass: (N, 4) or (N, 6) little-endian float64 in C order.

The general reader (io.pairs.correspondences) reads the whole file into memory, views it as a table, checks it
and copies each side into C order. Here the file is memory-mapped read-only and walked once in blocks of rows
that are hashed (SHA-256 of every byte, as read_bytes gives) and checked (finite, within COORDINATE_LIMIT: a
block's minimum and maximum say both); the two sides are views of the mapped table, not copies (480 MB of
fresh memory less at 10M pairs). Every sum whose order depends on the layout is taken in the C-ordered bits
(core.geometry.moments' weighted sums; gemm and the column sums do not depend on it), so the document is the general
reader's. Anything else, or any doubt (a NaN, a value beyond the limit, a short file, an unreadable one),
returns None and the general reader reads the file, so errors, ``--nan drop`` and every other layout behave
exactly as before. As with ``np.load(mmap_mode="r")``, a file cut short by another process while the fit
runs ends the process (SIGBUS): the file is read, not copied.
"""

from __future__ import annotations

import hashlib
import mmap
import os
from typing import Any

import numpy as np

from ..files import COORDINATE_LIMIT, open_regular

FAST_FROM_BYTES = 1 << 20  # smaller files: the general reader (microseconds either way)
_BLOCK_ROWS = 1 << 16  # rows hashed and checked per block (3 MB of six float64 columns)
_FLOAT64 = np.dtype(np.float64)  # native: the file's bytes are used as they are


def _header(handle: Any) -> tuple[tuple[int, ...], bool, np.dtype] | None:
    version = np.lib.format.read_magic(handle)
    if version == (1, 0):
        return np.lib.format.read_array_header_1_0(handle)  # type: ignore[no-any-return]
    if version == (2, 0):
        return np.lib.format.read_array_header_2_0(handle)  # type: ignore[no-any-return]
    return None


def read_npy_pairs(path: str) -> tuple[np.ndarray, np.ndarray, str] | None:
    """(source, target, SHA-256 hex) of a plain float64 ``.npy`` of pairs whose values are all finite and
    within the coordinate limit; None for any other file (the caller reads it the general way)."""
    if path == "-":
        return None
    try:
        with open_regular(path) as handle:
            return _read(handle)
    except Exception:  # any problem: the general reader names it
        return None


def _read(handle: Any) -> tuple[np.ndarray, np.ndarray, str] | None:
    size = os.fstat(handle.fileno()).st_size
    if size < FAST_FROM_BYTES:
        return None
    header = _header(handle)
    if header is None:
        return None
    shape, fortran, dtype = header
    if fortran or dtype != _FLOAT64 or len(shape) != 2 or shape[1] not in (4, 6) or shape[0] <= shape[1]:
        return None
    rows, columns = shape
    offset = handle.tell()
    if size - offset < rows * columns * 8:
        return None
    # The file's pages, mapped read-only: hashed, checked and used where they lie (no copy of the table;
    # each side is a strided view, whose sums core.geometry.moments and core.statistics.passes take in the
    # C-ordered bits).
    memory = mmap.mmap(handle.fileno(), size, access=mmap.ACCESS_READ)
    whole = memoryview(memory)
    table = np.frombuffer(memory, dtype=_FLOAT64, count=rows * columns, offset=offset).reshape(rows, columns)
    digest = hashlib.sha256(whole[:offset])
    row_bytes = columns * 8
    low, high = np.inf, -np.inf
    for start in range(0, rows, _BLOCK_ROWS):  # each block hashed and checked while it is in the cache
        block = table[start : start + _BLOCK_ROWS]
        digest.update(whole[offset + start * row_bytes : offset + start * row_bytes + block.nbytes])
        smallest, largest = block.min(), block.max()  # a NaN makes both NaN, an infinity one of them
        if not (np.isfinite(smallest) and np.isfinite(largest)):
            return None
        low, high = min(low, smallest), max(high, largest)
    digest.update(whole[offset + rows * columns * 8 :])  # bytes after the array are part of the file's hash
    whole.release()
    if high > COORDINATE_LIMIT or low < -COORDINATE_LIMIT:
        return None
    d = columns // 2
    return table[:, :d], table[:, d:], digest.hexdigest()
