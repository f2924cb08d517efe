"""Leica's PTS layout: a line holding the point count, then ``x y z [intensity] [r g b]`` rows; a file may
hold several scans, each after its own count line (as Cyclone and CloudCompare write them)."""

from __future__ import annotations

import re

import numpy as np

from ....errors import InputError

_COUNT_LINE = re.compile(rb"(?m)^[ \t]*([0-9]+)[ \t]*\r?$")
_FIRST_LINE = re.compile(rb"\A(?:\xef\xbb\xbf)?[ \t]*([0-9]+)[ \t]*\r?\n")
# Column names of PTS rows after x y z, by the number of columns (Leica's layouts).
PTS_COLUMNS = {4: ("intensity",), 6: ("red", "green", "blue"), 7: ("intensity", "red", "green", "blue")}


_BOM = b"\xef\xbb\xbf"
_EMPTY_LINE = re.compile(rb"(?m)^[ \t]*(?:#[^\r\n]*)?\r?\n")  # blank, or a comment: not a row


def _rows(data: bytes, start: int, end: int) -> int:
    """The rows (lines neither blank nor comments) of the whole lines ``data[start:end]`` of a PTS file,
    counted in place (a scan of a gigabyte is not copied)."""
    lines = data.count(b"\n", start, end)
    last = data.rfind(b"\n", start, end) + 1 if lines else start
    if data[last:end].split(b"#", 1)[0].strip():
        lines += 1
    return lines - sum(1 for _ in _EMPTY_LINE.finditer(data, start, end))


def strip_counts(path: str, data: bytes) -> tuple[bytes, list[int]] | None:
    """``data`` with its count lines turned into comments (line numbers stay true) and a UTF-8 byte-order
    mark dropped, and the counts; None when the file does not start with a count line. Each scan's count is
    checked against the rows that follow it (before the next count line): InputError naming the count line."""
    if not _FIRST_LINE.match(data):
        return None
    if data.startswith(_BOM):
        data = data[len(_BOM) :]
    matches = list(_COUNT_LINE.finditer(data))
    ends = [m.start() for m in matches[1:]] + [len(data)]
    rows = [_rows(data, m.end() + 1, end) for m, end in zip(matches, ends, strict=True)]
    counts = [int(m.group(1)) for m in matches]
    check_counts(path, counts, sum(rows))
    for k, (match, count, found) in enumerate(zip(matches, counts, rows, strict=True)):
        if found != count:  # the total is right, a scan's share is not (so not the last scan's)
            line = data.count(b"\n", 0, match.start()) + 1
            raise InputError(
                f"{path}: line {line}: the PTS count of scan {k + 1} of {len(matches)} says {count} points, "
                f"found {found} rows before the next count line"
            )
    return _COUNT_LINE.sub(lambda m: b"#" + m.group(0), data), counts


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
