"""``-`` as a file name: standard input for an input, standard output for an output (as cat, tar, PDAL's
``STDIN``/``STDOUT`` and rasterio do).

Standard input is read once and kept, so that it can be sniffed, hashed and parsed. Its format is sniffed
from the first bytes (binary formats by their magic numbers, PCD by its header); anything else is the text
format named by ``--format`` (``set_stdin_format``: xyz, pts, obj, stl...) or delimited text, whose
delimiter the text reader sniffs. An output ``-`` takes the format named by ``--format``, else the
command's own choice (the input's format for a moved cloud); the bytes are written to standard output
after every file output is in place.
"""

from __future__ import annotations

import re
import sys

from ..errors import InputError

STDIO = "-"
STDIN_NAME = "<stdin>"

_state: dict[str, object] = {"data": None, "format": None}

_MAGIC = (
    (b"ply", "ply"),
    (b"\x93NUMPY", "npy"),
    (b"LASF", "las"),
    (b"ASTM-E57", "e57"),
    (b"glTF", "glb"),
    (b"OFF", "off"),
)
_PCD_HEADER = re.compile(rb"\A(?:\s*#[^\n]*\n)*\s*VERSION\b")


def is_stdio(path: object) -> bool:
    return path == STDIO


def set_stdin_format(fmt: str | None) -> None:
    """The format of standard input when read as ``-`` (``None``: sniff it)."""
    _state["format"] = fmt.lower().lstrip(".") if fmt else None


def reset() -> None:
    """Forget standard input and the format (one CLI run, or one test, each)."""
    _state["data"] = None
    _state["format"] = None


def read_stdin() -> bytes:
    """All of standard input, read on the first call and kept."""
    if _state["data"] is None:
        stream = getattr(sys.stdin, "buffer", None)
        if stream is None or sys.stdin.isatty():
            raise InputError("-: standard input is a terminal: pipe the data in (... | pointalign ... -)")
        _state["data"] = stream.read()
    return _state["data"]  # type: ignore[return-value]


def sniff(data: bytes) -> str:
    """The format of ``data`` as a file extension: magic numbers, a PCD header, else delimited text."""
    for magic, fmt in _MAGIC:
        if data.startswith(magic):
            return fmt
    if data.startswith(b"{") or data.lstrip()[:1] == b"{":
        return "json"
    if _PCD_HEADER.match(data[:4096]):
        return "pcd"
    return "txt"


def stdin_extension() -> str:
    """The extension that stands for standard input's format: what its first bytes say when they say it
    (a magic number, a PCD header), else the format given (``--format``), else delimited text."""
    sniffed = sniff(read_stdin())
    fmt = _state["format"]
    return str(fmt) if fmt and sniffed == "txt" else sniffed


def write_stdout(data: bytes) -> None:
    stream = getattr(sys.stdout, "buffer", None)
    if stream is None:  # a text-only stream (a test's capture): text formats pass through it
        sys.stdout.write(data.decode("utf-8", errors="replace"))
    else:
        sys.stdout.flush()
        stream.write(data)
        stream.flush()
