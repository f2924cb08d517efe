"""What every chunked reader shares: the stream of a cloud read in chunks, the file's digest computed beside
the reading, and the refusal of a file that is read whole. The format readers (las_chunks, binary_chunks)
import these; open_stream.py chooses among them."""

from __future__ import annotations

import hashlib
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ....errors import InputError
from ...files import COORDINATE_LIMIT, InputInfo, open_regular
from ..cloud import Cloud


class FileDigest:
    """SHA-256 of a file read in blocks on a background thread (hashlib releases the GIL), so that hashing a
    2 GB input overlaps the reading of its points instead of holding all its bytes."""

    _BLOCK = 1 << 23

    def __init__(self, path: str) -> None:
        self.path = path
        self._hexdigest: str | None = None
        self._error: Exception | None = None
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._started = False

    def start(self) -> None:
        """Start hashing (a stream opened only to read its header count is never hashed)."""
        if not self._started:
            self._started = True
            self._thread.start()

    def _run(self) -> None:
        digest = hashlib.sha256()
        try:
            with open_regular(self.path) as handle:
                while block := handle.read(self._BLOCK):
                    digest.update(block)
        except OSError as exc:
            self._error = InputError(f"{self.path}: cannot read ({exc.strerror or exc})")
            return
        except InputError as exc:
            self._error = exc
            return
        self._hexdigest = digest.hexdigest()

    def hexdigest(self) -> str:
        self.start()
        self._thread.join()
        if self._error is not None:
            raise self._error
        assert self._hexdigest is not None
        return self._hexdigest


@dataclass
class CloudStream:
    """A cloud file read chunk by chunk. ``count`` is the header's number of points; ``names`` the
    attributes each chunk carries (with their dtypes); ``extras`` what a writer of the same format needs."""

    path: str
    format: str
    count: int
    digest: FileDigest
    coordinate_dtype: np.dtype
    names: dict[str, np.ndarray] = field(default_factory=dict)  # each attribute's values for no points
    extras: dict[str, Any] = field(default_factory=dict)
    nan: str = "error"
    dropped: int = 0  # non-finite points dropped so far under --nan drop

    def info(self) -> InputInfo:
        from ..survey_formats.las_crs import declared_crs

        header = self.extras.get("las_header")
        crs = declared_crs(header) if header is not None else None
        return InputInfo(self.path, self.format, self.count, self.digest.hexdigest(), crs)

    def raw_chunks(self, size: int) -> Iterator[Cloud]:  # pragma: no cover - each format's own
        raise NotImplementedError

    def chunks(self, size: int) -> Iterator[Cloud]:
        """Clouds of at most ``size`` points each, in file order, checked as ``read_cloud`` checks a whole
        file: non-finite or absurd coordinates refused (``nan='error'``, naming the point) or dropped."""
        self.dropped = 0
        start = 0
        for chunk in self.raw_chunks(size):
            yield self._finite(chunk, start)
            start += chunk.count

    def points(self, size: int) -> Iterator[np.ndarray]:
        for chunk in self.chunks(size):
            yield chunk.points

    def _finite(self, chunk: Cloud, start: int) -> Cloud:
        finite = np.isfinite(chunk.points).all(axis=1)
        big = np.abs(np.where(np.isfinite(chunk.points), chunk.points, 0.0)) > COORDINATE_LIMIT
        if big.any():
            row = start + int(np.flatnonzero(big.any(axis=1))[0])
            raise InputError(
                f"{self.path}: point {row + 1} has a coordinate beyond ±{COORDINATE_LIMIT:g}: damaged data"
            )
        if finite.all():
            return chunk
        if self.nan == "drop":
            self.dropped += int((~finite).sum())
            return chunk.select(finite)
        row = int(np.flatnonzero(~finite)[0])
        values = ", ".join(repr(float(v)) for v in chunk.points[row])
        raise InputError(
            f"{self.path}: point {start + row + 1}: coordinates ({values}) are not finite "
            "(use --nan drop to skip such points)"
        )

    def empty_cloud(self) -> Cloud:
        """A cloud of no points with this stream's attributes and extras: what writers build headers from."""
        attributes = dict(self.names)
        return Cloud(np.zeros((0, 3)), attributes, None, self.info(), self.coordinate_dtype, dict(self.extras))


class NotStreamable(InputError):
    """A file the chunked readers do not take (ascii PLY, compressed PCD, other formats): read it whole."""


def with_info(chunk: Cloud, info: InputInfo) -> Cloud:
    return replace(chunk, info=info)
