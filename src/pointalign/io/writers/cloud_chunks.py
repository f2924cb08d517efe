"""Clouds written a chunk at a time into an open file (io.writers.atomic stages it under a temporary name and renames
it into place, so a failed run leaves no partial file). Each chunk is encoded by the in-memory writer of its
format and the header is written once, for the whole count: the bytes are those ``cloud_bytes`` gives for
the whole cloud. LAS/LAZ go through laspy's writer (``laspy.open(..., mode="w")``), which fills in the
header's bounds and return counts as the points pass."""

from __future__ import annotations

from typing import Any, BinaryIO

import numpy as np

from ...errors import InputError
from ..clouds.cloud import Cloud
from ..clouds.point_formats.pcd import pcd_bytes
from ..clouds.point_formats.ply import ply_bytes
from ..clouds.point_formats.text_cloud import TEXT_EXTENSIONS, text_cloud_bytes
from ..files import extension

CHUNKED_OUTPUTS = ("las", "laz", "ply", "pcd", *TEXT_EXTENSIONS)


class ChunkWriter:
    """Writes ``total`` points, in chunks, to ``handle`` in the format of ``path``. ``bounds`` is the
    (2, 3) lowest and highest coordinate of all the points (LAS takes its offsets and scale from them)."""

    def __init__(self, path: str, handle: BinaryIO, total: int, template: Cloud, bounds: np.ndarray) -> None:
        self.path, self.handle, self.total, self.ext = path, handle, total, extension(path)
        if self.ext not in CHUNKED_OUTPUTS:
            raise InputError(
                f"{path}: a cloud read in chunks is written as {', '.join('.' + e for e in CHUNKED_OUTPUTS)}"
            )
        self.written = 0
        self.header: bytes | None = None
        self._las: Any = None
        if self.ext in ("las", "laz"):
            self._open_las(template, bounds)

    def _open_las(self, template: Cloud, bounds: np.ndarray) -> None:
        from ..clouds.survey_formats.las import _header, _laspy

        laspy = _laspy()
        header = _header(
            laspy, Cloud(bounds, template.attributes, None, template.info, template.coordinate_dtype, template.extras)
        )
        header.offsets = np.floor(bounds[0])  # as las_bytes: moved points may leave the old offsets' range
        self._laspy, self._las_header = laspy, header
        self._las = laspy.open(self.handle, mode="w", header=header, do_compress=self.ext == "laz", closefd=False)

    def write(self, chunk: Cloud) -> None:
        if self.written + chunk.count > self.total:
            raise InputError(f"{self.path}: more points than the {self.total} counted")
        if self.ext in ("las", "laz"):
            self._write_las(chunk)
        else:
            self._write_encoded(chunk)
        self.written += chunk.count

    def _write_las(self, chunk: Cloud) -> None:
        from ..clouds.survey_formats.las import _written

        record = self._laspy.ScaleAwarePointRecord.zeros(chunk.count, header=self._las_header)
        record.x, record.y, record.z = chunk.points[:, 0], chunk.points[:, 1], chunk.points[:, 2]
        dimensions = set(self._las_header.point_format.dimension_names)
        for name, values in chunk.attributes.items():
            if _written(name, values, dimensions):
                stretch = name in ("red", "green", "blue") and values.dtype == np.uint8
                record[name] = values.astype(np.uint16) * 257 if stretch else values
        self._las.write_points(record)

    def _write_encoded(self, chunk: Cloud) -> None:
        if self.ext == "ply":
            encoded, marker = ply_bytes(chunk), b"end_header\n"
        elif self.ext == "pcd":
            encoded = pcd_bytes(chunk)
            marker = b"\nDATA ascii\n" if b"\nDATA ascii\n" in encoded[:4096] else b"\nDATA binary\n"
        else:
            encoded = text_cloud_bytes(chunk, self.ext)
            marker = b"\n" if self.ext == "csv" else b""
        cut = encoded.index(marker) + len(marker) if marker else 0
        header = _whole(encoded[:cut], self.ext, chunk.count, self.total)
        if self.header is None:
            self.header = header
            self.handle.write(header)
        elif header != self.header:  # an attribute encoded differently in this chunk (PCD's packed colour)
            raise InputError(
                f"{self.path}: the attributes of points {self.written + 1}-{self.written + chunk.count} change "
                f"how {self.ext.upper()} stores them: write .ply or .las"
            )
        self.handle.write(encoded[cut:])

    def close(self) -> None:
        if self.written != self.total:
            raise InputError(f"{self.path}: {self.written} points written, {self.total} counted")
        if self._las is not None:
            self._las.close()
        elif self.header is None:  # no points: the header alone
            raise InputError(f"{self.path}: no points to write")


def _whole(header: bytes, ext: str, count: int, total: int) -> bytes:
    """A chunk's header made the whole cloud's: its point count replaced by ``total``."""
    if ext == "ply":
        return header.replace(f"\nelement vertex {count}\n".encode(), f"\nelement vertex {total}\n".encode(), 1)
    if ext == "pcd":
        header = header.replace(f"\nWIDTH {count}\n".encode(), f"\nWIDTH {total}\n".encode(), 1)
        return header.replace(f"\nPOINTS {count}\n".encode(), f"\nPOINTS {total}\n".encode(), 1)
    return header
