"""``--help`` in sections: a command's options listed under the concern they belong to (estimation, RANSAC,
ICP, gates, outputs ...), as rich-click and click-option-group do, with click's own formatter. An option no
section names is listed under "Other options", so a new option is never hidden."""

from __future__ import annotations

from collections.abc import Sequence

import click


class SectionedCommand(click.Command):
    """A click command whose ``sections`` ((title, parameter names), ...) order its help."""

    def __init__(self, *args: object, sections: Sequence[tuple[str, Sequence[str]]] = (), **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.sections = tuple((title, tuple(names)) for title, names in sections)

    def format_options(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        records = {}
        help_option = self.get_help_option(ctx)
        for param in self.get_params(ctx):
            record = param.get_help_record(ctx) if isinstance(param, click.Option) else None
            if record is not None:
                records["help" if param is help_option else param.name] = record
        listed: set[str | None] = set()
        for title, names in self.sections:
            rows = [records[name] for name in names if name in records]
            listed.update(names)
            if rows:
                with formatter.section(title):
                    formatter.write_dl(rows)
        rest = [record for name, record in records.items() if name not in listed]
        if rest:
            with formatter.section("Other options"):
                formatter.write_dl(rest)
