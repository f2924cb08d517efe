"""The target the fine ICP level matches against: the full cloud, or a finer voxel grid of it when the cloud
is much denser than the fine level can use, so that the level's cost does not grow with the target's size."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...core.geometry.sampling import voxel_downsample
from ...core.registration.nearest import NearestTree

FINE_CELL = 1.0 / 6.0  # the fine grid's voxel, as a share of the final correspondence distance
MIN_MERGED = 4.0  # the grid replaces the cloud only when its cells hold at least this many points on average
SAMPLE = 1_000_000  # the grid is made from at most about this many (evenly strided) target points


@dataclass(frozen=True)
class FineTarget:
    """``points`` and ``tree`` are the full target's when no grid is used (``voxel`` None); ``normals`` is
    indexed like ``points`` (each point's or centroid's coarse-voxel normal), None for point-to-point."""

    points: np.ndarray
    tree: NearestTree
    normals: object
    voxel: float | None


def fine_target(
    target: np.ndarray,
    target_tree: NearestTree,
    coarse_cell: np.ndarray,
    coarse_normals: np.ndarray | None,
    final_distance: float,
) -> FineTarget:
    """The fine level's target for a final correspondence distance ``final_distance``.

    Cells a sixth of that distance wide are as fine as the level can resolve: a centroid stands for its points to
    a small fraction of the distance, and averages their noise. A grid is used only when it merges at least
    ``MIN_MERGED`` points per cell: scans as sparse as that (the bunny, the LiDAR pairs) keep the full cloud. A
    densified or very dense cloud (1M-10M points) gets a grid of at most ``SAMPLE / MIN_MERGED`` cells, so that a
    fine step costs the same whatever the target's size (15k queries and the step: 14 ms of CPU against the grid of
    a 1M- or a 3M-point target, 24 and 34 ms against the full targets). Each centroid takes the normal of the
    lowest-numbered coarse voxel among its points' (deterministic; its points lie within one or two coarse
    voxels, whose normals the fine level used for each full-resolution point before)."""
    n = target.shape[0]
    voxel = final_distance * FINE_CELL
    stride = max(1, -(-n // SAMPLE))
    if n < 2 * MIN_MERGED or voxel <= 0:
        return _full(target, target_tree, coarse_cell, coarse_normals)
    sample = target[::stride]
    centroids, cell = voxel_downsample(sample, voxel)
    if centroids.shape[0] * MIN_MERGED > sample.shape[0]:
        return _full(target, target_tree, coarse_cell, coarse_normals)
    normals = None
    if coarse_normals is not None:
        lowest = np.full(centroids.shape[0], np.iinfo(np.intp).max, dtype=np.intp)
        np.minimum.at(lowest, cell, coarse_cell[::stride].astype(np.intp))
        normals = coarse_normals[lowest]
    return FineTarget(centroids, NearestTree(centroids), normals, voxel)


def _full(
    target: np.ndarray, tree: NearestTree, coarse_cell: np.ndarray, coarse_normals: np.ndarray | None
) -> FineTarget:
    normals = _VoxelNormals(coarse_normals, coarse_cell) if coarse_normals is not None else None
    return FineTarget(target, tree, normals, None)


class _VoxelNormals:
    """Each full-resolution target point's normal is its voxel's (surfaces turn slowly over a voxel, and a second
    normal estimate on the full cloud would cost more than the whole fine level), looked up for the matched points only:
    gathering them for every target point would cost time and memory in proportion to the target."""

    def __init__(self, normals: np.ndarray, cell: np.ndarray) -> None:
        self.normals, self.cell = normals, cell

    def __getitem__(self, index: np.ndarray) -> np.ndarray:
        return self.normals[self.cell[index]]
