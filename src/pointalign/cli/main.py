"""The console entry point (``pointalign = pointalign.cli.main:main``), kept light on purpose.

The command group and the error boundary (``boundary.py``: click, rich, the exit codes) load inside
``main``, within its ``try``: a Ctrl-C during that tenth of a second of imports is the contract's exit 130
with nothing written, where it used to escape the console script's own import line and end the process by
SIGINT (-2), with a traceback. ``from .main import cli, Session, GateFailed`` still works (``__getattr__``).
"""

from __future__ import annotations

import sys

EXIT_INTERRUPTED = 130


def main(args: list[str] | None = None) -> None:
    """Console entry point: run the command, turn every outcome into an exit code.

    Without ``args`` (the console script, ``python -m pointalign``) the process ends there, skipping the
    interpreter's teardown when nothing else runs (boundary._end_process); a caller in the same process
    passes ``args`` and gets ``SystemExit``."""
    try:
        from .boundary import run

        run(args)
    except KeyboardInterrupt:  # before the boundary's handler was there to take it: nothing written yet
        _interrupted(args)


def _interrupted(args: list[str] | None) -> None:
    import os
    import signal

    if args is None:  # the console script: a second Ctrl-C must not end the process by the signal either
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        sys.stderr.write("pointalign: interrupted\n")
        sys.stderr.flush()
    except (OSError, ValueError):
        pass
    if args is None:
        os._exit(EXIT_INTERRUPTED)
    sys.exit(EXIT_INTERRUPTED)


def __getattr__(name: str):  # type: ignore[no-untyped-def]
    """The group and the boundary's names (``cli``, ``Session``, ``GateFailed``, the exit codes)."""
    if name.startswith("__"):
        raise AttributeError(name)
    from . import boundary

    return getattr(boundary, name)
