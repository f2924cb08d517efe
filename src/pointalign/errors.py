"""The exception family every layer raises; only ``cli`` turns them into exit codes."""

from __future__ import annotations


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


def raise_terminated(signum: int, frame: object) -> None:
    """A SIGTERM handler: raise Terminated in the main thread."""
    raise Terminated()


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
