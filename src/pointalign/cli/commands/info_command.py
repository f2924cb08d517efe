"""``pointalign info``: what a file holds."""

from __future__ import annotations

import json

import click

from ..main import Session, cli
from ..parsing.e57_options import e57_options
from ..parsing.options import json_option, nan_option, verbosity_options
from ..parsing.stdio_options import format_option, set_stdin_format


@cli.command(
    "info",
    epilog="\b\nExamples:\n  pointalign info pairs.csv\n  pointalign info scan.ply\n  pointalign info scan.las --json",
    short_help="Points, dimension, bounds, spacing, attributes and format of a file.",
)
@click.argument("file", type=click.Path(dir_okay=False))
@nan_option
@format_option
@e57_options
@json_option
@verbosity_options
@click.pass_obj
def info_command(
    session: Session, file: str, nan: str, stdio_format: str | None, as_json: bool, verbose: int, quiet: bool
) -> None:
    """Describe FILE: a correspondence file (pairs), a cloud (any format align reads), a trajectory or an image."""
    session.json, session.verbose, session.quiet = as_json, verbose, quiet
    from ...pipeline.info import describe

    set_stdin_format(stdio_format)
    description = describe(file, nan)
    if as_json:
        click.echo(json.dumps(description, indent=2))
        return
    from rich.markup import escape
    from rich.table import Table

    table = Table(show_header=False, box=None, padding=(0, 2), title=escape(file), title_justify="left")
    table.add_column(style="bold cyan")
    table.add_column()
    for key, value in description.items():
        if key == "path":
            continue
        table.add_row(key.replace("_", " "), escape(_text(value)))
    from ..rendering.console import print_renderables

    print_renderables(table, err=False)


def _text(value: object) -> str:
    if isinstance(value, list) and value and isinstance(value[0], dict) and "name" in value[0]:
        return ", ".join(
            v["name"]
            + (f" ({v['dtype']})" if "dtype" in v else "")
            + (f" ({v['points']} points)" if "points" in v else "")
            for v in value
        )
    if isinstance(value, dict):
        return "; ".join(_entry(k, v) for k, v in value.items())
    if isinstance(value, list):
        return "(" + ", ".join(_text(v) for v in value) + ")" if value else "none"
    if isinstance(value, bool):  # a reader's words, not Python's True
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.10g}"
    return "n/a" if value is None else str(value)


_UNITS = {"_s": "s", "_hz": "Hz", "_m": "m"}


def _entry(key: str, value: object) -> str:
    """``duration_s: 9.97`` as ``duration 9.97 s``: the document's key in words, its unit after the value."""
    for suffix, unit in _UNITS.items():
        if key.endswith(suffix):
            return f"{key[: -len(suffix)].replace('_', ' ')} {_text(value)} {unit}"
    return f"{key.replace('_', ' ')} {_text(value)}"
