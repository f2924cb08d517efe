"""A batch's ``--results`` kept on disk row by row, so that a killed batch loses no finished row.

Each finished row's line is appended to ``RESULTS.partial`` and flushed at once: a batch killed by
SIGKILL (or the machine's memory running out) leaves every finished row there. The batch's normal end,
and its end by SIGTERM or Ctrl-C, place ``RESULTS`` itself atomically (rows in manifest order) and
remove the partial file.
"""

from __future__ import annotations

import os
from collections.abc import Callable

from ...errors import InputError, OutputExistsError

PARTIAL_SUFFIX = ".partial"


def partial_path(results: str | None) -> str | None:
    """Where the rows of ``--results`` are kept while the batch runs (None for no file, or standard output)."""
    return None if results in (None, "-") else f"{results}{PARTIAL_SUFFIX}"


class ResultsLog:
    def __init__(self, path: str | None, overwrite: bool) -> None:
        """``path``: the --results file (None or ``-``: nothing kept on disk until the end)."""
        self.lines: dict[int, str] = {}
        self._handle = None
        self.partial = partial_path(path)
        if self.partial is None:
            return
        if os.path.lexists(self.partial) and not overwrite:
            raise OutputExistsError(
                f"{self.partial}: already exists (the finished rows of an earlier batch that was killed?); "
                "use --overwrite to replace it"
            )
        try:  # never through a symlink (the batch checked the name as an output; this closes the race)
            fd = os.open(self.partial, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_NOFOLLOW", 0), 0o666)
            self._handle = os.fdopen(fd, "w", encoding="utf-8")  # kept open for the batch's life
        except OSError as exc:
            raise InputError(f"{self.partial}: cannot write ({exc.strerror or exc})") from None

    def add(self, index: int, line: str) -> None:
        """Keep one finished row's line (``index``: its place in the manifest), on disk at once."""
        self.lines[index] = line
        if self._handle is not None:
            self._handle.write(line + "\n")
            self._handle.flush()  # in the kernel's hands: it survives this process being killed

    def text(self) -> bytes:
        """Every kept line, in manifest order."""
        return "".join(self.lines[i] + "\n" for i in sorted(self.lines)).encode()

    def close(self, place: Callable[[], None] | None = None) -> None:
        """Run ``place`` (which writes the final files), then remove the partial file; if ``place`` fails,
        the partial file is kept: it holds the finished rows."""
        if place is not None:
            place()
        if self._handle is not None:
            self._handle.close()
            self._handle = None
        if self.partial is not None and os.path.exists(self.partial):
            os.unlink(self.partial)
