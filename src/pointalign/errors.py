"""The exception family every layer raises; only ``cli`` turns them into exit codes."""

from __future__ import annotations

from typing import Any


class PointAlignError(Exception):
    """Root of every error pointalign raises on purpose."""

    kind = "error"


class InputError(PointAlignError):
    """A file, row, cell or argument is not what was expected (exit code 2)."""

    kind = "bad_input"


class NotPairsLayoutError(InputError):
    """A table whose columns are not a correspondence layout (it may well be a cloud: ``info`` asks)."""


class OutputExistsError(InputError):
    """An output file exists and ``overwrite`` was not given (exit code 2)."""

    kind = "output_exists"


class DegenerateError(PointAlignError):
    """The geometry does not determine the transform: too few, coincident or collinear points (exit 1)."""

    kind = "degenerate"


class RowsDoNotCorrespondError(DegenerateError):
    """Kept for imports: ``auto`` no longer pairs tables by row, so nothing raises it (issue #22; exit 1)."""

    kind = "rows_do_not_correspond"


class UnverifiedError(DegenerateError):
    """The data do not support the registered pose: no overlap, ambiguous, a flat basin (exit 1, unless
    --accept-unverified)."""

    kind = "unverified"


class NoConsensusError(PointAlignError):
    """Robust estimation found no set of inliers to trust (exit 1)."""

    kind = "no_consensus"


class NotConvergedError(PointAlignError):
    """An iterative refinement stopped before converging and convergence was required (exit 1)."""

    kind = "not_converged"


class MissingDependencyError(PointAlignError):
    """An optional library needed for this path is not importable (exit 2)."""

    kind = "missing_dependency"


class InternalError(PointAlignError):
    """A failure pointalign did not expect (a bug, or a library below it), raised by the Python API with the
    original exception chained, so that library users catch one family."""

    kind = "internal"


class Terminated(BaseException):
    """SIGTERM arrived (``timeout``, CI cancellation, ``docker stop``): it unwinds like KeyboardInterrupt, so that
    cleanups run (no temporary output is left), and the command exits 143."""


NOT_ENOUGH_MEMORY = (
    "not enough memory to finish (MemoryError); raise the limit (ulimit -v), or use --out-of-core / "
    "a smaller --chunk-points"
)


def raise_terminated(signum: int, frame: Any) -> None:
    """A SIGTERM handler: raise Terminated in the main thread, unless an import is running there.

    An exception raised into an import can be swallowed (numpy.random's compiled module did: a batch
    stopped during a row's first imports ran its rows on for minutes and exited 1), and it would leave a
    half-imported module behind: the signal is sent again a moment later, until the import is done."""
    _stop(signum, frame, Terminated)


def raise_interrupted(signum: int, frame: Any) -> None:
    """A SIGINT handler: KeyboardInterrupt, as Python's own, but not inside an import (a Ctrl-C in a compiled
    module's import came out as ImportError("Failed to import 'zlib.decompress'"), an internal error, exit 70):
    sent again a moment later, as ``raise_terminated`` does."""
    _stop(signum, frame, KeyboardInterrupt)


def _stop(signum: int, frame: Any, stop: type[BaseException]) -> None:
    if _deferred(frame):
        _send_again(signum)
        return
    redeliver_lost_stops()
    raise stop()


_DEFER_S = 2.0  # at most this long: code run by an import (a script's top level) must still be stoppable
_deferring_since: list[float] = []


def _deferred(frame: Any) -> bool:
    """Whether the stop waits for the import (or hook) under ``frame`` to end, for at most ``_DEFER_S``."""
    import time

    if not _cannot_raise(frame):
        _deferring_since.clear()
        return False
    if not _deferring_since:
        _deferring_since.append(time.monotonic())
    if time.monotonic() - _deferring_since[0] < _DEFER_S:
        return True
    _deferring_since.clear()
    return False


def _cannot_raise(frame: Any) -> bool:
    """Whether ``frame`` runs inside an import, or inside the hook below (an exception there is lost too)."""
    while frame is not None:
        if frame.f_code.co_filename.startswith("<frozen importlib") or frame.f_code in _SENDING:
            return True
        frame = frame.f_back
    return False


def _send_again(signum: int, delay_s: float = 0.02) -> None:
    import signal
    import threading

    main = threading.main_thread().ident
    timer = threading.Timer(delay_s, signal.pthread_kill, args=(main, signum))  # a real signal: it ends a sleep
    timer.daemon = True
    timer.start()


def redeliver_lost_stops() -> None:
    """Have a stop that Python could not raise delivered again, so that it is never lost.

    A signal's exception raised while a weakref callback or ``__del__`` runs is only reported as
    "unraisable", and the program goes on; the hook turns that report into the same signal sent again."""
    import sys

    if getattr(sys.unraisablehook, "redelivers_stops", False):
        return
    previous = sys.unraisablehook

    def hook(unraisable: Any) -> None:
        import signal

        if isinstance(unraisable.exc_value, (Terminated, KeyboardInterrupt)):
            _send_again(signal.SIGTERM if isinstance(unraisable.exc_value, Terminated) else signal.SIGINT)
            return
        previous(unraisable)

    hook.redelivers_stops = True  # type: ignore[attr-defined]
    _SENDING.update({hook.__code__, _send_again.__code__})
    sys.unraisablehook = hook


_SENDING: set[Any] = set()  # the code objects of the hook and of what it calls


_ESCAPES = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def one_line(message: str) -> str:
    """``message`` on one line, its control characters written as escapes (``\\n``, ``\\x1b``) rather than
    collapsed into spaces: a newline in a file name stays visible, and a terminal escape stays inert."""
    import re

    return re.sub(
        "[\x00-\x1f\x7f]", lambda m: _ESCAPES.get(m.group(), f"\\x{ord(m.group()):02x}"), message.strip()
    )


def suggestion(name: str, known: list[str] | tuple[str, ...]) -> str:
    """`` (did you mean 'max_iterations'?)`` for a name close to a known one, else an empty string."""
    import difflib

    close = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""
