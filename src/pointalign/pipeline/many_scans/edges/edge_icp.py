"""The last ICP of a ``register`` edge: point-to-plane on the full clouds, mutually nearest pairs only.

Why: where two scans overlap only in part, the source points past the edge of the target's surface pair with
the points of that edge, up to the correspondence distance away, and pull the pose sideways (Turk & Levoy
1994, and Rusinkiewicz & Levoy 2001, section 3.4, rejecting pairs: pairs on a mesh boundary bias the transform
when the overlap is incomplete). The two-cloud pipeline keeps those pairs; the dragon's pairs 72 -> 0 and 96
-> 48, which share 30 % of their surface, end 0.49 and 0.42 degrees from the .conf's pose with them and 0.27
and 0.26 with mutual pairs (docs/register.md), and the pose graph adds them up. Keeping only mutually nearest
pairs drops them without telling the boundary apart (a range grid is not always there, and a LiDAR sweep has
no clean one): a target point on the edge has its own nearest source point, and that is not the one past the
edge. The pose then no longer depends on the correspondence distance (on the dragon's far end, at 1.0 and 1.85
mm: 0.04 mm apart; with every nearest pair, at 0.7-1.85 mm: 0.6 mm apart).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ....core.geometry.transform import Transform
from ....core.registration.icp import icp
from ....core.registration.nearest import NearestTree
from ..graph.pose_graph import Edge

POINTS = 100_000  # at most this many (evenly strided) source points; a scan of the bunny has 40,000
_NORMAL_NEIGHBOURS = 30  # as the pipeline's normals (pipeline/clouds/voxels.py NORMALS), within the ICP distance


@dataclass(frozen=True)
class EdgeIcp:
    transform: np.ndarray  # 4x4, source into target
    converged: bool
    iterations: int
    moved_deg: float  # how far it moved the pose it started from
    moved_translation: float
    fitness: float  # source points (of the strided sample) within the distance of the target, at the end
    rmse: float  # of those points' distances

    def summary(self) -> dict[str, float | int | bool]:  # edges[].last_icp of the result document
        return {
            "moved_deg": self.moved_deg,
            "moved_translation": self.moved_translation,
            "iterations": self.iterations,
            "converged": self.converged,
        }


class _LazyNormals:
    """Full-resolution normals of the target's points, computed for the matched points only (each once):
    the covariance of the target's points within ``radius`` (at most 30) around each."""

    def __init__(self, target: np.ndarray, tree: NearestTree, radius: float) -> None:
        self.target, self.tree, self.radius = target, tree, radius
        self.normals = np.zeros_like(target)
        self.known = np.zeros(target.shape[0], dtype=bool)

    def __getitem__(self, index: np.ndarray) -> np.ndarray:
        missing = np.unique(index[~self.known[index]])
        if missing.size:
            distances, neighbours = self.tree.neighbourhoods(self.target[missing], _NORMAL_NEIGHBOURS, self.radius)
            valid = np.isfinite(distances)
            safe = np.where(valid, neighbours, 0)
            count = np.maximum(valid.sum(axis=1), 1)
            points = self.target[safe] * valid[..., None]
            mean = points.sum(axis=1) / count[:, None]
            centred = (self.target[safe] - mean[:, None, :]) * valid[..., None]
            _, vectors = np.linalg.eigh(np.einsum("nki,nkj->nij", centred, centred))
            normal = vectors[:, :, 0]
            # Fewer than three neighbours: no plane, and the pair adds nothing to the step.
            normal[valid.sum(axis=1) < 3] = 0.0
            self.normals[missing] = normal
            self.known[missing] = True
        return self.normals[index]


def edge_icp(
    source: np.ndarray,
    target: np.ndarray,
    transform: np.ndarray,
    distance: float,
    *,
    iterations: int = 100,
    weighting: str = "tukey",
    shared: dict[Any, Any] | None = None,
) -> EdgeIcp:
    """Point-to-plane ICP of ``source`` on ``target`` from ``transform`` at the correspondence
    ``distance`` (the edge's final one), over mutually nearest pairs, with the target's full-resolution
    normals. Local frames (each cloud shifted to its mean) keep the linearised rotation well conditioned.
    ``shared``: a dict kept with the target scan (its ScanFeatures), where the target's tree and the normals
    computed so far at ``distance`` stay for its next edge; each normal is its own points' (the same bytes)."""
    sample = source[:: max(1, -(-source.shape[0] // POINTS))]
    source_origin, target_origin = sample.mean(axis=0), target.mean(axis=0)
    local_source, local_target = sample - source_origin, target - target_origin
    start = Transform.from_matrix(transform)
    into_local = Transform(np.eye(3), -target_origin).compose(start).compose(Transform(np.eye(3), source_origin))
    key = ("edge_icp", distance)
    if shared is not None and key in shared:
        normals = shared[key]
    else:
        normals = _LazyNormals(local_target, NearestTree(local_target), distance)
        if shared is not None:
            shared[key] = normals
    local_target, tree = normals.target, normals.tree  # the same values as computed above
    found = icp(
        local_source,
        local_target,
        into_local,
        distance,
        method="plane",
        target_normals=normals,
        target_tree=tree,
        iterations=iterations,
        weighting=weighting,
        reciprocal=True,
    )
    back = Transform(np.eye(3), target_origin).compose(found.transform).compose(Transform(np.eye(3), -source_origin))
    matrix = back.matrix
    moved = np.linalg.inv(transform) @ matrix
    return EdgeIcp(
        matrix,
        found.converged,
        found.iterations,
        float(Transform.from_matrix(moved).rotation_angle_deg),
        float(np.linalg.norm(moved[:3, 3])),
        found.fitness,
        found.rmse,
    )


def polish_edge(edge: Edge, source: np.ndarray, target: np.ndarray, shared: dict[Any, Any] | None = None) -> Edge:
    """The edge with the pose of ``edge_icp`` from its own (at its final ICP distance) and the information
    matrix at that pose; its fitness and rmse stay those of the pipeline that verified it. A last ICP that
    moves the source's points by more than that distance (RMS) has left the pose that was verified (a surface
    that lets it slide): the edge keeps its own pose, and ``last_icp.kept`` is false."""
    from ..graph.pose_graph import _residual
    from .information import information_matrix

    found = edge_icp(source, target, edge.transform, edge.max_distance, shared=shared)
    summary = found.summary()
    moved = _residual(edge, {edge.target: np.eye(4), edge.source: found.transform})[0]
    summary["moved_points_rms"] = moved
    if not moved <= edge.max_distance:
        return replace(edge, last_icp={**summary, "kept": False})
    information = information_matrix(source, target, found.transform, edge.max_distance)
    return replace(edge, transform=found.transform, information=information, last_icp={**summary, "kept": True})
