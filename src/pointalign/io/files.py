"""Reading input bytes once (hashed on the way) and describing what was read."""

from __future__ import annotations

import hashlib
import os
import stat
import threading
from dataclasses import asdict, dataclass, field
from typing import Any

from ..errors import InputError


@dataclass(frozen=True)
class InputInfo:
    """One entry of the result document's ``inputs``."""

    path: str
    format: str
    points: int
    sha256: str
    # the CRS the file declares (LAS/LAZ/COPC: io.clouds.survey_formats.las_crs), in the document only when there is one
    crs: dict[str, Any] | None = field(default=None, hash=False, compare=False)

    def to_dict(self) -> dict[str, object]:
        document = asdict(self)
        if self.crs is None:
            del document["crs"]
        return document


class Digest:
    """SHA-256 of some bytes, computed on a background thread: hashlib releases the GIL on large
    buffers, so the hash of a big input costs nothing while the parser's imports run."""

    _BACKGROUND_BYTES = 1 << 22

    def __init__(self, data: bytes) -> None:
        self._hexdigest: str | None = None
        self._thread: threading.Thread | None = None
        if len(data) < self._BACKGROUND_BYTES:
            self._hexdigest = hashlib.sha256(data).hexdigest()
        else:
            self._thread = threading.Thread(target=self._run, args=(data,), daemon=True)
            self._thread.start()

    def _run(self, data: bytes) -> None:
        self._hexdigest = hashlib.sha256(data).hexdigest()

    def hexdigest(self) -> str:
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        assert self._hexdigest is not None
        return self._hexdigest


_KINDS = (
    (stat.S_ISCHR, "character device"),
    (stat.S_ISBLK, "block device"),
    (stat.S_ISFIFO, "FIFO"),
    (stat.S_ISSOCK, "socket"),
    (stat.S_ISDIR, "directory"),
)


def special_kind(mode: int) -> str | None:
    """What a file of ``mode`` is when it is not a regular file ("character device", "FIFO", ...), else None."""
    if stat.S_ISREG(mode):
        return None
    return next((name for test, name in _KINDS if test(mode)), "special file")


def check_name(path: str) -> None:
    """A file name holds no NUL byte (the operating system cannot take one)."""
    if "\0" in path:
        raise InputError(f"{path!r}: a file name cannot hold a NUL byte")


def open_regular(path: str):  # type: ignore[no-untyped-def]
    """``path`` opened for reading bytes, refused unless it is a regular file (after symlinks): a device,
    a FIFO or a socket would be read without bound, or block for ever. The check is made on the opened
    descriptor (O_NONBLOCK, so that a FIFO without a writer does not block the open)."""
    check_name(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, expected a file") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None
    kind = special_kind(os.fstat(fd).st_mode)
    if kind is not None:
        os.close(fd)
        if kind == "directory":
            raise InputError(f"{path}: is a directory, expected a file")
        raise InputError(f"{path}: not a regular file ({kind})")
    if hasattr(os, "O_NONBLOCK"):
        os.set_blocking(fd, True)
    return os.fdopen(fd, "rb")


def read_head(path: str, size: int) -> bytes:
    """The first ``size`` bytes of the file at ``path``, with ``open_regular``'s refusals (a sniffer that read
    a FIFO with ``open`` would block for ever, before any reader could refuse it)."""
    with open_regular(path) as handle:
        return handle.read(size)


def read_bytes(path: str) -> tuple[bytes, Digest]:
    """The whole file and its SHA-256; InputError (naming the file) when it cannot be read or is not a
    regular file. ``-`` is standard input."""
    if path == "-":
        from .stdio import read_stdin

        data = read_stdin()
        return data, Digest(data)
    try:
        with open_regular(path) as handle:
            data = handle.read()
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, expected a file") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None
    return data, Digest(data)


# Beyond this magnitude a coordinate's cube (a RANSAC ball's volume, a box's) or a sum of squares over many
# points comes near float64's 1.8e308: no unit system gets near it (the observable universe is 1e27 m,
# 1e30 mm), so such a value is damage, not data.
COORDINATE_LIMIT = 1e50


def check_magnitude(path: str, values, what: str) -> None:  # type: ignore[no-untyped-def]
    """InputError naming ``path`` when a finite value of ``values`` is beyond ``COORDINATE_LIMIT``."""
    import numpy as np

    big = np.abs(values) > COORDINATE_LIMIT
    if big.any():
        row = int(np.flatnonzero(big.any(axis=1) if big.ndim == 2 else big)[0])
        raise InputError(f"{path}: {what} {row + 1} has a coordinate beyond ±{COORDINATE_LIMIT:g}: damaged data")


def extension(path: str) -> str:
    """The lower-case extension, which names the format; for ``-`` (standard input), its format."""
    if path == "-":
        from .stdio import stdin_extension

        return stdin_extension()
    return os.path.splitext(path)[1].lower().lstrip(".")
