"""The common big CSV of pairs, taken from polars' own column buffers: the two C-ordered sides filled straight
from each column's chunks, with no (rows, columns) copy of the table and no copy of either side.

Only a file with a header naming source and target coordinates and nothing else that read_pairs uses (no
weight, sigma or id column) is taken here; its numeric columns must all be finite (as io.text_table requires
of a polars parse) and the coordinates within COORDINATE_LIMIT. Anything else returns None, and the same
parse goes the general way (io.text_table's Table), so errors, ``--nan`` and every layout behave as before.
"""

from __future__ import annotations

import numpy as np

from .columns import find_named
from .files import COORDINATE_LIMIT
from .text_table import PolarsParse


def _column_chunks(parse: PolarsParse, index: int) -> list[np.ndarray]:
    series = parse.frame.get_column(parse.columns[index])
    return [chunk.to_numpy() for chunk in series.get_chunks()]  # float64 without nulls: views, no copy


def _finite_range(chunks: list[np.ndarray]) -> tuple[float, float] | None:
    """(min, max) over the chunks, or None when a value is NaN (a null reads as NaN) or infinite."""
    low, high = np.inf, -np.inf
    for chunk in chunks:
        if chunk.shape[0] == 0:
            continue
        smallest, largest = float(chunk.min()), float(chunk.max())  # a NaN makes both NaN
        if not (np.isfinite(smallest) and np.isfinite(largest)):
            return None
        low, high = min(low, smallest), max(high, largest)
    return low, high


def pairs_from_parse(parse: PolarsParse, layout: list[int]) -> tuple[np.ndarray, np.ndarray] | None:
    """(source, target) from the coordinate columns ``layout`` (source then target) of a polars parse, or
    None (a non-finite cell in any numeric column, or a coordinate beyond the limit)."""
    rows = parse.frame.height
    d = len(layout) // 2
    chunks = {i: _column_chunks(parse, i) for i in range(len(parse.columns)) if i not in parse.text_idx}
    ranges = {i: _finite_range(c) for i, c in chunks.items()}
    if any(r is None for r in ranges.values()):
        return None
    if any(ranges[i][1] > COORDINATE_LIMIT or ranges[i][0] < -COORDINATE_LIMIT for i in layout):  # type: ignore[index]
        return None
    sides = np.empty((rows, d)), np.empty((rows, d))
    for k, column in enumerate(layout):
        side = sides[k // d]
        start = 0
        for chunk in chunks[column]:
            side[start : start + chunk.shape[0], k % d] = chunk
            start += chunk.shape[0]
        if start != rows:
            return None
    return sides


def plain_layout(lower: list[str]) -> bool:
    """True when the header names no column beyond the coordinates that read_pairs would use."""
    return all(find_named(lower, names) is None for names in (["weight", "w"], ["sigma"], ["id"]))
