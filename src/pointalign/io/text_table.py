"""Delimited text tables: sniffing, header detection, and errors that name file, line and column.

The pure-Python parser below is the specification: it reads every file under ``FAST_PATH_BYTES``
and gives the exact line and column of any problem. Larger files go through polars first; its
result is used only when it is complete and finite, otherwise the Python parser reads the file
again, so both paths accept exactly the same files and report the same errors.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

from ..errors import InputError

T = TypeVar("T")
FAST_PATH_BYTES = 1 << 20
_DELIMITERS = (",", ";", "\t")
_COMMENT = re.compile(rb"#[^\r\n]*")
_SPACES = re.compile(rb"(?: [ \t]|\t)[ \t]*")  # a run of blanks that is not already one space
_EDGE_SPACES = re.compile(rb"(?m)^ | $")


@dataclass
class Table:
    """Rows of a text table: numeric columns as float64 (NaN where a cell is empty), text columns as str."""

    path: str
    delimiter: str  # "," ";" "\t" or " " for runs of whitespace
    names: list[str] | None  # header names as written, or None without a header
    numeric: np.ndarray  # (rows, columns) float64; text columns hold NaN here
    text: dict[int, list[str]] = field(default_factory=dict)
    data_lines: np.ndarray | None = None  # 1-based line number of each row, when known

    @property
    def columns(self) -> int:
        return int(self.numeric.shape[1])

    def line_of(self, row: int) -> int | None:
        return None if self.data_lines is None else int(self.data_lines[row])

    def column_label(self, column: int) -> str:
        label = f"column {column + 1}"
        if self.names is not None:
            label += f" ({self.names[column]})"
        return label


def _decode(path: str, data: bytes) -> str:
    nul = data.find(b"\0", 0, 1 << 16)
    if nul >= 0:
        raise InputError(f"{path}: not a text file (binary data at byte {nul})")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise InputError(f"{path}: line {line}: not UTF-8 text (byte {exc.start})") from None


def _content(line: str) -> str:
    hash_at = line.find("#")
    if hash_at >= 0:
        line = line[:hash_at]
    return line.strip()


def _sniff(lines: list[str]) -> str:
    """The delimiter that splits the first content lines into the same number (> 1) of fields."""
    sample = [c for c in (_content(line) for line in lines[:50]) if c][:10]
    if not sample:
        return ","
    for delimiter in _DELIMITERS:
        counts = {c.count(delimiter) for c in sample}
        if len(counts) == 1 and counts.pop() > 0:
            return delimiter
    for delimiter in _DELIMITERS:
        if delimiter in sample[0]:
            return delimiter
    return " "


def _split(content: str, delimiter: str) -> list[str]:
    if delimiter == " ":
        return content.split()
    return [token.strip().strip('"').strip() for token in content.split(delimiter)]


def _number(token: str) -> float | None:
    if token == "":
        return math.nan
    if "_" in token:
        return None
    try:
        return float(token)
    except ValueError:
        return None


def _is_header(tokens: list[str]) -> bool:
    return all(token != "" and _number(token) is None for token in tokens)


def _ends_a_row(tokens: list[str], width: int, names: list[str] | None, rows: list) -> bool:  # type: ignore[type-arg]
    """Whether the empty last cell of ``tokens`` is a trailing delimiter rather than an empty column: on a
    header line (``x,y,z,``: a name cannot be empty), or on the first row under a header one name shorter."""
    if width < 0:
        return _is_header(tokens[:-1])
    return names is not None and not rows and len(tokens) == width + 1


def parse_text(path: str, text: str, text_columns: set[str] = frozenset()) -> Table:  # type: ignore[assignment]
    """Parse ``text`` with Python alone. ``text_columns`` are header names kept as strings (``id``)."""
    lines = text.removeprefix("\ufeff").splitlines()
    delimiter = _sniff(lines)
    names: list[str] | None = None
    text_idx: set[int] = set()
    width = -1
    rows: list[list[float]] = []
    texts: list[list[str]] = []
    data_lines: list[int] = []
    trailing = False  # every line ends with the delimiter (some exporters write "1,2,3,"): not a column
    for number, raw in enumerate(lines, start=1):
        content = _content(raw)
        if not content:
            continue
        tokens = _split(content, delimiter)
        if trailing and tokens[-1] == "":
            tokens.pop()
        elif delimiter != " " and len(tokens) > 1 and tokens[-1] == "" and _ends_a_row(tokens, width, names, rows):
            trailing = True
            tokens.pop()
        if width < 0:
            width = len(tokens)
            if _is_header(tokens):
                names = tokens
                text_idx = {i for i, n in enumerate(names) if n.lower() in text_columns}
                continue
        if len(tokens) != width:
            raise InputError(f"{path}: line {number}: expected {width} columns, found {len(tokens)}")
        values: list[float] = []
        for column, token in enumerate(tokens):
            if column in text_idx:
                values.append(math.nan)
                continue
            value = _number(token)
            if value is None:
                label = f"column {column + 1}" + (f" ({names[column]})" if names else "")
                raise InputError(f"{path}: line {number}, {label}: expected a number, found {token!r}")
            values.append(value)
        rows.append(values)
        if text_idx:
            texts.append([tokens[i] for i in sorted(text_idx)])
        data_lines.append(number)
    if width < 0:
        raise InputError(f"{path}: the file is empty")
    if not rows:
        raise InputError(f"{path}: no data rows (only a header)")
    numeric = np.array(rows, dtype=np.float64).reshape(len(rows), width)
    text_map = {i: [row[k] for row in texts] for k, i in enumerate(sorted(text_idx))}
    return Table(path, delimiter, names, numeric, text_map, np.array(data_lines))


@dataclass
class PolarsParse:
    """A table parsed by polars (every cell of a numeric column a float, maybe NaN or null), before any copy."""

    frame: Any  # polars.DataFrame
    delimiter: str
    names: list[str] | None  # header names as written, or None without a header
    columns: list[str]  # the frame's column names (the header's, or column_0...)
    text_idx: set[int]


def _polars_frame(path: str, data: bytes, text_columns: set[str]) -> PolarsParse | None:
    """The fast path's parse for big files; None whenever polars cannot parse the file as the spec would."""
    import polars as pl

    data = data.removeprefix(b"\xef\xbb\xbf")  # a UTF-8 byte-order mark (Excel's CSV), as parse_text drops it
    if b"#" in data:
        data = _COMMENT.sub(b"", data)
    head = data[: 1 << 16].decode("utf-8", errors="replace").splitlines()
    delimiter = _sniff(head)
    if delimiter == " ":
        # Only runs of blanks and blanks at line ends need rewriting; single spaces between values (most
        # scanner exports) are left alone, as a regex over every space costs 1 s on 30 MB.
        if b"\t" in data or b"  " in data:
            data = _SPACES.sub(b" ", data)
        if data[:1] == b" " or b"\n " in data or b" \n" in data or b" \r" in data or data[-1:] == b" ":
            data = _EDGE_SPACES.sub(b"", data)
    if data[-2:].isspace() or data[:1].isspace():  # only then pay for a copy: polars reads one newline fine
        data = data.strip()
    first = next((c for c in (_content(line) for line in head) if c), None)
    if first is None:
        return None
    first_tokens = _split(first, delimiter)
    has_header = _is_header(first_tokens)
    width = len(first_tokens)
    columns = first_tokens if has_header else [f"column_{i}" for i in range(width)]
    if len(set(columns)) != width:
        return None
    text_idx = {i for i, n in enumerate(columns) if has_header and n.lower() in text_columns}
    schema = {n: (pl.String if i in text_idx else pl.Float64) for i, n in enumerate(columns)}
    from .memory import check_table_fits

    lines = [line for line in head[:-1] if line.strip()] or head  # the last may be cut at 64 KiB
    check_table_fits(path, len(data), sum(len(line) + 1 for line in lines) / len(lines), width)  # before polars
    try:
        frame = pl.read_csv(
            data,
            separator=delimiter,
            has_header=has_header,
            new_columns=None if has_header else columns,
            schema_overrides=schema,
            infer_schema=False,
        )
    except Exception:  # any parse problem: let the Python parser find and name it
        return None
    if frame.width != width or frame.height == 0:
        return None
    numeric = [n for i, n in enumerate(columns) if i not in text_idx]
    if frame.columns != columns or any(frame.schema[n] != pl.Float64 for n in numeric):
        return None  # polars named or typed a column otherwise than the header says: ask the spec
    return PolarsParse(frame, delimiter, first_tokens if has_header else None, columns, text_idx)


def _table_from_frame(path: str, parse: PolarsParse) -> Table | None:
    """The Table of a polars parse; None whenever the result might differ from ``parse_text``'s."""
    frame, columns, text_idx, width = parse.frame, parse.columns, parse.text_idx, len(parse.columns)
    numeric_names = [n for i, n in enumerate(columns) if i not in text_idx]
    # column-major: each column is contiguous
    block = (frame.select(numeric_names) if text_idx else frame).to_numpy()
    if not all(np.isfinite(block[:, c]).all() for c in range(block.shape[1])):
        return None  # a blank line, short row or missing cell: ask the spec
    if text_idx:
        numeric = np.full((frame.height, width), np.nan)
        numeric[:, [i for i in range(width) if i not in text_idx]] = block
    else:
        numeric = block
    text = {i: frame.get_column(columns[i]).to_list() for i in sorted(text_idx)}
    if any(v is None or v == "" for values in text.values() for v in values):
        return None
    return Table(path, parse.delimiter, parse.names, numeric, text, None)


def _parse_polars(path: str, data: bytes, text_columns: set[str]) -> Table | None:
    """The fast path for big files; None whenever the result might differ from ``parse_text``'s."""
    parse = _polars_frame(path, data, text_columns)
    return None if parse is None else _table_from_frame(path, parse)


MAX_COLUMNS = 4096  # a sanity limit: tables of points or pairs have a few columns, scanner exports a few dozen


def _check_width(path: str, data: bytes) -> None:
    """Refuse, before any parser allocates per cell, a first content line of more than MAX_COLUMNS cells:
    a one-line file of millions of cells would otherwise cost gigabytes."""
    start = 0
    for number in range(1, 1001):
        end = data.find(b"\n", start)
        line = data[start : len(data) if end < 0 else end].split(b"#", 1)[0]
        if line.strip():
            cells = 1 + max(line.count(b","), line.count(b";"), line.count(b"\t"), line.strip().count(b" "))
            if cells > MAX_COLUMNS:
                raise InputError(
                    f"{path}: line {number}: about {cells} cells, more than the {MAX_COLUMNS} columns a table may have"
                )
            return
        if end < 0:
            return
        start = end + 1


def read_table(path: str, data: bytes, text_columns: set[str] = frozenset()) -> Table:  # type: ignore[assignment]
    """Read a delimited text table from ``data`` (the bytes of ``path``)."""
    return read_table_or(path, data, text_columns, lambda parse: None)  # type: ignore[no-any-return]


def read_table_or(
    path: str,
    data: bytes,
    text_columns: set[str],
    from_frame: Callable[[PolarsParse], T | None],
) -> Table | T:
    """``read_table``, except that a big file parsed by polars is first offered to ``from_frame``, whose
    answer, when not None, is returned instead of the Table (a caller that needs some columns only can take
    them from polars' own buffers, without the (rows, columns) copy)."""
    if not data or data.isspace():  # isspace stops at the first other byte; strip() would copy
        raise InputError(f"{path}: the file is empty")
    nul = data.find(b"\0", 0, 1 << 16)
    if nul >= 0:
        raise InputError(f"{path}: not a text file (binary data at byte {nul})")
    _check_width(path, data)
    if len(data) > FAST_PATH_BYTES:
        parse = _polars_frame(path, data, text_columns)
        if parse is not None:
            taken = from_frame(parse)
            if taken is not None:
                return taken
            table = _table_from_frame(path, parse)
            if table is not None:
                return table
    return parse_text(path, _decode(path, data), text_columns)
