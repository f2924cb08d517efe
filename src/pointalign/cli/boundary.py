"""The command group and the one error boundary that maps every failure to an exit code (entered through
``main.main``, the console script, which loads this module)."""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass

import click

from ..version import __version__
from .lazy_group import LazyGroup

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_GATE, EXIT_INTERNAL = 0, 1, 2, 3, 70


@dataclass
class Session:
    """What the boundary needs to know about the running command."""

    json: bool = False
    verbose: int = 0
    quiet: bool = False


class GateFailed(Exception):
    """Raised by a command after writing its outputs, when a gate failed (exit 3)."""


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, "--version", prog_name="pointalign")
@click.option("-v", "--verbose", count=True, help="More detail on stderr, for every command (as the command's -v).")
@click.option("-q", "--quiet", is_flag=True, help="Nothing on stderr but errors, for every command.")
@click.pass_context
def cli(ctx: click.Context, verbose: int, quiet: bool) -> None:
    """Estimate the transform that maps a SOURCE point set onto a TARGET: target ~ s*R*source + t.

    \b
    Examples:
      pointalign align pairs.csv                      # a file of matched pairs
      pointalign align pairs.csv --ransac --threshold 0.05 -t T.txt
      pointalign align source.csv target.csv --pairing id --json
      pointalign info pairs.csv
      pointalign demo

    Exit codes: 0 ok, 1 alignment failed, 2 bad input or usage, 3 a gate failed, 70 internal error.
    A file name '-' is standard input or output. Without a command, this help goes to stderr (exit 2).
    """
    from .parsing.group_options import pass_down

    pass_down(ctx, verbose, quiet)


def _exit_code(exc: BaseException) -> int:
    from ..errors import DegenerateError, NoConsensusError, NotConvergedError, PointAlignError

    if isinstance(exc, (DegenerateError, NoConsensusError, NotConvergedError)):
        return EXIT_FAILED
    if isinstance(exc, (PointAlignError, click.ClickException)):
        return EXIT_USAGE
    return EXIT_INTERNAL


def _error_kind(exc: BaseException) -> str:
    from ..errors import PointAlignError

    if isinstance(exc, PointAlignError):
        return exc.kind
    if isinstance(exc, click.ClickException):
        return "usage"
    return "internal"


def _report(exc: BaseException, session: Session, args: list[str]) -> int:
    code = _exit_code(exc)
    if isinstance(exc, click.exceptions.NoArgsIsHelpError):  # `pointalign` alone: the help, as click shows it
        click.echo(exc.format_message(), err=True)
        return EXIT_USAGE
    message = exc.format_message() if isinstance(exc, click.ClickException) else str(exc)
    from ..errors import one_line

    message = one_line(message)  # one line, whatever the exception carried
    if code == EXIT_INTERNAL:
        message = f"internal error ({type(exc).__name__}: {message}); please report it" + (
            "" if session.verbose else " (run with -v for the traceback)"
        )
        if session.verbose:
            import traceback  # only an internal error's -v needs it (traceback, linecache: start-up CPU)

            traceback.print_exception(exc, file=sys.stderr)
    if session.json or "--json" in args:
        from ..pipeline.result import error_document

        try:
            click.echo(json.dumps(error_document(_error_kind(exc), message), indent=2))
        except BrokenPipeError:
            _silence_stdout()
        except OSError as refused:  # the error still reaches stderr below, and the write's own failure with it
            _silence_stdout()
            message += f" (and standard output: cannot write ({refused.strerror or refused}))"
    if isinstance(exc, click.UsageError):  # click's "Try 'pointalign align --help' for help." survives
        from .parsing.group_options import usage_hint

        message += usage_hint(exc, message)
    click.echo(f"pointalign: error: {message}", err=True)
    return code


def run(args: list[str] | None = None) -> None:
    """Run the command, turn every outcome into an exit code (``main.main`` calls it)."""
    argv = list(sys.argv[1:] if args is None else args)
    session = Session()
    from ..errors import Terminated, raise_interrupted, raise_terminated, redeliver_lost_stops
    # each command's module is imported when the command is looked up (lazy_group.py)

    _reset_io_state()
    redeliver_lost_stops()  # a Ctrl-C (or SIGTERM) that Python could not raise is sent again, never lost

    previous = _on_sigterm(raise_terminated)
    previous_sigint = _on_sigint(raise_interrupted)
    try:
        code = cli.main(argv, prog_name="pointalign", standalone_mode=False, obj=session)
        if args is None:  # the console script's outcome is written: a Ctrl-C during the interpreter's exit
            _ignore_sigint()  # would end the process by SIGINT (-2), with nothing to undo
        code = code if isinstance(code, int) else EXIT_OK
    except GateFailed as exc:  # printed even with -q: like an error, it is what the exit code means
        click.echo(f"pointalign: gate failed: {exc}", err=True)
        code = EXIT_GATE
    except click.exceptions.Exit as exc:
        code = exc.exit_code
    except click.exceptions.Abort:  # click's name for a KeyboardInterrupt
        _remove_created()
        click.echo("pointalign: aborted", err=True)
        code = 130
    except KeyboardInterrupt:
        _remove_created()
        click.echo("pointalign: interrupted", err=True)
        code = 130
    except Terminated:  # SIGTERM (timeout, CI cancellation, docker stop): cleaned up as for Ctrl-C
        _remove_created()
        click.echo("pointalign: terminated", err=True)
        code = 143
    except BrokenPipeError:
        code = EXIT_OK
    except MemoryError:  # the machine's (or ulimit -v's) limit, not a bug: the user's to raise or work around
        from ..errors import NOT_ENOUGH_MEMORY, InputError

        code = _report(InputError(NOT_ENOUGH_MEMORY), session, argv)
    except Exception as exc:  # the boundary: nothing escapes as a bare traceback
        if _stdout_failed(exc):  # `> /dev/full`, a full disk or quota under a redirect: bad output, not a bug
            _remove_created()
            _silence_stdout()
            message = f"standard output: cannot write ({exc.strerror or exc})"  # type: ignore[attr-defined]
            click.echo(f"pointalign: error: {message}", err=True)
            code = EXIT_USAGE
        elif _interrupted(exc):  # Ctrl-C inside a native import or call, re-raised as another error
            _remove_created()
            click.echo("pointalign: interrupted", err=True)
            code = 130
        else:
            code = _report(exc, session, argv)
    finally:
        _on_sigterm(previous)
        if args is None:  # and after a failure's message, as after an outcome written
            _ignore_sigint()
        else:  # a caller in the same process gets its handler back
            _on_sigint(previous_sigint)
    _reset_io_state()  # a caller in the same process (a test, a notebook) starts from the defaults
    # After a KeyboardInterrupt the interpreter's own shutdown would end the process by SIGINT (-2): skip it,
    # so the shell sees the code the contract documents. Otherwise skip it when it has nothing left to do.
    if args is None and (code == 130 or _shutdown_is_idle()):
        _end_process(code)
    sys.exit(code)


def _shutdown_is_idle() -> bool:
    """Whether the interpreter's own shutdown has nothing to do that the end of the process does not: no other
    thread to wait for (nor a hook run when threads end, as concurrent.futures registers). Tearing down the
    modules and freeing every array then only costs CPU: 20-35 ms of a bunny pair's second (docs/performance.md,
    "The fixed cost of a process")."""
    import threading

    return threading.active_count() == 1 and not getattr(threading, "_threading_atexits", None)


def _end_process(code: int) -> None:
    """End the console script with ``code`` as the interpreter's exit would, less its teardown: the atexit
    hooks run, then the standard streams are flushed. A last flush of standard output that the system refuses
    is the error a refused write is (exit 2, one line); a broken pipe stays silent, as everywhere else."""
    import atexit
    import os

    atexit._run_exitfuncs()
    try:
        if sys.stdout is not None:
            sys.stdout.flush()
    except BrokenPipeError:
        _silence_stdout()
    except (OSError, ValueError) as exc:
        _silence_stdout()
        if code == EXIT_OK:
            click.echo(f"pointalign: error: standard output: cannot write ({getattr(exc, 'strerror', exc)})", err=True)
            code = EXIT_USAGE
    try:
        if sys.stderr is not None:
            sys.stderr.flush()
    except (OSError, ValueError):
        pass
    os._exit(code)


def _stdout_failed(exc: BaseException) -> bool:
    """Whether ``exc`` is a write to standard output that the system refused (ENOSPC, EDQUOT, EFBIG, EIO): some
    frame of its traceback holds the stream (click.echo's ``file``, stdio.write_stdout's ``stream``)."""
    if not isinstance(exc, OSError) or isinstance(exc, BrokenPipeError):
        return False
    streams = {id(s) for s in (sys.stdout, getattr(sys.stdout, "buffer", None), sys.__stdout__) if s is not None}
    tb = exc.__traceback__
    while tb is not None:
        if any(id(value) in streams for value in tb.tb_frame.f_locals.values()):
            return True
        tb = tb.tb_next
    return False


def _silence_stdout() -> None:
    """Point standard output at /dev/null, so the interpreter's last flush of what the failed write left
    buffered cannot fail again (the recipe of Python's documentation for a broken pipe)."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # no real descriptor (a test's captured stream)
        pass


def _interrupted(exc: BaseException) -> bool:
    """Whether a KeyboardInterrupt is among the causes of ``exc`` (pybind11 turns one into ImportError)."""
    seen = 0
    cause: BaseException | None = exc
    while cause is not None and seen < 100:
        if isinstance(cause, KeyboardInterrupt):
            return True
        cause, seen = cause.__cause__ or cause.__context__, seen + 1
    return False


def _reset_io_state() -> None:
    """Standard input and the E57 options are per run (set by the command's options)."""
    from ..io import stdio

    stdio.reset()
    atomic = sys.modules.get("pointalign.io.writers.atomic")  # not imported yet: nothing written, nothing to forget
    if atomic is not None:
        atomic.keep_created()  # the previous command's files are its own
    # not imported yet: nothing to reset (and --help stays fast)
    e57 = sys.modules.get("pointalign.io.clouds.survey_formats.e57")
    if e57 is not None:
        e57.set_e57_options()


def _remove_created() -> None:
    """A command stopped after it wrote its outputs (while it printed its summary) leaves none of them."""
    atomic = sys.modules.get("pointalign.io.writers.atomic")  # not imported: the command wrote nothing
    if atomic is not None:
        atomic.remove_created()


def _ignore_sigint() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _on_sigterm(handler):  # type: ignore[no-untyped-def]
    """Install ``handler`` for SIGTERM (in the main thread; elsewhere nothing) and return the one it replaced."""
    import signal
    import threading

    if handler is _NOT_INSTALLED or threading.current_thread() is not threading.main_thread():
        return _NOT_INSTALLED
    return signal.signal(signal.SIGTERM, signal.SIG_DFL if handler is None else handler)


def _on_sigint(handler):  # type: ignore[no-untyped-def]
    """Install ``handler`` for SIGINT in place of Python's own (only: a shell that ignores SIGINT, or a caller's
    own handler, keeps it) and return the one it replaced."""
    import signal
    import threading

    if handler is _NOT_INSTALLED or threading.current_thread() is not threading.main_thread():
        return _NOT_INSTALLED
    if handler is not signal.default_int_handler and signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        return _NOT_INSTALLED
    return signal.signal(signal.SIGINT, handler)


_NOT_INSTALLED = object()
