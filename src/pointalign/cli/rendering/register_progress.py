"""Progress of ``pointalign register`` on stderr: one line per edge, and on a terminal a progress bar.

Every candidate pair, once registered (or skipped), gets its line: ``[k/N] source -> target: edge, fitness
.., rmse .. (s)`` or ``skipped (kind)``. On a terminal (and without ``-q``) a bar below those lines counts
the edges done, with the time so far and, when the edges run in this process, the pair being registered
and its stage (features, RANSAC, each ICP level: what ``align`` shows). Piped or logged runs get the lines
only; ``-q`` gets nothing.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import click

from ...progress import listening

Report = Callable[[Any, Any, Any], None]
Runner = Callable[[Callable[[Any], Any], list[Any]], Iterator[tuple[int, Any]]]


def edge_line(count: int, total: int, outcome: Any, source: Any, target: Any) -> str:
    if outcome.edge is not None:
        what = f"edge, fitness {outcome.edge.fitness:.3f}, rmse {outcome.edge.rmse:.3g}"
        start = getattr(outcome, "start", "features")
        if start in ("init", "predicted"):
            what += ", from the initial poses" if start == "init" else ", from the predicted pose"
    else:
        what = f"skipped ({outcome.kind})"
    beyond = "a pair that joins two groups of scans" if getattr(outcome, "stage", "") == "bridge" else ""
    where = f"{count}/{total}" if count <= total else f"{count}, {beyond or 'a loop closure the poses suggest'}"
    return f"[{where}] {source.name} -> {target.name}: {what} ({outcome.seconds:.1f} s)"


@contextmanager
def edge_progress(quiet: bool, total: int, runner: Runner, serial: bool) -> Iterator[tuple[Report, Runner]]:
    """(the callback register_many calls with each outcome, the runner to give it). ``serial``: the
    runner calls the function in this process (its stages can be shown)."""
    done = [0]
    if quiet:
        yield (lambda *_: None), runner
        return
    if not sys.stderr.isatty():

        def line(outcome: Any, source: Any, target: Any) -> None:
            done[0] += 1
            click.echo(edge_line(done[0], total, outcome, source, target), err=True)

        yield line, runner
        return
    from rich.console import Console
    from rich.markup import escape
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    console = Console(stderr=True, highlight=False)
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("[dim]{task.fields[stage]}"),
    )
    with Progress(*columns, console=console, transient=True) as progress:
        task = progress.add_task("edges", total=total, stage="")
        current = {"pair": ""}

        def report(outcome: Any, source: Any, target: Any) -> None:
            done[0] += 1
            progress.console.print(escape(edge_line(done[0], total, outcome, source, target)))
            progress.update(task, total=max(total, done[0]), completed=done[0], stage="")

        def on_stage(stage: str, detail: str) -> None:
            text = f"{current['pair']}: {stage}" + (f" ({detail})" if detail else "")
            progress.update(task, stage=escape(text[:100]), refresh=True)  # drawn now: each stage is seen

        def watched(function: Callable[[Any], Any], items: list[Any]) -> Iterator[tuple[int, Any]]:
            what = "voxel and spacing" if function.__name__ == "scan_geometry" else "grid, normals, FPFH"
            count = [0]

            def one(item: Any) -> Any:
                names = getattr(item, "names", None)
                if names is not None:
                    current["pair"] = f"{names[0]} -> {names[1]}"
                else:  # the scans' own features, once each, before any pair
                    count[0] += 1
                    progress.update(task, stage=f"scan {count[0]}/{len(items)}: {what}", refresh=True)
                return function(item)

            return runner(one, items)

        with listening(on_stage):
            yield report, (watched if serial else runner)
