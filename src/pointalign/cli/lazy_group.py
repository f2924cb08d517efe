"""The command group's commands, each imported when it is asked for: ``align`` of two clouds does not pay
for importing ``register``, ``batch`` or ``demo`` (tempfile, pathlib, their readers and pipelines)."""

from __future__ import annotations

import importlib

import click

# command name: the module of pointalign.cli.commands that defines it (its decorator registers it on the group)
COMMANDS = {
    "align": "align_command",
    "apply": "apply_check_commands",
    "batch": "batch_command",
    "check": "apply_check_commands",
    "demo": "demo_command",
    "info": "info_command",
    "register": "register_command",
}


def import_commands(modules: list[str] | None = None) -> None:
    """Import the command modules (every one without ``modules``): their decorators register them on the group."""
    for module in sorted(set(COMMANDS.values())) if modules is None else modules:
        importlib.import_module(f"{__package__}.commands.{module}")


class LazyGroup(click.Group):
    """A click group that imports a command's module the first time the command is looked up; an unknown
    name imports them all, so that the error's suggestions and ``--help`` see every command."""

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name not in self.commands:
            import_commands([COMMANDS[cmd_name]] if cmd_name in COMMANDS else None)
        return super().get_command(ctx, cmd_name)

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(set(COMMANDS) | set(self.commands))
