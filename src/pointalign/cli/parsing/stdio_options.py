"""``-`` on the command line: standard input for one input, standard output for one output.

Every command accepts ``-`` where it reads a file (a cloud, a pairs table, a transform, a manifest) and
where it writes one; ``--format`` names the format of ``-`` when it cannot be sniffed (binary formats and
PCD are recognised by their first bytes, anything else is read as delimited text) or, for an output, when
it should differ from the input's. An output on standard output replaces what the command prints there
by default (the matrix), and cannot share it with ``--json``."""

from __future__ import annotations

from collections.abc import Iterable

import click

STDIO = "-"

format_option = click.option(
    "--format",
    "stdio_format",
    metavar="EXT",
    help="Format of '-': ply, pcd, las, laz, e57, npy, csv, xyz, pts, txt, obj, stl... Standard input in a format "
    "with a signature (PLY, PCD, LAS, E57, NPY, GLB, OFF) is recognised whatever this says; other input is read "
    "as this text format (default: delimited text). An output '-' is written in this format, else the input's. "
    "Two trajectory files: tum, kitti or euroc (default: sniffed).",
)


def check_stdio(inputs: Iterable[str | None], outputs: dict[str, str | None], stdout_taken: str | None) -> bool:
    """Refuse two inputs from standard input, two outputs to standard output, or an output ``-`` when
    ``stdout_taken`` (``--json``) already prints there. True when an output goes to standard output."""
    read = [p for p in inputs if p == STDIO]
    if len(read) > 1:
        raise click.UsageError("only one input can be '-' (standard input)")
    written = [option for option, path in outputs.items() if path == STDIO]
    if len(written) > 1:
        raise click.UsageError(f"only one output can be '-' (standard output): {' and '.join(written)} both are")
    if written and stdout_taken:
        raise click.UsageError(f"{stdout_taken} and {written[0]} - both want standard output: choose one")
    return bool(written)


def set_stdin_format(fmt: str | None) -> None:
    from ...io.stdio import set_stdin_format as set_format

    set_format(_checked(fmt))


def _checked(fmt: str | None) -> str | None:
    if fmt is None:
        return None
    from ...io.clouds.formats import CLOUD_EXTENSIONS

    known = (*CLOUD_EXTENSIONS, "json")
    ext = fmt.lower().lstrip(".")
    if ext not in known:
        raise click.BadParameter(f"unknown format {fmt!r} (use one of {', '.join(known)})", param_hint="'--format'")
    return ext


def named(path: str, fmt: str | None, fallback_input: str | None = None, default: str = "txt") -> str:
    """A name whose extension is the output's format: ``path`` itself, or for ``-`` one built from
    ``--format``, else the input's format, else ``default``."""
    if path != STDIO:
        return path
    ext = _checked(fmt)
    if ext is None and fallback_input is not None:
        from ...io.files import extension

        ext = extension(fallback_input) or None
    return f"<stdout>.{ext or default}"
