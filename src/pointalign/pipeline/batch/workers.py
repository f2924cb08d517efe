"""Batch rows in worker processes that may die or hang without taking the batch with them.

``concurrent.futures.ProcessPoolExecutor`` breaks as a whole when one worker dies (every pending
future fails with BrokenProcessPool, the finished rows' results are lost) and has no per-task
timeout. Here each worker is one process with its own pipe: a worker that dies (a native abort, the
out-of-memory killer) costs only the row it was running, which becomes that row's ``error`` record;
a row running past ``row_timeout`` seconds is stopped (SIGTERM, so its temporary files are removed,
then SIGKILL) and recorded as such; a fresh worker takes the next row.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import signal
import sys
import time
from collections.abc import Iterator
from multiprocessing.connection import Connection, wait
from typing import Any

from ...errors import Terminated, raise_terminated
from ...io.manifest import Row
from ..result import error_document
from .run import run_row

EXIT_TIMEOUT = 1  # the row's alignment did not finish: a failed alignment, not bad input
EXIT_DIED = 70  # nothing should kill a worker: a bug (or the machine's memory ran out)
_GRACE_S = 2.0
_PR_SET_PDEATHSIG = 1  # linux/prctl.h
_STARTED = "started"


# What a row may run that ``align`` imports only when it runs it (a one-off command need not import the
# rest): a worker imports them once before its first row, so that a row's clock (--row-timeout) holds the
# row's work, not the worker's imports.
_ROW_MODULES = (
    "pointalign.core.robust.snooping",
    "pointalign.core.estimators.uncertainty",
    "pointalign.io.clouds.formats",
    "pointalign.io.pairs.correspondences",
    "pointalign.io.writers.residuals",
    "pointalign.io.transforms",
    "pointalign.pipeline.clouds.registration",
)


def _worker(connection: Connection, parent: int) -> None:
    signal.signal(signal.SIGTERM, raise_terminated)  # a stopped row still removes its temporary files
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    try:
        _die_with(parent)
        _serve(connection)
    except Terminated:  # stopped (by the parent, or from outside): cleaned up, and no traceback
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGTERM)  # end by the signal, so the parent's record names it


def _serve(connection: Connection) -> None:
    import importlib

    for module in _ROW_MODULES:
        importlib.import_module(module)
    while True:
        try:
            task = connection.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        row, arguments = task
        connection.send(_STARTED)  # the row's clock starts now, not while the worker was importing
        connection.send(run_row(row, *arguments))


def _die_with(parent: int) -> None:
    """Have the kernel stop this worker when the batch dies, even by SIGKILL (Linux: PR_SET_PDEATHSIG),
    so that no orphan keeps aligning. SIGTERM, so that the row's temporary files are removed."""
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:  # the parent died before the request took effect
        raise Terminated()


def failure_record(row: Row, kind: str, message: str, code: int) -> dict[str, Any]:
    document = error_document(kind, message)
    return {"row": row.index, "name": row.name, "status": "error", "exit_code": code, "result": document}


class _Slot:
    """One worker process and the row it is running."""

    def __init__(self, context: Any) -> None:
        self.connection, child = context.Pipe()
        self.process = context.Process(target=_worker, args=(child, os.getpid()), daemon=True)
        self.process.start()
        child.close()
        self.task: tuple[int, Row, float] | None = None

    def start(self, index: int, row: Row, arguments: tuple[Any, ...]) -> None:
        self.connection.send((row, arguments))
        self.task = (index, row, math.inf)  # started when the worker says so

    def stop(self, grace: float = 0.0) -> None:
        self.process.join(grace)  # an idle worker told to quit (None) ends on its own, silently
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(_GRACE_S)
        if self.process.is_alive():
            self.process.kill()
        self.process.join()
        self.connection.close()


def _death(process: Any) -> str:
    code = process.exitcode
    if code is not None and code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"the worker process running this row was killed by {name}"
    return f"the worker process running this row exited with code {code} before it finished"


def run_in_workers(
    rows: list[Row], arguments: tuple[Any, ...], jobs: int, row_timeout: float | None
) -> Iterator[tuple[int, dict[str, Any]]]:
    """(index, record) for every row, in completion order, from ``jobs`` worker processes."""
    context = multiprocessing.get_context("spawn")  # not fork: a forked BLAS/OpenMP runtime can deadlock
    pending = list(enumerate(rows))[::-1]
    slots: list[_Slot] = []
    try:
        while pending or any(s.task for s in slots):
            for slot in slots:
                if slot.task is None and pending:
                    slot.start(*pending.pop(), arguments)
            while pending and len(slots) < jobs:
                slot = _Slot(context)
                slots.append(slot)
                slot.start(*pending.pop(), arguments)
            busy = [s for s in slots if s.task]
            timeout = None
            if row_timeout is not None:
                now = time.monotonic()
                deadlines = [s.task[2] + row_timeout - now for s in busy if s.task and s.task[2] < math.inf]
                timeout = max(0.0, min(deadlines)) if deadlines else None
            ready = set(wait([s.connection for s in busy] + [s.process.sentinel for s in busy], timeout))
            for slot in busy:
                assert slot.task is not None
                index, row, started = slot.task
                record = None
                if slot.connection in ready:
                    try:
                        record = slot.connection.recv()
                    except (EOFError, OSError):
                        record = None
                    if record == _STARTED:
                        slot.task = (index, row, time.monotonic())
                        continue
                    if record is not None:
                        slot.task = None
                        yield index, record
                        continue
                died = slot.process.sentinel in ready or slot.connection in ready
                late = row_timeout is not None and time.monotonic() - started >= row_timeout
                if not (died or late):
                    continue
                slot.stop()
                if died and not late:
                    failure = failure_record(row, "worker_died", _death(slot.process), EXIT_DIED)
                else:
                    message = f"stopped after --row-timeout {row_timeout:g} s: the row ran longer"
                    failure = failure_record(row, "timeout", message, EXIT_TIMEOUT)
                slots[slots.index(slot)] = _Slot(context) if pending else _idle(slot)
                yield index, failure
    finally:
        for slot in slots:
            if slot.process.is_alive() and slot.task is None:
                try:
                    slot.connection.send(None)
                except OSError:
                    pass
            slot.stop(_GRACE_S if slot.task is None else 0.0)


def _idle(slot: _Slot) -> _Slot:
    """A stopped slot left in place when no row needs a new worker."""
    slot.task = None
    return slot
