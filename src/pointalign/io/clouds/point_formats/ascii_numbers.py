"""The fast path of the ascii cloud readers (PLY, PCD): numpy's C parser on rows of numbers."""

from __future__ import annotations

import io
import warnings

import numpy as np


def number_rows(text: bytes, rows: int, width: int) -> np.ndarray | None:
    """The first ``rows`` lines of ``text`` as a (rows, width) float64 table, or None when they are not
    exactly that: the reader's careful, line-by-line path then names the line and column of the problem."""
    if rows > text.count(b"\n") + 1:  # fewer lines than rows: never let max_rows size an allocation
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # no rows at all: the careful path says so
            table = np.loadtxt(io.BytesIO(text), dtype=np.float64, ndmin=2, max_rows=rows, comments=None)
    except ValueError:
        return None
    return table if table.shape == (rows, width) else None
