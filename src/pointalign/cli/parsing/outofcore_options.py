"""``--out-of-core``, ``--memory-budget`` and ``--chunk-points``: clouds larger than memory (docs/out_of_core.md)."""

from __future__ import annotations

from typing import Any

import click

from .options import stack


class ByteSize(click.ParamType):
    """A number of bytes: ``4G``, ``500M``, ``2.5GB``, ``1048576`` (K, M, G, T are powers of 1024)."""

    name = "size"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        from ...errors import InputError
        from ...pipeline.out_of_core.registration import parse_size

        try:
            return parse_size(value)
        except InputError as exc:
            self.fail(str(exc).split(": ", 1)[-1], param, ctx)


out_of_core_options = stack(
    click.option(
        "--out-of-core",
        type=click.Choice(["auto", "always", "never"], case_sensitive=False),
        default="auto",
        show_default=True,
        help="Clouds larger than memory: read LAS/LAZ/COPC, binary PLY and binary PCD in chunks, voxelised while "
        "read (auto: when the in-memory estimate exceeds --memory-budget).",
    ),
    click.option(
        "--memory-budget",
        type=ByteSize(),
        default=None,
        help="Memory the clouds may take (4G by default): it decides --out-of-core auto and bounds the points "
        "kept out of core (one per KB of budget per cloud).",
    ),
    click.option(
        "--chunk-points",
        type=click.IntRange(min=1),
        default=1_000_000,
        show_default=True,
        help="Out of core: points read (and written) per chunk.",
    ),
)
