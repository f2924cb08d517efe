"""What every alignment of points shares, whatever its inputs: the transforms its options name, read before
any work (a wrong path fails first), and the end: gates against the limits, the timing, the one result."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.geometry.transform import Transform
from ..core.statistics.metrics import ResidualStats
from ..errors import InputError
from .gates import Gate, GateLimits, evaluate_gates
from .options import AlignOptions
from .result import AlignResult


@dataclass(frozen=True)
class Start:
    """The clock, and the transforms the options name (``--init``, ``--expect``) with their notes."""

    started: float
    init: Transform | None = None
    expected: Transform | None = None
    notes: tuple[str, ...] = ()


def begin(opts: AlignOptions) -> Start:
    started = time.perf_counter()
    if not (opts.refinement.init or opts.gates.expect):
        return Start(started)
    from ..io.transforms import read_transform_noted

    init, init_note = read_transform_noted(opts.refinement.init) if opts.refinement.init else (None, None)
    expected, expect_note = read_transform_noted(opts.gates.expect) if opts.gates.expect else (None, None)
    return Start(started, init, expected, tuple(note for note in (init_note, expect_note) if note))


def gates_of(
    opts: AlignOptions,
    start: Start,
    stats: ResidualStats,
    inliers: np.ndarray,
    diagonal: float,
    transform: Transform,
) -> tuple[Gate, ...]:
    """The CI gates of ``opts`` on a finished estimate (``--expect`` of the wrong dimension is refused)."""
    limits = GateLimits(
        opts.gates.max_rmse,
        opts.gates.max_p95,
        opts.gates.min_inlier_ratio,
        start.expected,
        opts.gates.max_rotation_error,
        opts.gates.max_translation_error,
    )
    if limits.expect is not None and limits.expect.dimension != transform.dimension:
        raise InputError(
            f"{opts.gates.expect}: a {limits.expect.dimension}-D transform, the data are {transform.dimension}-D"
        )
    return evaluate_gates(limits, stats, inliers, diagonal, transform)


def timing_of(start: Start, read_done: float, estimated: float) -> dict[str, float]:
    return {
        "read": read_done - start.started,
        "estimate": estimated - read_done,
        "total": time.perf_counter() - start.started,
    }


def points_result(opts: AlignOptions, start: Start, warnings: tuple[str, ...], **fields: Any) -> AlignResult:
    """The result of an alignment of points (pairs or clouds): the options' own fields filled in once."""
    from ..io.clouds.survey_formats.las_crs import different_crs_warning

    crs = different_crs_warning(fields.get("inputs", ()))
    return AlignResult(
        model=opts.estimation.model,
        method=opts.estimation.method,
        warnings=(*start.notes, *((crs,) if crs else ()), *warnings),
        up=opts.estimation.up if opts.estimation.model in ("yaw", "yaw-similarity", "planar") else None,
        helmert_convention=opts.survey.helmert_convention,
        **fields,
    )
