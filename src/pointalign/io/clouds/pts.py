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


_BOM = b"\xef\xbb\xbf"
_EMPTY_LINE = re.compile(rb"(?m)^[ \t]*(?:#[^\r\n]*)?\r?\n")  # blank, or a comment: not a row


def _rows(segment: bytes) -> int:
    """The rows (lines neither blank nor comments) of whole lines of a PTS file."""
    lines = segment.count(b"\n")
    last = segment[segment.rfind(b"\n") + 1 :]
    if last.split(b"#", 1)[0].strip():
        lines += 1
    return lines - len(_EMPTY_LINE.findall(segment))


def strip_counts(path: str, data: bytes) -> tuple[bytes, list[int]] | None:
    """``data`` with its count lines turned into comments (line numbers stay true) and a UTF-8 byte-order
    mark dropped, and the counts; None when the file does not start with a count line. Each scan's count is
    checked against the rows that follow it (before the next count line): InputError naming the count line."""
    if not _FIRST_LINE.match(data):
        return None
    if data.startswith(_BOM):
        data = data[len(_BOM) :]
    matches = list(_COUNT_LINE.finditer(data))
    for k, match in enumerate(matches):
        end = matches[k + 1].start() if k + 1 < len(matches) else len(data)
        rows, count = _rows(data[match.end() + 1 : end]), int(match.group(1))
        if rows != count and len(matches) > 1:
            line = data.count(b"\n", 0, match.start()) + 1
            raise InputError(
                f"{path}: line {line}: the PTS count of scan {k + 1} of {len(matches)} says {count} points, "
                f"found {rows} rows before the {'next count line' if k + 1 < len(matches) else 'end'}"
            )
    counts = [int(m.group(1)) for m in matches]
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
