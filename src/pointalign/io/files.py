"""Reading input bytes once (hashed on the way) and describing what was read."""

from __future__ import annotations

import hashlib
import os
import threading
from dataclasses import asdict, dataclass

from ..errors import InputError


@dataclass(frozen=True)
class InputInfo:
    """One entry of the result document's ``inputs``."""

    path: str
    format: str
    points: int
    sha256: str

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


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


def read_bytes(path: str) -> tuple[bytes, Digest]:
    """The whole file and its SHA-256; InputError (naming the file) when it cannot be read. ``-`` is
    standard input."""
    if path == "-":
        from .stdio import read_stdin

        data = read_stdin()
        return data, Digest(data)
    try:
        with open(path, "rb") as handle:
            data = handle.read()
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, expected a file") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None
    return data, Digest(data)


def extension(path: str) -> str:
    """The lower-case extension, which names the format; for ``-`` (standard input), its format."""
    if path == "-":
        from .stdio import stdin_extension

        return stdin_extension()
    return os.path.splitext(path)[1].lower().lstrip(".")
