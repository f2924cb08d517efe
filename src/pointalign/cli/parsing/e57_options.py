"""How E57 inputs are read: each scan's pose applied (the file's frame) or kept (the scan's own frame)."""

from __future__ import annotations

import sys
from typing import Any

import click

from .options import stack

# io.clouds.survey_formats.e57.set_e57_options's defaults, which every run starts from
_DEFAULTS = {"pose": "apply", "scan": None}


def _set(ctx: click.Context, param: click.Parameter, value: Any) -> Any:
    state = ctx.meta.setdefault("pointalign.e57", dict(_DEFAULTS))
    state[param.name or ""] = value
    # the defaults on a reader not yet imported need no call: it starts from them (and a run without E57
    # files does not import it, nor tempfile)
    if state != _DEFAULTS or "pointalign.io.clouds.survey_formats.e57" in sys.modules:
        from ...io.clouds.survey_formats.e57 import set_e57_options

        set_e57_options(state["pose"], state["scan"])
    return value


e57_options = stack(
    click.option(
        "--e57-pose",
        "pose",
        type=click.Choice(["apply", "keep"], case_sensitive=False),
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
