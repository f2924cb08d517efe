"""What the poses found so far say about a pair before it is registered: the share of its source near its
target under them (``predicted_overlap``). A pair they show apart is not registered (kind
``no_predicted_overlap``); past the candidate pairs, those they show overlapping are the loop closures.
"""

from __future__ import annotations

import numpy as np

from .edge import EdgeJob, EdgeOutcome
from .pose_graph import Edge
from .scan_set import Scan

# Predicted overlap: the source points within 1.5 ICP distances of the target under the poses found so
# far. It over-estimates the ICP fitness a registration would reach (the bunny's right pairs: by 0.01-0.05),
# so a pair predicted below PREDICTED_SHARE of --min-overlap would fail it; the margin is for the poses'
# own error.
PREDICTION_DISTANCES = 1.5
PREDICTED_SHARE = 0.8
_PREDICTION_POINTS = 4000


def predicted_overlap(count: int, job: EdgeJob, edges: list[Edge]) -> float | None:
    """The share of the pair's source points within ``PREDICTION_DISTANCES`` ICP distances of its target
    under the poses the edges found so far give (along their most reliable spanning tree); None when
    those edges do not connect the two scans."""
    from scipy.spatial import cKDTree

    from .pose_graph import spanning_tree, tree_poses

    if not edges:
        return None
    distance = PREDICTION_DISTANCES * float(np.median([e.max_distance for e in edges]))
    tree = spanning_tree(count, edges, job.target, set(range(len(edges))))
    poses = tree_poses(edges, tree, job.target)  # T_target_scan
    if job.source not in poses:
        return None
    source = job.source_points[:: max(1, job.source_points.shape[0] // _PREDICTION_POINTS)]
    pose = poses[job.source]
    near, _ = cKDTree(job.target_points).query(
        source @ pose[:3, :3].T + pose[:3, 3], k=1, distance_upper_bound=distance
    )
    return float(np.isfinite(near).mean())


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
