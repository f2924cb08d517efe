"""Two clouds without correspondences: global registration on FPFH matches, then ICP; or ICP alone."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from ..core.icp import IcpResult
from ..core.nearest import nearest_distances
from ..core.ransac import RansacResult
from ..core.sampling import bounding_diagonal
from ..core.transform import Transform
from ..errors import DegenerateError, InputError, NotConvergedError
from .global_registration import MIN_FEATURE_POINTS, global_registration
from .options import DISTANCE_RANGE, AlignOptions
from .refine import coarse_icp, fine_icp, icp_plan
from .voxels import Grids, automatic_voxel


class SpanError(InputError):
    """The clouds reach further than a voxel grid can index: a stray point, usually a damaged file."""


@dataclass(frozen=True)
class Registration:
    """``transform`` maps the source into the target frame; ``ransac`` and ``icp`` are the steps' own
    results, whose transforms are between the centred (local) frames the steps ran in."""

    transform: Transform
    residuals: np.ndarray  # per source point: distance to the nearest target point
    inliers: np.ndarray  # per source point: within the inlier distance
    inlier_distance: float
    ransac: RansacResult | None
    icp: IcpResult | None
    detail: dict[str, Any] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()


def register(
    source: np.ndarray,
    target: np.ndarray,
    pairing: str,
    options: AlignOptions,
    *,
    init: Transform | None = None,
    threshold: float | None = None,
) -> Registration:
    """``pairing`` 'features' (global registration, then ICP) or 'nearest' (ICP from ``init``, else identity).

    ``options`` supplies the model, the RANSAC budget and the ICP settings; ``threshold`` (absolute) is
    the feature-match inlier distance, by default 1.5 voxels.
    """
    if pairing == "features" and min(source.shape[0], target.shape[0]) < MIN_FEATURE_POINTS:
        raise DegenerateError(
            f"too few points for registration without correspondences ({source.shape[0]} and {target.shape[0]}; "
            f"it needs at least {MIN_FEATURE_POINTS} in each cloud): give matched points (an id column or "
            "equal counts with --pairing index) or a starting transform with --pairing nearest --init"
        )
    # Work in local frames, each cloud shifted by a point near its centroid: UTM or ECEF coordinates
    # (1e6-1e7) would otherwise make the point-to-plane step (rotations about the origin) meaningless.
    source_origin, target_origin = _reference(source), _reference(target)
    source, target = source - source_origin, target - target_origin
    to_local = Transform(np.eye(source.shape[1]), -target_origin)
    from_local = Transform(np.eye(source.shape[1]), source_origin)
    if init is not None:
        init = to_local.compose(init.compose(from_local))
    target_tree = cKDTree(target)  # one tree of the full target: spacing, fine ICP, final residuals
    voxel, spacing = automatic_voxel(target, target_tree)
    auto_voxel = voxel
    diagonal = bounding_diagonal(target)
    if options.voxel is not None:
        voxel = options.voxel.resolve_within(diagonal, "--voxel")
    span = float(max(np.ptp(source, axis=0).max(), np.ptp(target, axis=0).max()))
    if span > DISTANCE_RANGE[1] * min(voxel, spacing):
        raise SpanError(
            f"the clouds span {span:.6g}, more than {DISTANCE_RANGE[1]:g} voxels of {min(voxel, spacing):.6g}: "
            "a stray point far from the others (a damaged file?)"
        )
    detail: dict[str, Any] = {"voxel": voxel, "spacing": spacing}
    grids = Grids(source, target, spacing)
    # The features' verification runs coarse ICP even under --no-icp: the plan serves both.
    plan = icp_plan(options, grids, voxel, diagonal) if options.icp or pairing == "features" else None
    robust = coarse = None
    if pairing == "features" and plan is not None:
        found = global_registration(source, grids, voxel, options, plan, threshold, auto_voxel)
        robust, coarse = found.ransac, found.coarse
        detail.update(found.detail)
        start = robust.transform
    else:
        start = init if init is not None else Transform.identity(source.shape[1])
    refined = None
    warnings: list[str] = []
    transform = start
    if options.icp and plan is not None:
        refined = fine_icp(grids, coarse or coarse_icp(grids, start, plan, options), plan, options, target_tree)
        transform = refined.transform
        if not refined.converged:
            message = f"ICP did not converge in {refined.iterations} iterations (raise --icp-iterations?)"
            if options.require_converged:
                raise NotConvergedError(message)
            warnings.append(message)
    inlier_distance = refined.max_distance if refined is not None else (threshold or 1.5 * voxel)
    distances = nearest_distances(target_tree, transform.apply(source), inlier_distance)
    in_global_frames = to_local.inverse().compose(transform.compose(from_local.inverse()))
    return Registration(
        in_global_frames,
        distances,
        distances <= inlier_distance,
        inlier_distance,
        robust,
        refined,
        detail,
        tuple(warnings),
    )


def _reference(points: np.ndarray) -> np.ndarray:
    """A point near the centroid (a strided sample's mean), so that local coordinates are small."""
    return points[:: max(1, points.shape[0] // 1024)].mean(axis=0)
