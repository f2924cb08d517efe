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
from ..errors import DegenerateError, NotConvergedError
from ..progress import report
from .global_registration import MIN_FEATURE_POINTS, global_registration
from .options import AlignOptions
from .phase_registration import phase_registration
from .refine import coarse_icp, fine_icp, icp_plan
from .voxels import Grids, automatic_voxel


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
    """``pairing`` 'features' (global registration, then ICP), 'phase' (phase correlation, then ICP) or
    'nearest' (ICP from ``init``, else identity).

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
    report("preparing", "k-d tree, point spacing, voxel grids")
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
        voxel = options.voxel.resolve(diagonal)
    detail: dict[str, Any] = {"voxel": voxel, "spacing": spacing}
    grids = Grids(source, target, spacing)
    # The features' verification runs coarse ICP even under --no-icp: the plan serves both.
    plan = icp_plan(options, grids, voxel, diagonal) if options.icp or pairing in ("features", "phase") else None
    robust = coarse = None
    if pairing == "features" and plan is not None:
        found = global_registration(source, grids, voxel, options, plan, threshold, auto_voxel)
        robust, coarse = found.ransac, found.coarse
        detail.update(found.detail)
        start = robust.transform
    elif pairing == "phase" and plan is not None:
        cell = options.phase_cell.resolve(diagonal) if options.phase_cell is not None else None
        phased = phase_registration(grids, options, plan, cell, options.up, target_tree)
        coarse, start = phased.coarse, phased.start
        detail.update(phased.detail)
    else:
        start = init if init is not None else Transform.identity(source.shape[1])
    refined = None
    warnings: list[str] = []
    transform = start
    if options.icp and plan is not None:
        if coarse is None:
            report("ICP level 1/2", "coarse, on the voxel grids")
            coarse = coarse_icp(grids, start, plan, options)
        report("ICP level 2/2", "fine, on the full clouds")
        refined = fine_icp(grids, coarse, plan, options, target_tree)
        transform = refined.transform
        if not refined.converged:
            message = f"ICP did not converge in {refined.iterations} iterations (raise --icp-iterations?)"
            if options.require_converged:
                raise NotConvergedError(message)
            warnings.append(message)
    inlier_distance = refined.max_distance if refined is not None else (threshold or 1.5 * voxel)
    report("residuals", "each source point to its nearest target point")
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
