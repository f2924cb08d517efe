"""Printing rich renderables for people: on a terminal as rich lays them out; elsewhere (a log, CI, a
pipe) without folding long lines at an assumed 80 columns and without the spaces that pad table cells."""

from __future__ import annotations

import sys
from typing import Any

_UNFOLDED = 4000  # columns "wide enough" for a log line: nothing is folded


def print_renderables(*renderables: Any, err: bool = True, soft_wrap: tuple[bool, ...] = ()) -> None:
    """Print each renderable; ``soft_wrap[i]`` keeps renderable i's lines whole even on a narrow terminal
    (the terminal wraps them, rich does not break them: a matrix row stays one line)."""
    from rich.console import Console

    stream = sys.stderr if err else sys.stdout
    tty = stream.isatty()
    console = Console(file=stream, highlight=False, width=None if tty else _UNFOLDED)
    wraps = soft_wrap + (False,) * (len(renderables) - len(soft_wrap))
    if tty:
        for renderable, wrap in zip(renderables, wraps, strict=True):
            console.print(renderable, soft_wrap=wrap)
        return
    with console.capture() as captured:
        for renderable, wrap in zip(renderables, wraps, strict=True):
            console.print(renderable, soft_wrap=wrap)
    lines = captured.get().splitlines()
    stream.write("".join(line.rstrip() + "\n" for line in lines))
    stream.flush()
