"""The bytes of ``io.writers.residuals``' files, column by column through polars' CSV writer.

The Python writers in ``io.writers.residuals`` are the specification: every float is ``repr(float)`` (or an empty
cell where the value is undefined), every other cell ``str``, cells joined by commas, rows by newlines,
nothing quoted. polars formats a float64 with the same shortest round-trip digits as ``repr`` and the same
switch to exponent notation from 1e16, except NaN (``NaN``) and magnitudes below 1e-4 (positional digits
where ``repr`` writes ``1e-05``): those cells, a few in a hundred for residuals, are formatted by ``repr``.
A probe of such values is checked once per process against ``repr``; any disagreement (another polars
version) sends every file back to the Python writers.
"""

from __future__ import annotations

import io
from typing import Any

import numpy as np

# From this many rows the columns pay for polars' import (0.1 s); below, the Python writers are as fast.
COLUMNS_FROM = 50_000
_PROBE = np.array(
    [0.0, -0.0, 1.0, -2.5, 0.1, 1 / 3, 1e-4, 9.999e-5, 1e-5, -3.2e-7, 1e-300, 5e-324, 2.2250738585072014e-308,
     123456789012345.6, 9.99e15, 1e15, 1e16, -1e16, 1.5e17, 1e22, 2.0**60, 1.7976931348623157e308, 7.0e-3,
     float("inf"), float("-inf"), float("nan")]
)  # fmt: skip
_AGREES: list[bool] = []


def _strings(values: np.ndarray) -> Any:
    """A polars String series of ``repr(float(v))`` for each value."""
    import polars as pl

    values = np.ascontiguousarray(values, dtype=np.float64)
    series = pl.Series(values).cast(pl.String)
    size = np.abs(values)
    odd = np.flatnonzero(np.isnan(values) | ((size < 1e-4) & (size > 0.0)))
    if odd.shape[0]:
        series = series.scatter(odd, [repr(v) for v in values[odd].tolist()])
    return series


def available() -> bool:
    """polars is installed and formats the probe exactly as ``repr`` does (checked once)."""
    if not _AGREES:
        try:
            agrees = _strings(_PROBE).to_list() == [repr(v) for v in _PROBE.tolist()]
        except ImportError:
            agrees = False
        _AGREES.append(agrees)
    return _AGREES[0]


def floats(values: np.ndarray) -> Any:
    """``repr`` of every value (``nan``, ``inf`` included)."""
    return _strings(values)


def cells(values: np.ndarray) -> Any:
    """``repr`` of the finite values, an empty cell (null) for the others."""
    import polars as pl

    values = np.asarray(values, dtype=np.float64)
    finite = np.isfinite(values)
    series = _strings(np.where(finite, values, 0.0))
    if not finite.all():
        series = series.set(pl.Series(~finite), None)
    return series


def integers(values: np.ndarray) -> Any:
    import polars as pl

    return pl.Series(np.asarray(values, dtype=np.int64))


def texts(values: list[str] | np.ndarray) -> Any:
    import polars as pl

    return pl.Series(values, dtype=pl.String)


def empty(count: int) -> Any:
    import polars as pl

    return pl.Series([None], dtype=pl.String).extend_constant(None, count - 1) if count else texts([])


def table_bytes(names: list[str], columns: list[Any]) -> bytes:
    """The header and rows: cells as given, commas, newlines, nothing quoted."""
    import polars as pl

    frame = pl.DataFrame({f"c{k}": column for k, column in enumerate(columns)})
    buffer = io.BytesIO()
    buffer.write((",".join(names) + "\n").encode())
    frame.write_csv(buffer, include_header=False, quote_style="never", line_terminator="\n", null_value="")
    return buffer.getvalue()
