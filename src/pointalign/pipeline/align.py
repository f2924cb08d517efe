"""The ``align`` use case's one dispatch: what the inputs are, told in one place, and the use case that
takes each kind. Nothing below calls back up here.

=========  =================================================  ================================================
kind       the inputs                                         taken by
=========  =================================================  ================================================
images     two grey images                                    phase.images.align_images
streams    two clouds larger than ``--memory-budget``         out_of_core.registration.align_out_of_core
pairs      one file (or (N, 2d) array) of matched pairs       pairs.align_pairs.align_pairs
clouds     two point files, arrays or clouds: paired by id    pairs.align_pairs (rows) or
           or index, or registered without pairs              clouds.align_clouds.align_clouds (registration)
=========  =================================================  ================================================

Trajectories (TUM, KITTI, EuRoC) take other options and give another document: the CLI hands them to
``trajectories.evaluation.align_trajectories``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from ..errors import InputError
from ..io.clouds.cloud import Cloud
from ..io.files import InputInfo
from ..progress import report
from .alignment import Start, begin
from .options import REGISTRATIONS, AlignOptions, Distance
from .result import AlignResult


def align(source: Any, target: Any = None, options: AlignOptions | None = None, **kwargs: Any) -> AlignResult:
    """Estimate the transform that maps ``source`` onto ``target``.

    ``source`` alone is a correspondence file (or an (N, 2d) array); with ``target`` both are point
    or cloud files (or (N, d) arrays or Clouds), paired by id or index, or registered without
    correspondences (features, nearest). Options are an AlignOptions or its fields as keywords.
    BLAS runs on one thread here so that results are the same bytes whatever the thread count.
    """
    opts = options if options is not None else AlignOptions(**_coerce(kwargs))
    start = begin(opts)  # the transforms the options name are read first: a wrong path fails before any work
    for kind in INPUT_KINDS:
        claimed = kind.claims(source, target, opts)
        if claimed is not None:
            return kind.run(claimed, opts, start)
    raise AssertionError("the clouds kind claims every pair of inputs")  # pragma: no cover


@dataclass(frozen=True)
class InputKind:
    name: str
    claims: Callable[[Any, Any, AlignOptions], Any]  # what the use case needs of the inputs, or None
    run: Callable[[Any, AlignOptions, Start], AlignResult]


def _claims_images(source: Any, target: Any, opts: AlignOptions) -> tuple[str, str] | None:
    if target is None:  # one file of pairs: neither the image nor the cloud readers are imported
        return None
    from ..io.image import is_image

    return (str(source), str(target)) if is_image(source) and is_image(target) else None


def _run_images(paths: tuple[str, str], opts: AlignOptions, start: Start) -> AlignResult:
    from .phase.images import align_images

    return align_images(*paths, opts, start.started)


def _claims_streams(source: Any, target: Any, opts: AlignOptions) -> Any:
    if target is None:
        return None
    from .out_of_core.registration import out_of_core_streams

    return out_of_core_streams(source, target, opts)


def _run_streams(streams: Any, opts: AlignOptions, start: Start) -> AlignResult:
    from .out_of_core.registration import align_out_of_core

    with threadpool_limits(limits=1, user_api="blas"):
        return align_out_of_core(*streams, opts)  # type: ignore[no-any-return]


def _claims_pairs(source: Any, target: Any, opts: AlignOptions) -> Any:
    return (source,) if target is None else None


def _run_pairs(claimed: tuple[Any], opts: AlignOptions, start: Start) -> AlignResult:
    from .pairs.align_pairs import align_pairs, read_pairs_input

    (source,) = claimed
    with threadpool_limits(limits=1, user_api="blas"):
        report("reading", str(source) if _is_path(source) else "pairs")
        return align_pairs(read_pairs_input(source, opts), opts, start)


def _claims_clouds(source: Any, target: Any, opts: AlignOptions) -> Any:
    return [source, target]


def _run_clouds(inputs: list[Any], opts: AlignOptions, start: Start) -> AlignResult:
    """Two point sets: rows paired by id or index go to the pairs, the rest are registered as clouds."""
    from .pairs.pairing import pair_points, pairing_rule

    both_paths = all(_is_path(value) for value in inputs)
    with threadpool_limits(limits=1, user_api="blas"):
        clouds = []
        for value, name in zip(inputs, ("source", "target"), strict=True):
            report("reading", str(value) if _is_path(value) else name)
            clouds.append(_as_cloud(value, name, opts.estimation.nan))
        inputs.clear()
        choice = pairing_rule(opts.estimation.pairing, clouds[0], clouds[1], opts.estimation.model)
        if choice.pairing in REGISTRATIONS:
            from .clouds.align_clouds import align_clouds

            # Read here from paths: nobody else holds the points, so they may be held narrow.
            return align_clouds(clouds, choice.pairing, choice.rule, opts, start, hold=both_paths)
        from .pairs.align_pairs import align_pairs, paired_clouds

        src, dst = clouds
        paired = pair_points(choice.pairing, src, dst)
        return align_pairs(paired_clouds(paired, src, dst, choice.rule), opts, start)


INPUT_KINDS = (  # the first kind that claims the inputs takes them
    InputKind("images", _claims_images, _run_images),
    InputKind("streams", _claims_streams, _run_streams),
    InputKind("pairs", _claims_pairs, _run_pairs),
    InputKind("clouds", _claims_clouds, _run_clouds),
)


def _is_path(value: Any) -> bool:
    return isinstance(value, (str, bytes)) or hasattr(value, "__fspath__")


def _as_cloud(value: Any, name: str, nan: str) -> Cloud:
    from ..io.clouds.formats import read_cloud

    if isinstance(value, Cloud):
        return value
    if _is_path(value):
        return read_cloud(str(value), nan)
    points = np.asarray(value, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] not in (2, 3):
        raise InputError(f"{name} points must be an (N, 2) or (N, 3) array, got shape {points.shape}")
    return Cloud(points, info=InputInfo(f"<{name} array>", "array", int(points.shape[0]), ""))


def _coerce(kwargs: dict[str, Any]) -> dict[str, Any]:
    """Accept plain values for the distance options in the library API (``threshold="1%"``)."""
    out = dict(kwargs)
    for key in ("threshold", "max_rmse", "max_p95", "voxel", "icp_max_distance", "max_translation_error", "phase_cell"):
        if out.get(key) is not None:
            out[key] = Distance.parse(out[key], key)
    if isinstance(out.get("columns"), str):
        out["columns"] = tuple(c for c in out["columns"].split(",") if c)
    elif isinstance(out.get("columns"), Sequence):
        out["columns"] = tuple(out["columns"])
    if "threshold" in out and "ransac" not in out and out.get("pairing") not in REGISTRATIONS:
        out["ransac"] = True
    return out
