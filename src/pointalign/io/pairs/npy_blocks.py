"""The common big ``.npy`` of pairs, read in one pass: (N, 4) or (N, 6) little-endian float64 in C order.

The general reader (io.pairs.correspondences) reads the whole file into memory, views it as a table, checks it
and copies each side into C order: three full-size passes and a temporary as large as the file. Here the file
is read in blocks of rows into one small buffer that is hashed (SHA-256 of every byte, as read_bytes gives),
checked (finite, within COORDINATE_LIMIT: a block's minimum and maximum say both) and split straight into
the two C-ordered sides. Anything else, or any doubt (a NaN, a value beyond the limit, a short file, an
unreadable one), returns None and the general reader reads the file, so errors, ``--nan drop`` and every
other layout behave exactly as before.
"""

from __future__ import annotations

import hashlib
import os
from typing import Any

import numpy as np

from ..files import COORDINATE_LIMIT, open_regular

FAST_FROM_BYTES = 1 << 20  # smaller files: the general reader (microseconds either way)
_BLOCK_ROWS = 1 << 16  # rows read per block (3 MB of six float64 columns)
_FLOAT64 = np.dtype(np.float64)  # native: the buffer's bytes are used as they are


def _header(handle: Any) -> tuple[tuple[int, ...], bool, np.dtype] | None:
    version = np.lib.format.read_magic(handle)
    if version == (1, 0):
        return np.lib.format.read_array_header_1_0(handle)  # type: ignore[no-any-return]
    if version == (2, 0):
        return np.lib.format.read_array_header_2_0(handle)  # type: ignore[no-any-return]
    return None


def _read_into(handle: Any, view: memoryview) -> int:
    """Fill ``view`` from ``handle`` (short reads repeated); the bytes read (fewer only at the end)."""
    got = 0
    while got < len(view):
        count = handle.readinto(view[got:])
        if not count:
            break
        got += count
    return got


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
    handle.seek(0)
    digest = hashlib.sha256(handle.read(offset))
    d = columns // 2
    source, target = np.empty((rows, d)), np.empty((rows, d))
    buffer = np.empty((min(rows, _BLOCK_ROWS), columns))
    view = buffer.data.cast("B")
    item = np.dtype((np.void, 8 * d))  # the bytes of one side of one row, copied as they are
    source_rows, target_rows = source.view(item).reshape(rows), target.view(item).reshape(rows)
    buffer_rows = buffer.view(item).reshape(-1, 2)
    low, high = np.inf, -np.inf
    for start in range(0, rows, _BLOCK_ROWS):
        count = min(_BLOCK_ROWS, rows - start)
        wanted = count * columns * 8
        if _read_into(handle, view[:wanted]) != wanted:
            return None
        digest.update(view[:wanted])
        block = buffer[:count]
        smallest, largest = block.min(), block.max()  # a NaN makes both NaN, an infinity one of them
        if not (np.isfinite(smallest) and np.isfinite(largest)):
            return None
        low, high = min(low, smallest), max(high, largest)
        rows_of = buffer_rows[:count]  # each row as two d-float items: one strided copy per side, not per value
        source_rows[start : start + count] = rows_of[:, 0]
        target_rows[start : start + count] = rows_of[:, 1]
    while True:  # bytes after the array are not read by numpy, but they are part of the file's hash
        count = handle.readinto(view)
        if not count:
            break
        digest.update(view[:count])
    if high > COORDINATE_LIMIT or low < -COORDINATE_LIMIT:
        return None
    return source, target, digest.hexdigest()
