"""Leica's PTS layout: a line holding the point count, then ``x y z [intensity] [r g b]`` rows; a file may
hold several scans, each after its own count line (as Cyclone and CloudCompare write them)."""

from __future__ import annotations

import re

import numpy as np

from ...errors import InputError

_COUNT_LINE = re.compile(rb"(?m)^[ \t]*([0-9]+)[ \t]*\r?$")
_FIRST_LINE = re.compile(rb"\A(?:\xef\xbb\xbf)?[ \t]*([0-9]+)[ \t]*\r?\n")
# Column names of PTS rows after x y z, by the number of columns (Leica's layouts).
PTS_COLUMNS = {4: ("intensity",), 6: ("red", "green", "blue"), 7: ("intensity", "red", "green", "blue")}


def strip_counts(path: str, data: bytes) -> tuple[bytes, list[int]] | None:
    """``data`` with its count lines turned into comments (line numbers stay true), and the counts;
    None when the file does not start with a count line."""
    if not _FIRST_LINE.match(data):
        return None
    counts: list[int] = []

    def comment(match: re.Match[bytes]) -> bytes:
        counts.append(int(match.group(1)))
        return b"#" + match.group(0)

    return _COUNT_LINE.sub(comment, data), counts


def check_counts(path: str, counts: list[int], rows: int) -> None:
    if sum(counts) != rows:
        said = f"{counts[0]}" if len(counts) == 1 else f"{' + '.join(map(str, counts))} = {sum(counts)}"
        raise InputError(f"{path}: line 1: the PTS point count says {said} points, found {rows} rows")


def pts_names(columns: int) -> tuple[str, ...] | None:
    """Names of the columns after x y z in a headerless PTS row of ``columns`` values."""
    return PTS_COLUMNS.get(columns)


def pts_attribute(name: str, values: np.ndarray) -> np.ndarray:
    """Colours as uint8 when they are whole numbers in 0..255 (as Leica writes them), intensity as int32
    when whole (Leica's -2048..2047); anything else stays float64."""
    if values.size and np.array_equal(values, np.round(values)):
        if name in ("red", "green", "blue") and values.min() >= 0 and values.max() <= 255:
            return values.astype(np.uint8)
        if name == "intensity" and np.abs(values).max() < 2**31:
            return values.astype(np.int32)
    return values
