"""How E57 inputs are read: each scan's pose applied (the file's frame) or kept (the scan's own frame)."""

from __future__ import annotations

from typing import Any

import click

from .options import stack


def _set(ctx: click.Context, param: click.Parameter, value: Any) -> Any:
    from ..io.e57 import set_e57_options

    state = ctx.meta.setdefault("pointalign.e57", {"pose": "apply", "scan": None})
    state[param.name or ""] = value
    set_e57_options(state["pose"], state["scan"])
    return value


e57_options = stack(
    click.option(
        "--e57-pose",
        "pose",
        type=click.Choice(["apply", "keep"]),
        default="apply",
        show_default=True,
        expose_value=False,
        callback=_set,
        help="E57 input: apply each scan's pose (points in the file's common frame, all scans merged) or keep "
        "the scan's own frame (one scan: see --e57-scan; written back with its pose).",
    ),
    click.option(
        "--e57-scan",
        "scan",
        type=click.IntRange(min=1),
        expose_value=False,
        callback=_set,
        help="E57 input: read only scan N (1-based) instead of every scan.",
    ),
)
