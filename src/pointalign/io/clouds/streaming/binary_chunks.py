"""Binary PLY and binary PCD read through a memory map: the header is parsed and checked against the
file's size by the in-memory readers' own code (io.clouds.point_formats.ply, io.clouds.point_formats.pcd), then the
records are an ``np.memmap`` of
the header's dtype, read a chunk at a time. Ascii files and compressed PCD are read whole."""

from __future__ import annotations

import os
from collections.abc import Iterator

import numpy as np

from ....errors import InputError
from ...files import open_regular
from ..cloud import Cloud
from ..point_formats import pcd, ply
from .stream_types import CloudStream, FileDigest, NotStreamable

_HEAD_BYTES = 1 << 16


def _head(path: str, ends: bytes) -> bytes:
    """The file's first bytes, up to and including the line that starts with ``ends`` (the header)."""
    size = 0
    with open_regular(path) as handle:
        head = b""
        while True:
            block = handle.read(_HEAD_BYTES)
            head += block
            at = head.find(ends)
            if at >= 0 and head.find(b"\n", at) >= 0:
                return head[: head.find(b"\n", at) + 1]
            size += len(block)
            if not block or size > (1 << 24):  # no header is 16 MB long
                return head


class MappedStream(CloudStream):
    """Records of a fixed dtype at ``offset``: each chunk a copy of the map's rows, turned into a Cloud."""

    offset: int = 0
    dtype: np.dtype = np.dtype([])
    kind: str = ""
    fields: tuple[str, ...] = ()

    def raw_chunks(self, size: int) -> Iterator[Cloud]:
        records = np.memmap(self.path, dtype=self.dtype, mode="r", offset=self.offset, shape=(self.count,))
        info = self.info()
        for start in range(0, self.count, size):
            rows = np.array(records[start : start + size])
            points = np.column_stack([rows[a].astype(np.float64) for a in ("x", "y", "z")])
            attributes = {name: _native(rows[name]) for name in self.fields}
            if self.kind == "pcd":
                pcd._unpack_colour(attributes)
            yield Cloud(points, attributes, None, info, self.coordinate_dtype, dict(self.extras))
        del records


def _native(values: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(values).astype(values.dtype.newbyteorder("="))


def open_binary_stream(path: str, ext: str) -> MappedStream:
    size = os.path.getsize(path)
    if ext == "ply":
        head = _head(path, b"end_header")
        fmt, elements, body = ply._header(path, head, size)
        if fmt == "ascii":
            raise NotStreamable(f"{path}: an ascii PLY is read whole")
        names = [e.name for e in elements]
        if "vertex" not in names:
            raise InputError(f"{path}: PLY file has no vertex element")
        vertex = elements[names.index("vertex")]
        if not {"x", "y", "z"} <= {p.name for p in vertex.properties}:
            found = ", ".join(p.name for p in vertex.properties)
            raise InputError(f"{path}: PLY vertices have no x, y, z properties (found {found})")
        before = elements[: names.index("vertex")]
        if any(e.has_lists for e in before):
            raise NotStreamable(f"{path}: PLY elements with lists before the vertices: read whole")
        order = "<" if fmt == "binary_little_endian" else ">"
        offset = body + sum(e.count * ply._fixed_dtype(e, order).itemsize for e in before)
        dtype = ply._fixed_dtype(vertex, order)
        coordinate = np.dtype(next(p.dtype for p in vertex.properties if p.name == "x"))
        stream = MappedStream(path, f"ply ({fmt})", vertex.count, FileDigest(path), coordinate)
        attributes = [p.name for p in vertex.properties if p.name not in ("x", "y", "z")]
    else:
        head = _head(path, b"DATA")
        header, offset = pcd._parse_header(path, head)
        dtype, count = pcd._dtype(path, header, size)
        mode = header["DATA"][0].lower() if header.get("DATA") else ""
        if not {"x", "y", "z"} <= set(dtype.names or ()):
            raise InputError(f"{path}: PCD fields have no x, y, z (found {', '.join(dtype.names or ())})")
        if mode != "binary":
            raise NotStreamable(f"{path}: a PCD of DATA {mode} is read whole")
        coordinate = np.dtype(dtype["x"].str[1:])
        stream = MappedStream(path, f"pcd ({mode})", count, FileDigest(path), coordinate)
        attributes = [n for n in dtype.names or () if n not in ("x", "y", "z") and not n.startswith("_pad")]
    if offset + stream.count * dtype.itemsize > size:
        held = max(size - offset, 0) // max(dtype.itemsize, 1)
        raise InputError(f"{path}: truncated: the header promises {stream.count} points, the file holds {held}")
    stream.offset, stream.dtype, stream.kind = offset, dtype, ext
    stream.fields = tuple(attributes)
    templates = {name: _native(np.zeros(0, dtype=dtype)[name]) for name in attributes}
    if ext == "pcd":
        pcd._unpack_colour(templates)
    stream.names = templates
    return stream
