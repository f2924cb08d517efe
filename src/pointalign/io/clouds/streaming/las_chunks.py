"""LAS, LAZ and COPC read in chunks. The header numbers are checked against the file first
(io.clouds.survey_formats.las_guard);
uncompressed LAS is a memory map of laspy's point dtype; LAZ (and COPC, which is LAZ) is decoded by
laspy's chunked reader (``laspy.open(...).chunk_iterator(n)``, lazrs) in a child process with a bounded
address space that sends the raw point records down a pipe: a damaged file that makes lazrs abort is one
file's error (exit 2), as for the in-memory reader. A COPC file can also give the points of its first
octree levels only (``level_points``): an even subsample, decoded without touching the finer levels."""

from __future__ import annotations

import mmap
import os
import struct
import subprocess
import sys
import tempfile
from collections.abc import Iterator

import numpy as np

from ....errors import InputError
from ...files import open_regular
from ..cloud import Cloud
from ..survey_formats.las import _laspy
from ..survey_formats.las_guard import _limit, check_las_header, is_compressed
from .stream_types import CloudStream, FileDigest

_GIB = 1 << 30
_CHUNKS = (
    "import sys, laspy\n"
    "out = sys.stdout.buffer\n"
    "with laspy.open(sys.argv[1]) as reader:\n"
    "    for points in reader.chunk_iterator(int(sys.argv[2])):\n"
    "        out.write(points.array.tobytes())\n"
)
_LEVELS = (
    "import sys, laspy\n"
    "with laspy.CopcReader.open(sys.argv[1]) as reader:\n"
    "    points = reader.query(level=range(0, int(sys.argv[2])))\n"
    "sys.stdout.buffer.write(points.array.tobytes())\n"
)


class LasStream(CloudStream):
    header: object = None
    compressed: bool = False
    copc: bool = False

    def _record(self, array: np.ndarray) -> Cloud:
        laspy = _laspy()
        header = self.header
        record = laspy.ScaleAwarePointRecord(array, header.point_format, header.scales, header.offsets)  # type: ignore[attr-defined]
        points = np.column_stack([np.asarray(record.x), np.asarray(record.y), np.asarray(record.z)]).astype(np.float64)
        attributes = {
            name: np.asarray(record[name]).copy()
            for name in header.point_format.dimension_names  # type: ignore[attr-defined]
            if name not in ("X", "Y", "Z")
        }
        return Cloud(points, attributes, None, self.info(), np.dtype(np.float64), dict(self.extras))

    def raw_chunks(self, size: int) -> Iterator[Cloud]:
        dtype = self.header.point_format.dtype()  # type: ignore[attr-defined]
        if not self.compressed:
            offset = self.header.offset_to_point_data  # type: ignore[attr-defined]
            records = np.memmap(self.path, dtype=dtype, mode="r", offset=offset, shape=(self.count,))
            for start in range(0, self.count, size):
                yield self._record(np.array(records[start : start + size]))
            return
        yield from self._decoded(_CHUNKS, str(size), size, self.count)

    def level_points(self, levels: int, count: int) -> Cloud:
        """The points of the COPC octree's levels ``0 .. levels - 1`` (``count`` of them), in one cloud."""
        return next(self._decoded(_LEVELS, str(levels), count, count))

    def _decoded(self, script: str, argument: str, size: int, expected: int) -> Iterator[Cloud]:
        dtype = self.header.point_format.dtype()  # type: ignore[attr-defined]
        record_bytes = size * dtype.itemsize
        address_space = 3 * _GIB + 8 * record_bytes
        with tempfile.TemporaryFile() as errors:
            try:
                child = subprocess.Popen(
                    [sys.executable, "-c", script, self.path, argument],
                    stdout=subprocess.PIPE,
                    stderr=errors,
                    preexec_fn=_limit(address_space),
                )
            except OSError as exc:
                raise InputError(f"{self.path}: cannot start the LAZ decoder ({exc.strerror or exc})") from None
            assert child.stdout is not None
            received = 0
            try:
                while received < expected:
                    want = min(size, expected - received) * dtype.itemsize
                    block = child.stdout.read(want)
                    if len(block) < want:
                        break
                    received += want // dtype.itemsize
                    yield self._record(np.frombuffer(block, dtype=dtype).copy())
                surplus = child.stdout.read(1) if received == expected else b""
            finally:
                if child.poll() is None and received < expected:
                    child.kill()
                child.stdout.close()
                code = child.wait()
            if code != 0 or received != expected or surplus:
                errors.seek(0)
                lines = errors.read().decode(errors="replace").strip().splitlines()
                if code < 0:
                    reason = f"the decoder was killed by signal {-code}; the header declares {expected} points"
                elif code:
                    reason = lines[-1] if lines else "no message"
                    if script is _CHUNKS and received < expected:  # the header (and its chunk table) lied
                        raise InputError(
                            f"{self.path}: LAZ header: {expected} points, but its compressed data end before "
                            f"that (after {received} or a few more; {reason})"
                        )
                else:
                    reason = f"it holds {received}{'+' if surplus else ''} points, the header says {expected}"
                raise InputError(f"{self.path}: cannot read the LAZ file, it is damaged ({reason})")


def open_las_stream(path: str) -> LasStream:
    laspy = _laspy()
    kind = os.path.splitext(path)[1].lstrip(".").upper()
    size = os.path.getsize(path)
    with open_regular(path) as handle:
        if size == 0:
            raise InputError(f"{path}: the file is empty")
        with mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ) as data:
            check_las_header(path, data, kind)  # type: ignore[arg-type]
            compressed = is_compressed(data)  # type: ignore[arg-type]
        handle.seek(0)
        try:
            header = laspy.LasHeader.read_from(handle, read_evlrs=True)
        except Exception as exc:  # laspy raises its own and numpy's errors on damaged headers
            raise InputError(f"{path}: cannot read the {kind} file ({type(exc).__name__}: {exc})") from None
    copc = bool(header.vlrs) and type(header.vlrs[0]).__name__ == "CopcInfoVlr"
    record = header.point_format.dtype().itemsize
    if not compressed and header.offset_to_point_data + header.point_count * record > size:
        held = max(size - header.offset_to_point_data, 0) // record
        raise InputError(f"{path}: truncated: the header promises {header.point_count} points, the file holds {held}")
    stream = LasStream(
        path,
        kind.lower(),
        int(header.point_count),
        FileDigest(path),
        np.dtype(np.float64),
    )
    stream.header, stream.compressed, stream.copc = header, compressed, copc
    stream.extras = {"las_header": header}
    dims = [n for n in header.point_format.dimension_names if n not in ("X", "Y", "Z")]
    empty = laspy.ScaleAwarePointRecord.zeros(0, header=header)
    stream.names = {name: np.asarray(empty[name]).copy() for name in dims}
    return stream


def copc_levels(stream: LasStream, limit: int) -> tuple[int, int]:
    """(levels, points): the most octree levels of a COPC file whose points number at most ``limit``
    (at least the root's), read from its hierarchy pages."""
    per_level = copc_hierarchy(stream.path)
    levels, total = 0, 0
    for level in sorted(per_level):
        if levels and total + per_level[level] > limit:
            break
        levels, total = level + 1, total + per_level[level]
    return levels, total


_ENTRY = struct.Struct("<4iQii")  # COPC 1.0 hierarchy entry: key (level, x, y, z), offset, byte size, point count
_PAGE_BLOCK = 1 << 20


def copc_hierarchy(path: str) -> dict[int, int]:
    """Points per octree level, from a walk of the COPC hierarchy pages that trusts none of their numbers:
    each page lies inside the file and is read in blocks (a page claiming 2 GB allocates nothing), a
    page reached twice is a cycle, and there are no more entries than the file has room for. (laspy's
    walk follows a cycle for ever and reads a page whole.)"""
    size = os.path.getsize(path)
    per_level: dict[int, int] = {}
    with open_regular(path) as handle:
        header = handle.read(96)
        if len(header) < 96:
            raise InputError(f"{path}: COPC: truncated header")
        header_size = struct.unpack_from("<H", header, 94)[0]
        handle.seek(header_size + 54)  # the COPC info VLR's data: the first VLR, after its 54-byte header
        info = handle.read(72)
        if len(info) < 72:
            raise InputError(f"{path}: COPC: truncated info record")
        root = struct.unpack_from("<3d2d2Q", info)[5:7]
        pages, seen, budget = [(int(root[0]), int(root[1]), "the root page")], set(), size // _ENTRY.size
        while pages:
            offset, length, what = pages.pop()
            if offset in seen:
                raise InputError(f"{path}: COPC hierarchy: {what} at byte {offset} is reached twice (a cycle)")
            seen.add(offset)
            if length <= 0 or length % _ENTRY.size or offset < header_size or offset + length > size:
                raise InputError(
                    f"{path}: COPC hierarchy: {what} of {length} bytes at byte {offset} does not fit in the "
                    f"{size}-byte file (or is not a whole number of {_ENTRY.size}-byte entries)"
                )
            budget -= length // _ENTRY.size
            if budget < 0:
                raise InputError(f"{path}: COPC hierarchy: more entries than the {size}-byte file can hold")
            handle.seek(offset)
            for start in range(0, length, _PAGE_BLOCK):
                block = handle.read(min(_PAGE_BLOCK, length - start))
                for level, x, y, z, at, bytes_, count in _ENTRY.iter_unpack(block):
                    if not 0 <= level < 64:
                        raise InputError(f"{path}: COPC hierarchy: node level {level} (expected 0 to 63)")
                    if count == -1:
                        pages.append((at, bytes_, f"the page of node {level}-{x}-{y}-{z}"))
                    elif count < 0:
                        raise InputError(f"{path}: COPC hierarchy: node {level}-{x}-{y}-{z} holds {count} points")
                    else:
                        per_level[level] = per_level.get(level, 0) + count
    return per_level
