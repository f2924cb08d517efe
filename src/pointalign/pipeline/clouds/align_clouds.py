"""``align`` of two clouds without correspondences (``--pairing features``, ``nearest``, ``phase``): the
registration and its verification, the residuals of every source point, the gates."""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np

from ...core.estimators.conditioning import Conditioning, measure, require_well_posed
from ...core.geometry.moments import weighted_moments
from ...core.geometry.sampling import bounding_diagonal
from ...core.statistics.metrics import residual_stats
from ...errors import InputError
from ...io.clouds.cloud import Cloud
from ...io.files import InputInfo
from ...progress import report
from ..alignment import Start, gates_of, points_result, timing_of
from ..options import AlignOptions
from ..result import AlignResult, IcpInfo, RansacInfo
from .held_clouds import HeldPair


def align_clouds(
    clouds: list[Cloud], pairing: str, rule: str, opts: AlignOptions, start: Start, hold: bool = False
) -> AlignResult:
    """Register the source onto the target (``clouds``, which this empties) by ``pairing``, chosen by ``rule``.
    With ``hold`` (the clouds were read from paths for this call: nobody else holds them) big float32 clouds
    are held narrow while they register, and this is the only reference to them."""
    src, dst = clouds
    clouds.clear()
    read_done = time.perf_counter()
    report("estimating", pairing)
    if opts.survey.sigma is not None or opts.survey.require_global_test:
        raise InputError(
            f"--sigma and --require-global-test test matched pairs; --pairing {pairing} registers clouds "
            "without pairs (give matched points: an id column, or --pairing index)"
        )
    if opts.survey.robust is not None:
        raise InputError("--robust snooping tests matched pairs; clouds registered without pairs have none")
    inputs, dropped = (src.info, dst.info), src.dropped + dst.dropped
    notes = (*src.extras.get("notes", ()), *dst.extras.get("notes", ()))  # what the readers had to say
    x: np.ndarray | None = src.points
    y: np.ndarray | None = dst.points
    assert x is not None and y is not None
    diagonal = bounding_diagonal(y)
    if x.shape[1] != y.shape[1]:  # name the files: which one is not what the user thinks
        a, b = inputs
        raise InputError(f"the clouds' dimensions differ: {a.path} is {x.shape[1]}-D, {b.path} {y.shape[1]}-D")
    if opts.estimation.model not in ("similarity", "yaw-similarity"):
        refuse_other_units(x, y, diagonal, inputs)
    from .registration import SpanError

    viewed = _with_viewpoints(opts, inputs)
    cloud: Cloud | None = src
    held = None
    if hold:
        held = HeldPair(src, dst)  # big float32 clouds held narrow (pipeline/clouds/held_clouds.py)
        x = y = cloud = None
        del src, dst
    try:
        registered = _register(x, y, pairing, viewed, diagonal, start.init, held)
    except SpanError as exc:
        a, b = inputs
        raise InputError(f"{a.path}, {b.path}: {exc}") from None
    transform, residuals, inliers, threshold, conditioning, ransac_info, icp_info, detail, warnings = registered[:9]
    verification = registered[9]
    stats = residual_stats(residuals if inliers.all() else residuals[inliers])
    estimated = time.perf_counter()
    gates = gates_of(opts, start, stats, inliers, diagonal, transform)
    timing = timing_of(start, read_done, estimated)
    if verification is not None:
        timing["verification"] = verification.seconds  # part of "estimate"
    if held is not None:  # given back last: the residual statistics' copies came and went without them
        src, dst = held.clouds()
        x, y, cloud = src.points, dst.points, src
        del held
    return points_result(
        opts,
        start,
        (*notes, *warnings),
        transform=transform,
        pairing=pairing,
        residuals=residuals,
        inlier_mask=inliers,
        stats=stats,
        inlier_threshold=threshold,
        conditioning=conditioning,
        inputs=inputs,
        timing=timing,
        ransac=ransac_info,
        gates=gates,
        pairing_detail=detail,
        dropped_rows=dropped,
        ids=None,
        icp=icp_info,
        source_cloud=cloud,
        source_points=x,
        target_points=y,
        pairing_rule=rule,
        verification=verification,
    )


# Clouds whose sizes and point spacings both differ this much are in different units (mm and m: 1000x, cm and
# m: 100x): a scan and the map it lies in differ in size, not in the spacing of their points.
OTHER_UNITS = 50.0


def refuse_other_units(source: np.ndarray, target: np.ndarray, diagonal: float, inputs: tuple[InputInfo, ...]) -> None:
    """InputError when the clouds look like one scene in two units: no rigid pose can relate them."""
    size = bounding_diagonal(source)
    if not (size > 0 and diagonal > 0) or max(size / diagonal, diagonal / size) < OTHER_UNITS:
        return
    from ...core.geometry.spacing import median_spacing

    spacing = (median_spacing(source, sample=2000), median_spacing(target, sample=2000))
    if not (spacing[0] > 0 and spacing[1] > 0):
        return
    ratio, spaced = size / diagonal, spacing[0] / spacing[1]
    if min(ratio, spaced) >= OTHER_UNITS or max(ratio, spaced) <= 1.0 / OTHER_UNITS:
        a, b = inputs
        raise InputError(
            f"{a.path}, {b.path}: the clouds' point spacings differ {max(spaced, 1 / spaced):.0f}x ({spacing[0]:.3g} "
            f"and {spacing[1]:.3g}) and their sizes {max(ratio, 1 / ratio):.0f}x ({size:.4g} and {diagonal:.4g}): "
            "different units? rescale one (pointalign apply with a scale matrix) or use --model similarity"
        )


def cloud_conditioning(source: np.ndarray, target: np.ndarray, model: str) -> Conditioning:
    """Conditioning of the clouds themselves (there are no pairs): equal-size strided samples. A cloud on
    a line, or one point repeated, is refused: no registration can fix the rotation about that line."""
    n = min(source.shape[0], target.shape[0])
    a = source[np.linspace(0, source.shape[0] - 1, n).astype(int)] if source.shape[0] > n else source
    b = target[np.linspace(0, target.shape[0] - 1, n).astype(int)] if target.shape[0] > n else target
    moments = weighted_moments(a, b, None)
    conditioning = measure(moments)
    require_well_posed(model, moments, conditioning)
    return conditioning


def _register(
    x: np.ndarray | None,
    y: np.ndarray | None,
    pairing: str,
    opts: AlignOptions,
    diagonal: float,
    init: Any,
    held: HeldPair | None = None,
) -> tuple[Any, ...]:
    """Registration without correspondences, and what the result needs from it. With ``held`` (x and y None)
    the points are the held clouds', handed to the registration as its only reference to them."""
    from .registration import register  # scipy.spatial: 0.2 s that pairs never pay

    if held is not None:
        x, y = held.source.points, held.target.points
    assert x is not None and y is not None
    if x.shape[1] != y.shape[1]:
        raise InputError(f"the clouds' dimensions differ: {x.shape[1]}-D source, {y.shape[1]}-D target")
    if init is not None and init.dimension != x.shape[1]:
        raise InputError(
            f"--init {opts.refinement.init} is a {init.dimension}-D transform and the clouds are {x.shape[1]}-D"
        )
    if pairing == "features" and x.shape[1] != 3:
        raise InputError(
            f"registration without correspondences (--pairing features) needs 3-D clouds; for {x.shape[1]}-D "
            "scans use --pairing phase (phase correlation), --pairing nearest (point-to-point ICP) from --init, "
            "or matched points"
        )
    conditioning = cloud_conditioning(x, y, opts.estimation.model)
    threshold = (
        opts.consensus.threshold.resolve_within(diagonal, "--threshold")
        if opts.consensus.threshold is not None
        else None
    )
    dimension = x.shape[1]
    if held is None:
        reg = register(x, y, pairing, opts, init=init, threshold=threshold)
    else:  # the arguments are register's only references: the points go once it has its local copies
        del x, y
        reg = register(held.source.take(), held.target.take(), pairing, opts, init=init, threshold=threshold)
    ransac_info = RansacInfo.from_result(reg.ransac, opts.consensus.max_iterations) if reg.ransac is not None else None
    method = opts.icp_method_for(dimension)
    icp_info = IcpInfo.from_result(reg.icp, method) if reg.icp is not None else None
    return (
        reg.transform,
        reg.residuals,
        reg.inliers,
        reg.inlier_distance,
        conditioning,
        ransac_info,
        icp_info,
        reg.detail,
        reg.warnings,
        reg.verification,
    )


def _with_viewpoints(options: AlignOptions, inputs: tuple[InputInfo, ...]) -> AlignOptions:
    """The scanners' positions for the verification: the options', else the files' (PCD VIEWPOINT)."""
    from ...io.clouds.viewpoints import pcd_viewpoint

    source = options.verification.source_viewpoint or pcd_viewpoint(inputs[0].path)
    target = options.verification.target_viewpoint or pcd_viewpoint(inputs[1].path)
    return replace(options, source_viewpoint=source, target_viewpoint=target)
