"""Manifests: the rows of a CSV (with a header) or JSON Lines file, each a name and its values, with the
line it starts on (``batch`` runs one alignment a row, ``register --manifest`` reads its scans from one)."""

from __future__ import annotations

import csv
import io
import json
import os
from dataclasses import dataclass, field
from typing import Any

from ..errors import InputError


@dataclass(frozen=True)
class Row:
    index: int  # 1-based, in manifest order
    line: int  # where the row starts in the manifest
    name: str
    values: dict[str, Any] = field(default_factory=dict)


def read_manifest(path: str) -> list[Row]:
    """Rows of a CSV (with a header) or JSON Lines manifest; a malformed manifest is an InputError."""
    from .files import open_regular

    try:
        with open_regular(path) as handle:
            text = handle.read().decode("utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read the manifest ({exc})") from None
    rows: list[Row] = []
    stripped = text.lstrip()
    if path.lower().endswith((".jsonl", ".ndjson")) or stripped.startswith("{"):
        for number, line in enumerate(text.splitlines(), start=1):
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            try:
                values = json.loads(line)
            except json.JSONDecodeError as exc:
                raise InputError(f"{path}: line {number}, column {exc.colno}: not JSON ({exc.msg})") from None
            except RecursionError:
                raise InputError(f"{path}: line {number}: JSON nested too deeply") from None
            if not isinstance(values, dict):
                raise InputError(f"{path}: line {number}: expected a JSON object per line")
            rows.append(_row(len(rows) + 1, number, values))
    else:
        kept = [(n, line) for n, line in enumerate(text.splitlines(), start=1) if not line.lstrip().startswith("#")]
        numbers = [n for n, _ in kept] or [1]  # the file's line number of each line the csv reader sees

        def file_line(seen: int) -> int:
            return numbers[min(max(seen, 1), len(numbers)) - 1]

        reader = csv.DictReader(io.StringIO("\n".join(line for _, line in kept)))
        try:
            if not reader.fieldnames:
                raise InputError(f"{path}: the manifest is empty")
            for record in reader:
                if None in record:
                    raise InputError(f"{path}: line {file_line(reader.line_num)}: more cells than header columns")
                values = {k.strip(): v for k, v in record.items() if k}
                rows.append(_row(len(rows) + 1, file_line(reader.line_num), values))
        except csv.Error as exc:
            raise InputError(f"{path}: line {file_line(reader.line_num + 1)}: {exc}") from None  # the line being read
    if not rows:
        raise InputError(f"{path}: the manifest has no rows")
    return rows


def _row(index: int, line: int, values: dict[str, Any]) -> Row:
    values = {str(k).strip().replace("-", "_").lower(): v for k, v in values.items()}
    name = str(values.pop("name", "") or "").strip() or _default_name(index, values)
    return Row(index, line, name, values)


def _default_name(index: int, values: dict[str, Any]) -> str:
    source = values.get("pairs") or values.get("source") or ""
    return f"row {index}" + (f" ({os.path.basename(str(source))})" if source else "")
