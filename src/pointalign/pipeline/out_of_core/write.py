"""The moved cloud of a file read in chunks (``apply``, ``align -o`` out of core), written chunk by chunk.

A first pass over the input finds what the whole cloud's header needs (how many points, the moved points'
bounds, the largest coordinate before and after the move, which decides float32 or float64 as
pipeline.clouds.moving does); the second moves and writes each chunk. ``write_to`` is called by io.writers.atomic on a
temporary file that is renamed into place only when every chunk is written."""

from __future__ import annotations

from dataclasses import replace
from typing import BinaryIO

import numpy as np

from ...core.geometry.transform import Transform
from ...errors import InputError
from ...io.clouds.cloud import Cloud
from ...io.clouds.streaming.stream_types import CloudStream
from ...io.files import extension
from ...io.writers.cloud_chunks import ChunkWriter
from ..clouds.moving import (
    _TYPED_COORDINATES,
    PRECISIONS,
    _crs_notes,
    _resolution,
    _single_precision_note,
    coarser,
    pcd_layout_note,
)


class StreamedOutput:
    """A payload for io.writers.atomic.write_outputs: the moved stream, written by ``write_to(handle)``."""

    def __init__(self, stream: CloudStream, transform: Transform, path: str, precision: str, chunk: int) -> None:
        if precision not in PRECISIONS:
            raise InputError(f"--precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
        self.stream, self.transform, self.path, self.chunk = stream, transform, path, chunk
        total, lowest, highest, held, needed = 0, np.full(3, np.inf), np.full(3, -np.inf), 0.0, 0.0
        for points in stream.points(chunk):
            moved = transform.apply(points)
            total += points.shape[0]
            lowest, highest = np.minimum(lowest, moved.min(axis=0)), np.maximum(highest, moved.max(axis=0))
            held, needed = max(held, float(np.abs(points).max())), max(needed, float(np.abs(moved).max()))
        if total == 0:
            raise InputError(f"{stream.path}: no points left to write")
        self.total, self.bounds = total, np.vstack([lowest, highest])
        template = stream.empty_cloud()
        extremes = (np.array([[held, 0.0, 0.0]]), np.array([[needed, 0.0, 0.0]]))
        notes = _crs_notes(template, transform, path) + _single_precision_note(*extremes, path)
        self.coordinate = stream.coordinate_dtype
        dtype = stream.coordinate_dtype
        if dtype.kind == "f" and dtype.itemsize < 8 and extension(path) in _TYPED_COORDINATES:
            if precision == "double":
                self.coordinate = np.dtype(np.float64)
                notes = (f"{path}: coordinates written as float64 (--precision double)", *notes)
            elif coarser(_resolution(extremes[0], dtype), _resolution(extremes[1], dtype)):
                self.coordinate = np.dtype(np.float64)
                step, before = _resolution(extremes[1], dtype), _resolution(extremes[0], dtype)
                notes = (
                    f"{path}: coordinates written as float64, not the input's {dtype.name}: {dtype.name} would round "
                    f"the moved coordinates by up to {step / 2:.3g} (the input held them to {before / 2:.3g}); "
                    "--precision double always writes float64",
                    *notes,
                )
        layout = pcd_layout_note(self.coordinate, path)
        self.notes: tuple[str, ...] = (*notes, layout) if layout else notes
        self.template = replace(template, coordinate_dtype=self.coordinate)

    def write_to(self, handle: BinaryIO) -> None:
        writer = ChunkWriter(self.path, handle, self.total, self.template, self.bounds)
        rotation = self.transform.rotation
        for chunk in self.stream.chunks(self.chunk):
            moved = chunk.moved(self.transform.apply(chunk.points), rotation)
            writer.write(replace(moved, coordinate_dtype=self.coordinate))
        writer.close()


def streamed_unwritten(path: str, stream: CloudStream) -> list[str]:
    from ...io.clouds.formats import unwritten_attributes

    return unwritten_attributes(path, stream.empty_cloud())


def moved_stream(stream: CloudStream, transform: Transform, path: str, precision: str, chunk: int) -> StreamedOutput:
    from ...io.writers.cloud_chunks import CHUNKED_OUTPUTS

    if extension(path) not in CHUNKED_OUTPUTS:
        raise InputError(f"{path}: a cloud read in chunks is written as {', '.join('.' + e for e in CHUNKED_OUTPUTS)}")
    return StreamedOutput(stream, transform, path, precision, chunk)


def stream_of(cloud: Cloud | None) -> CloudStream | None:
    """The stream a kept (out-of-core) cloud came from, else None."""
    stream = cloud.extras.get("stream") if cloud is not None else None
    return stream if isinstance(stream, CloudStream) else None
