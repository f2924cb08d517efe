"""ICP after the global step, coarse to fine: on the voxel grids, then on the full clouds."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..core.features import estimate_normals
from ..core.icp import IcpResult, icp
from ..core.transform import Transform
from .options import AlignOptions
from .voxels import Grids

_FINE_POINTS = 15_000  # ICP's last level runs on at most this many (evenly strided) source points


@dataclass(frozen=True)
class IcpPlan:
    """What both levels share: the step, the distances and the target grid's normals."""

    method: str  # "plane" or "point"
    model: str
    voxel: float
    first_distance: float
    final_distance: float
    coarse_normals: np.ndarray | None  # normals of the target grid, for point-to-plane


def icp_plan(options: AlignOptions, grids: Grids, voxel: float, diagonal: float) -> IcpPlan:
    method = options.icp_method_for(grids.clouds["source"].shape[1])
    first = options.icp_max_distance.resolve(diagonal) if options.icp_max_distance else 2.0 * voxel
    # The last distance: three point spacings, but not below half a voxel, where scans of uneven
    # density (LiDAR rings) would keep only their densest, flattest part.
    final = min(first, max(3.0 * grids.spacing, 0.5 * voxel, 1e-12))
    normals = estimate_normals(grids.get("target", voxel)[0], 2.0 * voxel, 30) if method == "plane" else None
    return IcpPlan(method, options.model, voxel, first, final, normals)


def coarse_icp(grids: Grids, start: Transform, plan: IcpPlan, options: AlignOptions) -> IcpResult:
    """ICP between the voxel grids, from ``start`` down to one voxel."""
    return icp(
        grids.get("source", plan.voxel)[0],
        grids.get("target", plan.voxel)[0],
        start,
        plan.first_distance,
        method=plan.method,
        target_normals=plan.coarse_normals,
        model=plan.model,
        up=options.up,
        iterations=options.icp_iterations,
        weighting=options.icp_weighting,
        final_distance=max(plan.voxel, plan.final_distance),
    )


def fine_icp(grids: Grids, coarse: IcpResult, plan: IcpPlan, options: AlignOptions, target_tree: cKDTree) -> IcpResult:
    """ICP of (a strided sample of) the full source on the full target, from the coarse result; the
    result carries both levels' iterations and history."""
    source, target = grids.clouds["source"], grids.clouds["target"]
    fine_source = source[:: max(1, -(-source.shape[0] // _FINE_POINTS))]
    # Each full-resolution target point takes the normal of its voxel: surfaces turn slowly over a voxel,
    # and a second normal estimate on the full cloud would cost more than the whole fine level.
    target_cell = grids.get("target", plan.voxel)[1]
    fine_normals = plan.coarse_normals[target_cell] if plan.coarse_normals is not None else None
    fine = icp(
        fine_source,
        target,
        coarse.transform,
        max(plan.voxel, plan.final_distance),
        method=plan.method,
        target_normals=fine_normals,
        target_tree=target_tree,
        model=plan.model,
        up=options.up,
        iterations=options.icp_iterations,
        weighting=options.icp_weighting,
        final_distance=plan.final_distance,
    )
    history = coarse.history + tuple(
        type(step)(step.iteration + coarse.iterations, step.max_distance, step.fitness, step.rmse)
        for step in fine.history
    )
    return IcpResult(
        fine.transform,
        coarse.iterations + fine.iterations,
        fine.converged,
        fine.max_distance,
        fine.fitness,
        fine.rmse,
        history,
        (coarse.iterations, fine.iterations),
    )
