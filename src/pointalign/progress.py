"""Progress of a long run: the pipeline names the stage it enters, whoever listens shows it.

The pipeline calls ``report(stage, detail)`` as it goes (reading a file, computing features, RANSAC, each
ICP level); by default nobody listens and a call costs a context-variable lookup. The CLI listens with a
one-line display on a terminal (``cli/rendering/progress_line.py``); a library user can pass any callable::

    with pointalign.progress.listening(lambda stage, detail: print(stage, detail)):
        pointalign.align("a.ply", "b.ply")

This module imports nothing: the pipeline stays free of rich and of any display.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar

Listener = Callable[[str, str], None]

_listener: ContextVar[Listener | None] = ContextVar("pointalign_progress", default=None)


def report(stage: str, detail: str = "") -> None:
    """Tell the listener, if any, that the run enters ``stage`` (``detail``: what it works on)."""
    listener = _listener.get()
    if listener is not None:
        listener(stage, detail)


@contextmanager
def listening(listener: Listener | None) -> Iterator[None]:
    """Send the stages reported inside the block to ``listener`` (None: to nobody)."""
    token = _listener.set(listener)
    try:
        yield
    finally:
        _listener.reset(token)
