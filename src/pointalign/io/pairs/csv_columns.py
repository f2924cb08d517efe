"""The common big CSV of pairs, taken from polars' own column buffers: the two C-ordered sides filled straight
from each column's chunks, with no (rows, columns) copy of the table and no copy of either side.

Only a file with a header naming source and target coordinates and nothing else that read_pairs uses (no
weight, sigma, precision or id column) is taken here; its numeric columns must all be finite (as io.text_table requires
of a polars parse) and the coordinates within COORDINATE_LIMIT. Anything else returns None, and the same
parse goes the general way (io.text_table's Table), so errors, ``--nan`` and every layout behave as before.
"""

from __future__ import annotations

import numpy as np

from ..columns import find_named
from ..files import COORDINATE_LIMIT
from ..text_table import PolarsParse


def _column_chunks(parse: PolarsParse, index: int) -> list[np.ndarray]:
    series = parse.frame.get_column(parse.columns[index])
    return [chunk.to_numpy() for chunk in series.get_chunks()]  # float64 without nulls: views, no copy


def _largest_magnitude(chunk: np.ndarray) -> float:
    """max |value| of a chunk (NaN when it holds a NaN, or a null read as NaN; inf for an infinity)."""
    return float(np.max(np.abs(chunk))) if chunk.shape[0] else 0.0


def pairs_from_parse(parse: PolarsParse, layout: list[int]) -> tuple[np.ndarray, np.ndarray] | None:
    """(source, target) from the coordinate columns ``layout`` (source then target) of a polars parse, or
    None (a non-finite cell in any numeric column, or a coordinate beyond the limit). Each chunk is checked
    right after it is copied, while it is in the cache."""
    rows = parse.frame.height
    d = len(layout) // 2
    sides = np.empty((rows, d)), np.empty((rows, d))
    for k, column in enumerate(layout):
        side, start = sides[k // d], 0
        for chunk in _column_chunks(parse, column):
            side[start : start + chunk.shape[0], k % d] = chunk
            start += chunk.shape[0]
            if not _largest_magnitude(chunk) <= COORDINATE_LIMIT:  # NaN fails too
                return None
        if start != rows:
            return None
    others = set(range(len(parse.columns))) - set(layout) - parse.text_idx
    for column in sorted(others):  # every numeric column must be finite (as io.text_table requires)
        if not all(np.isfinite(_largest_magnitude(chunk)) for chunk in _column_chunks(parse, column)):
            return None
    return sides


def plain_layout(lower: list[str]) -> bool:
    """True when the header names no column beyond the coordinates that read_pairs would use."""
    from .precision import PRECISION_NAMES

    return all(find_named(lower, names) is None for names in (["weight", "w"], ["sigma"], ["id"], PRECISION_NAMES))
