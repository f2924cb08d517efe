"""``register --refine``: a last ICP of each scan against the union of the others at the graph's poses.

Each scan (but the reference and the fixed ones) against the same graph, so the order does not matter;
by the edges' own ICP (pipeline/many_scans/edges/edge_icp.py: mutually nearest pairs, full-resolution normals), at the
median of the kept edges' final ICP distances. The union has edges of its own where the scans end, so
the pipeline's ICP (all nearest pairs) would pull a scan at the end of a sweep outwards: on the dragon's
scan 96, the last of five, it moved 0.18 degrees away from the pose graph's and its .conf pose
(docs/register.md).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from ..edges.edge_icp import edge_icp
from ..scan_set import Scan
from .pose_graph import Edge, Graph


def refine_poses(
    scans: list[Scan], graph: Graph, edges: list[Edge], reference: int
) -> tuple[Graph, dict[int, dict[str, Any]]]:
    """The graph with each free scan's pose refined on the others; per scan: fitness, rmse and what moved."""
    kept = [e.max_distance for k, e in enumerate(edges) if k not in graph.pruned and k in graph.displacement]
    if not kept:
        return graph, {}
    distance = float(np.median(kept))
    moved = {i: scans[i].cloud.points @ pose[:3, :3].T + pose[:3, 3] for i, pose in graph.poses.items()}
    poses = dict(graph.poses)
    detail: dict[int, dict[str, Any]] = {}
    for i in sorted(graph.poses):
        if i == reference or scans[i].fixed:
            continue
        rest = np.vstack([moved[k] for k in sorted(moved) if k != i])
        found = edge_icp(scans[i].cloud.points, rest, graph.poses[i], distance)
        poses[i] = found.transform
        detail[i] = {
            "fitness": found.fitness,
            "rmse": found.rmse,
            "moved_deg": found.moved_deg,
            "moved_translation": found.moved_translation,
        }
    return replace(graph, poses=poses), detail
