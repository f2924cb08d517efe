"""Clouds read in chunks, for files larger than memory: LAS/LAZ/COPC (io.clouds.streaming.las_chunks), binary PLY and
binary PCD (io.clouds.streaming.binary_chunks, memory-mapped). Each stream validates its header against the file's size
first, as the in-memory readers do, and yields the points as ``Cloud`` chunks whose points and attributes
are the same values the in-memory reader gives for those rows."""

from __future__ import annotations

import os

from ....errors import InputError
from ...files import extension, open_regular
from .stream_types import CloudStream, NotStreamable

STREAMED_EXTENSIONS = ("las", "laz", "ply", "pcd")
DEFAULT_CHUNK_POINTS = 1_000_000


def streamable(path: str) -> bool:
    """Whether ``path`` names a regular file in a format read in chunks (ascii PLY/PCD and compressed PCD
    are refused later, when their header is read: ``open_stream`` says which)."""
    return path != "-" and extension(path) in STREAMED_EXTENSIONS and os.path.isfile(path)


def open_stream(path: str, nan: str = "error") -> CloudStream:
    """The stream of a LAS/LAZ/COPC, binary PLY or binary PCD file, its header checked against its size;
    InputError (exit 2) for a damaged header, or a file of another kind (``stream_refusal``)."""
    with open_regular(path):  # a device, a FIFO, a missing file: the in-memory reader's messages
        pass
    ext = extension(path)
    if ext in ("las", "laz"):
        from .las_chunks import open_las_stream

        stream: CloudStream = open_las_stream(path)
    elif ext in ("ply", "pcd"):
        from .binary_chunks import open_binary_stream

        stream = open_binary_stream(path, ext)
    else:
        raise NotStreamable(
            f"{path}: .{ext} files are read whole (LAS/LAZ, binary PLY and binary PCD are read in chunks)"
        )
    stream.nan = nan
    if stream.count == 0:
        raise InputError(f"{path}: the {ext.upper()} file has no points")
    return stream
