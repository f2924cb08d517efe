"""The progress line on a terminal: the stage of a long single run and the time so far, on stderr.

Shown only when stderr is a terminal and ``-q`` is not given, and only once the run has taken half a
second (a quick job never flashes it; ``POINTALIGN_PROGRESS_AFTER`` sets the delay); it disappears before
the summary is printed. Piped, logged or
quiet runs get nothing, so stderr stays the summary and the warnings."""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

from ...progress import listening

_DELAY_S = 0.5  # POINTALIGN_PROGRESS_AFTER overrides it (seconds; 0 shows the line at once)


@contextmanager
def progress_line(quiet: bool) -> Iterator[None]:
    if quiet or not sys.stderr.isatty():
        yield
        return
    from rich.console import Console

    console = Console(stderr=True, highlight=False)
    started = time.perf_counter()
    state = {"text": "starting"}

    class Line:  # rendered at each refresh: the time runs on between stages
        def __rich__(self) -> object:
            from rich.text import Text

            return Text(state["text"]) + Text(f"  {time.perf_counter() - started:.1f} s", style="dim")

    line = Line()
    status = console.status(line, spinner="dots")
    lock = threading.Lock()
    shown = {"on": False}

    def show() -> None:
        with lock:
            if not shown["on"]:
                status.start()
                shown["on"] = True

    def on_stage(stage: str, detail: str) -> None:
        state["text"] = f"{stage}: {detail}" if detail else stage
        with lock:
            if shown["on"]:
                status.update(line)  # drawn now: a stage shorter than a refresh is still seen

    try:
        delay = float(os.environ.get("POINTALIGN_PROGRESS_AFTER", _DELAY_S))
    except ValueError:
        delay = _DELAY_S
    timer = threading.Timer(delay, show)
    timer.daemon = True
    timer.start()
    try:
        with listening(on_stage):
            yield
    finally:
        timer.cancel()
        with lock:
            if shown["on"]:
                status.stop()
            shown["on"] = False
