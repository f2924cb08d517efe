"""ICP after the global step, coarse to fine: on the voxel grids, then on (a sample of) the full source against
the full target or, when that is much denser than the fine level can use, a finer grid of it (fine_target)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...core.geometry.transform import Transform
from ...core.registration.icp import SHRINK, IcpResult, icp
from ...core.registration.nearest import NearestTree
from ..options import AlignOptions
from .fine_target import FineTarget, fine_target
from .voxels import Grids

FINE_POINTS = 15_000  # ICP's last level runs on at most this many (evenly strided) source points


@dataclass(frozen=True)
class IcpPlan:
    """What both levels share: the step, the distances and the target grid's normals."""

    method: str  # "plane" or "point"
    model: str
    voxel: float
    first_distance: float
    final_distance: float
    coarse_normals: np.ndarray | None  # normals of the target grid, for point-to-plane
    fine: dict[str, FineTarget] = field(default_factory=dict, compare=False, repr=False)  # made once, on first use


def icp_plan(
    options: AlignOptions, grids: Grids, voxel: float, diagonal: float, automatic: float | None = None
) -> IcpPlan:
    """The ICP levels' distances. ``automatic``: the target's automatic voxel (pipeline/clouds/voxels.py), which
    bounds the half voxel of the last distance when ``--voxel`` is coarser."""
    method = options.icp_method_for(grids.clouds["source"].shape[1])
    first = 2.0 * voxel
    if options.refinement.icp_max_distance:
        first = options.refinement.icp_max_distance.resolve_within(diagonal, "--icp-max-distance")
    # The last distance: three point spacings, but not below half a voxel, where scans of uneven
    # density (LiDAR rings) would keep only their densest, flattest part. The spacings are those a right pose's
    # residuals see (core.geometry.spacing.residual_spacing: across a ring LiDAR's rings), which the half voxel does not
    # follow: it shrinks with the cells a decimated scan leaves (every other point of the small_gicp pair: 0.10).
    # The half voxel is the automatic one's at most (a coarser --voxel does not widen it), which is itself no wider
    # than the scene's relief (voxels.relief_bound: on an airborne tile at 1 m, 11 m made a last distance of 5.7 m,
    # 0.095 degrees off).
    half = 0.5 * (voxel if automatic is None else min(voxel, automatic))
    final = min(first, max(3.0 * grids.residual_spacing, half, 1e-12))
    normals = grids.normals("target", voxel) if method == "plane" else None
    return IcpPlan(method, options.estimation.model, voxel, first, final, normals)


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
        up=options.estimation.up,
        iterations=options.refinement.icp_iterations,
        weighting=options.refinement.icp_weighting,
        final_distance=max(plan.voxel, plan.final_distance),
    )


def fine_icp(
    grids: Grids,
    coarse: IcpResult,
    plan: IcpPlan,
    options: AlignOptions,
    target_tree: NearestTree,
    points: int = FINE_POINTS,
) -> IcpResult:
    """ICP of (a strided sample of at most ``points`` of) the full source on the fine target (the full target, or
    its finer grid), from the coarse result; the result carries both levels' iterations and history."""
    source = grids.clouds["source"]
    fine_source = source[:: max(1, -(-source.shape[0] // points))]
    target = planned_fine_target(grids, plan, target_tree)
    # The coarse level settled at its last distance on the grids: the fine one starts a step tighter (on the
    # 1M-point LiDAR pair, the full clouds at the same distance first pulled the estimate from 8 mm to 11 cm
    # off, then back, in 12 extra steps).
    widest = max(plan.voxel, plan.final_distance)
    first = max(plan.final_distance, SHRINK * widest) if coarse.converged else widest
    fine = icp(
        fine_source,
        target.points,
        coarse.transform,
        first,
        method=plan.method,
        target_normals=target.normals,
        target_tree=target.tree,
        model=plan.model,
        up=options.estimation.up,
        iterations=options.refinement.icp_iterations,
        weighting=options.refinement.icp_weighting,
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


def planned_fine_target(grids: Grids, plan: IcpPlan, target_tree: NearestTree) -> FineTarget:
    """The fine level's target (pipeline.clouds.fine_target), made once per plan."""
    if "target" not in plan.fine:
        cell = grids.get("target", plan.voxel)[1]
        plan.fine["target"] = fine_target(
            grids.clouds["target"], target_tree, cell, plan.coarse_normals, plan.final_distance
        )
    return plan.fine["target"]
