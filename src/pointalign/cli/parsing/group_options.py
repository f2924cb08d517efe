"""What the group's own options do: ``pointalign -q align ...`` (as rasterio's ``rio -q``), and the hint
that follows a usage error."""

from __future__ import annotations

import click


def pass_down(ctx: click.Context, verbose: int, quiet: bool) -> None:
    """Make the group's ``-v``/``-q`` the defaults of the command's own (``-q align`` = ``align -q``)."""
    session = ctx.obj
    if session is not None and hasattr(session, "verbose"):  # the error boundary reads them too
        session.verbose, session.quiet = verbose, quiet
    if not verbose and not quiet:
        return
    group = ctx.command
    assert isinstance(group, click.Group)
    defaults = dict(ctx.default_map or {})
    for name, command in group.commands.items():
        names = {p.name for p in command.params}
        own = dict(defaults.get(name) or {})
        if verbose and "verbose" in names:
            own["verbose"] = verbose
        if quiet and "quiet" in names:
            own["quiet"] = True
        defaults[name] = own
    ctx.default_map = defaults


def usage_hint(exc: click.UsageError, message: str) -> str:
    """click's "Try 'pointalign align --help' for help." for the command that was misused."""
    ctx = exc.ctx
    if ctx is None or ctx.command.get_help_option(ctx) is None:
        return ""
    option = max(ctx.command.get_help_option_names(ctx), key=len)
    return f"{'' if message.endswith(('.', '?', '!', ')')) else '.'} Try '{ctx.command_path} {option}' for help."
