"""What the poses found so far say about a pair before it is registered: the share of its source near its
target under them (``predicted_overlap``). A pair they show apart is not registered (kind
``no_predicted_overlap``); past the candidate pairs, those they show overlapping are the loop closures:
at most ``LOOP_CLOSURES`` a scan (``loop_closures``), those with the largest predicted overlap, so that the
pairs registered grow with the number of scans, not with the pairs that overlap (in a dense scan set,
about N^2).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .edges.edge import EdgeJob, EdgeOutcome
from .graph.pose_graph import Edge
from .scan_set import Scan

# Predicted overlap: the source points within 1.5 ICP distances of the target under the poses found so
# far. It over-estimates the ICP fitness a registration would reach (the bunny's right pairs: by 0.01-0.05),
# so a pair predicted below PREDICTED_SHARE of --min-overlap would fail it; the margin is for the poses'
# own error.
PREDICTION_DISTANCES = 1.5
PREDICTED_SHARE = 0.8
_PREDICTION_POINTS = 4000
# A scan's loop closures (register --loop-closures): with the candidates' edges and the bridges, a scan
# has three or more edges; four more of its best predicted neighbours make every scan's pose rest on
# several independent registrations, and bound the pairs registered to about (3 + 4) N.
LOOP_CLOSURES = 4


def predicted_overlap(count: int, job: EdgeJob, edges: list[Edge]) -> float | None:
    """The share of the pair's source points within ``PREDICTION_DISTANCES`` ICP distances of its target
    under the poses the edges found so far give (along their most reliable spanning tree); None when
    those edges do not connect the two scans."""
    return Prediction(count, edges).overlap(job)


class Prediction:
    """``predicted_overlap`` of many pairs under one set of edges: each target scan's poses (along the
    spanning tree from it) and its nearest-point tree once, not once a pair. The loop closures judge every
    pair outside the candidates (about N^2 / 2 of them): with a spanning tree and a k-d tree a pair, that
    was the slowest part of a hundred scans. The same figures as one ``predicted_overlap`` a pair."""

    def __init__(self, count: int, edges: list[Edge]) -> None:
        self.count, self.edges = count, edges
        self.distance = PREDICTION_DISTANCES * float(np.median([e.max_distance for e in edges])) if edges else 0.0
        self._poses: dict[int, dict[int, np.ndarray]] = {}
        self._trees: dict[int, Any] = {}

    def overlap(self, job: EdgeJob) -> float | None:
        """As ``predicted_overlap``; the jobs given one instance must share each target index's points."""
        from scipy.spatial import cKDTree

        from .graph.pose_graph import spanning_tree, tree_poses

        if not self.edges:
            return None
        if job.target not in self._poses:
            tree = spanning_tree(self.count, self.edges, job.target, set(range(len(self.edges))))
            self._poses[job.target] = tree_poses(self.edges, tree, job.target)  # T_target_scan
            self._trees[job.target] = cKDTree(job.target_points)
        poses = self._poses[job.target]
        if job.source not in poses:
            return None
        source = job.source_points[:: max(1, job.source_points.shape[0] // _PREDICTION_POINTS)]
        pose = poses[job.source]
        near, _ = self._trees[job.target].query(
            source @ pose[:3, :3].T + pose[:3, 3], k=1, distance_upper_bound=self.distance
        )
        return float(np.isfinite(near).mean())


def predicted_pose(count: int, job: EdgeJob, edges: list[Edge]) -> np.ndarray | None:
    """The source's pose in the target's frame that the edges found so far give (along their most reliable
    spanning tree, as ``predicted_overlap``); None when they do not connect the two scans."""
    from .graph.pose_graph import spanning_tree, tree_poses

    if not edges:
        return None
    poses = tree_poses(edges, spanning_tree(count, edges, job.target, set(range(len(edges)))), job.target)
    return poses.get(job.source)


def drop_predicted(
    scans: list[Scan], jobs: list[EdgeJob], batch: list[int], outcomes: list[EdgeOutcome | None]
) -> list[int]:
    """The batch without the pairs whose scans the edges found so far connect and whose predicted overlap
    under those poses is below ``PREDICTED_SHARE`` of --min-overlap; those get a skipped outcome saying so."""
    edges = [o.edge for o in outcomes if o is not None and o.edge is not None]
    kept = []
    for i in batch:
        job = jobs[i]
        overlap = predicted_overlap(len(scans), job, edges)
        if overlap is None or overlap >= PREDICTED_SHARE * job.min_overlap:
            kept.append(i)
            continue
        outcomes[i] = EdgeOutcome(
            job.source,
            job.target,
            None,
            f"not registered: the poses found so far put {overlap:.1%} of it near the target "
            f"(below {PREDICTED_SHARE:g} of --min-overlap {job.min_overlap:g})",
            "no_predicted_overlap",
            0.0,
        )
    return kept


def loop_closures(count: int, jobs: list[EdgeJob], edges: list[Edge], min_overlap: float, per_scan: int) -> list[int]:
    """The jobs to register as loop closures, in order: those whose predicted overlap is at least
    ``min_overlap``, largest first (ties: the jobs' order), each taken while one of its two scans has fewer
    than ``per_scan`` loop closures taken (so at most ``per_scan`` x the scans in all). A pair whose scans'
    bounding spheres do not meet under the poses is apart without the nearest-point count."""
    if not edges or per_scan == 0:
        return []
    apart = _apart(count, jobs, edges)
    prediction = Prediction(count, edges)
    predicted = [None if i in apart else prediction.overlap(job) for i, job in enumerate(jobs)]
    chosen = sorted((i for i, v in enumerate(predicted) if v is not None and v >= min_overlap),
                    key=lambda i: (-predicted[i], i))  # type: ignore[operator]  # fmt: skip
    taken = [0] * count
    kept = []
    for i in chosen:
        source, target = jobs[i].source, jobs[i].target
        if taken[source] < per_scan or taken[target] < per_scan:
            taken[source] += 1
            taken[target] += 1
            kept.append(i)
    return kept


def _apart(count: int, jobs: list[EdgeJob], edges: list[Edge]) -> set[int]:
    """The jobs whose two scans the edges connect and whose bounding spheres (centroid, farthest point),
    under the poses of one spanning tree of their group, are apart by more than the prediction's distance
    and a tenth of the radii (for the other trees' poses predicted_overlap takes): their overlap is nil."""
    from .graph.pose_graph import spanning_tree, tree_poses

    distance = PREDICTION_DISTANCES * float(np.median([e.max_distance for e in edges]))
    spheres: dict[int, tuple[np.ndarray, float]] = {}
    for job in jobs:
        for scan, points in ((job.source, job.source_points), (job.target, job.target_points)):
            if scan not in spheres:
                centre = points.mean(axis=0)
                spheres[scan] = centre, float(np.linalg.norm(points - centre, axis=1).max())
    # One tree a group, from its first scan: every scan of the group has its pose in that scan's frame.
    poses: dict[int, np.ndarray] = {}
    group: dict[int, int] = {}
    for scan in range(count):
        if scan not in group:
            tree = tree_poses(edges, spanning_tree(count, edges, scan, set(range(len(edges)))), scan)
            poses.update(tree)
            group.update({member: scan for member in tree})
    out = set()
    for i, job in enumerate(jobs):
        if group.get(job.source) != group.get(job.target):
            continue
        (cs, rs), (ct, rt) = spheres[job.source], spheres[job.target]
        ps, pt = poses[job.source], poses[job.target]
        gap = float(np.linalg.norm(ps[:3, :3] @ cs + ps[:3, 3] - (pt[:3, :3] @ ct + pt[:3, 3])))
        if gap > 1.1 * (rs + rt) + distance:
            out.add(i)
    return out
