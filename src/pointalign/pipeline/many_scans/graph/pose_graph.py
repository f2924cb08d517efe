"""The pose graph of many scans: a spanning tree of the most reliable edges gives every scan a first pose,
a global optimisation over all edges refines them (Open3D's PoseGraph and global_optimization with its
line process, Choi, Zhou & Koltun 2015), and edges that disagree with the rest are pruned."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

# An edge agrees with the graph when the scan's points, moved by the edge and by the graph's poses, lie
# within this many of the edge's own final ICP correspondence distances of each other (RMS over the scan).
AGREEMENT = 2.0


@dataclass(frozen=True)
class Edge:
    """A verified pairwise registration: ``transform`` (4x4) maps scan ``source`` into scan ``target``."""

    source: int
    target: int
    transform: np.ndarray
    information: np.ndarray  # 6x6, (rotation, translation) in the target's frame
    fitness: float
    rmse: float
    max_distance: float  # ICP's final correspondence distance
    source_mean: np.ndarray  # moments of the source scan (its own frame), for the residual displacement
    source_covariance: np.ndarray
    last_icp: dict[str, Any] | None = None  # what the edge's last ICP (pipeline/many_scans/edges/edge_icp.py) moved


@dataclass(frozen=True)
class Graph:
    poses: dict[int, np.ndarray]  # T_reference_scan of every scan the kept edges reach
    tree: tuple[int, ...]  # indices of the edges of the spanning tree (the first poses)
    pruned: dict[int, str]  # edge index -> why it was pruned
    displacement: dict[int, float]  # edge index -> RMS displacement of its source points (graph vs edge)
    rotation_deg: dict[int, float]  # edge index -> rotation between the edge and the graph's relative pose
    translation: dict[int, float]


def _reliability(edge: Edge) -> tuple[float, float]:
    return (-edge.fitness, edge.rmse)


def spanning_tree(count: int, edges: list[Edge], reference: int, usable: set[int]) -> tuple[int, ...]:
    """Kruskal's maximum spanning tree over the usable edges, most reliable (highest fitness, then lowest
    rmse, then input order) first; only the tree of the reference's component is returned."""
    parent = list(range(count))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    chosen = []
    for k in sorted(usable, key=lambda k: (*_reliability(edges[k]), k)):
        a, b = root(edges[k].source), root(edges[k].target)
        if a != b:
            parent[a] = b
            chosen.append(k)
    return tuple(k for k in chosen if root(edges[k].source) == root(reference))


def tree_poses(edges: list[Edge], tree: tuple[int, ...], reference: int) -> dict[int, np.ndarray]:
    """Poses T_reference_scan by walking the tree out from the reference."""
    poses = {reference: np.eye(4)}
    remaining = list(tree)
    while remaining:
        left = []
        for k in remaining:
            e = edges[k]
            if e.target in poses and e.source not in poses:
                poses[e.source] = poses[e.target] @ e.transform
            elif e.source in poses and e.target not in poses:
                poses[e.target] = poses[e.source] @ np.linalg.inv(e.transform)
            elif e.source not in poses:
                left.append(k)
        if len(left) == len(remaining):
            break
        remaining = left
    return poses


def _optimise(
    edges: list[Edge], kept: list[int], tree: tuple[int, ...], poses: dict[int, np.ndarray], reference: int
) -> tuple[dict[int, np.ndarray], set[int]]:
    """Open3D's global optimisation (Levenberg-Marquardt with a line process on the loop closures);
    returns the poses and the loop-closure edges its line process pruned."""
    import open3d as o3d  # a second to import: only here

    registration = o3d.pipelines.registration
    nodes = sorted(poses)
    slot = {scan: i for i, scan in enumerate(nodes)}
    graph = registration.PoseGraph()
    for scan in nodes:
        graph.nodes.append(registration.PoseGraphNode(poses[scan]))
    used = [k for k in kept if edges[k].source in slot and edges[k].target in slot]
    for k in used:
        e = edges[k]
        graph.edges.append(
            registration.PoseGraphEdge(
                slot[e.source], slot[e.target], e.transform, e.information, uncertain=k not in tree
            )
        )
    option = registration.GlobalOptimizationOption(
        max_correspondence_distance=float(np.median([edges[k].max_distance for k in used])) if used else 0.03,
        edge_prune_threshold=0.25,
        preference_loop_closure=1.0,
        reference_node=slot[reference],
    )
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        registration.global_optimization(
            graph,
            registration.GlobalOptimizationLevenbergMarquardt(),
            registration.GlobalOptimizationConvergenceCriteria(),
            option,
        )
    left = {(int(e.source_node_id), int(e.target_node_id)) for e in graph.edges}
    pruned = {k for k in used if (slot[edges[k].source], slot[edges[k].target]) not in left}
    reference_pose = np.asarray(graph.nodes[slot[reference]].pose)
    to_reference = np.linalg.inv(reference_pose)
    return {scan: to_reference @ np.asarray(graph.nodes[slot[scan]].pose) for scan in nodes}, pruned


def _residual(edge: Edge, poses: dict[int, np.ndarray]) -> tuple[float, float, float]:
    """(RMS displacement of the source's points, rotation degrees, translation) between the edge and the
    graph's relative pose, in the target's frame. The displacement is exact from the source's moments:
    mean |D p|^2 over points p = |D m|^2 + trace(A C A^T) for D p = A p + b, A = R_d - I."""
    graph_relative = np.linalg.inv(poses[edge.target]) @ poses[edge.source]
    difference = graph_relative @ np.linalg.inv(edge.transform)  # in the target frame
    moved_mean = edge.transform[:3, :3] @ edge.source_mean + edge.transform[:3, 3]
    rotated_cov = edge.transform[:3, :3] @ edge.source_covariance @ edge.transform[:3, :3].T
    a = difference[:3, :3] - np.eye(3)
    shift = a @ moved_mean + difference[:3, 3]
    displacement = float(np.sqrt(max(0.0, shift @ shift + np.trace(a @ rotated_cov @ a.T))))
    cosine = np.clip((np.trace(difference[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)
    return displacement, float(np.degrees(np.arccos(cosine))), float(np.linalg.norm(difference[:3, 3]))


def solve(count: int, edges: list[Edge], reference: int) -> Graph:
    """Poses of every scan the edges connect to ``reference``.

    A spanning tree of the most reliable edges gives the first poses; the global optimisation adds every
    other edge as a loop closure. Then, one at a time, the edge that disagrees most with the optimised
    graph (its source points move more than ``AGREEMENT`` of its ICP distances) is pruned and the graph
    solved again without it, until every kept edge agrees.
    """
    pruned: dict[int, str] = {}
    while True:
        usable = {k for k in range(len(edges)) if k not in pruned}
        tree = spanning_tree(count, edges, reference, usable)
        poses = tree_poses(edges, tree, reference)
        kept = sorted(usable)
        if len(poses) > 1:
            poses, line_pruned = _optimise(edges, kept, tree, poses, reference)
            for k in sorted(line_pruned):
                pruned[k] = "pruned by the line process of the global optimisation (a loop closure that disagrees)"
        residuals = {k: _residual(edges[k], poses) for k in kept if edges[k].source in poses}
        worst = max(
            (k for k in residuals if k not in pruned),
            key=lambda k: (residuals[k][0] / edges[k].max_distance, -k),
            default=None,
        )
        if worst is None or residuals[worst][0] <= AGREEMENT * edges[worst].max_distance:
            break
        pruned[worst] = (
            f"disagrees with the other edges: its source points move {residuals[worst][0]:.4g} (RMS) between the "
            f"edge and the graph, more than {AGREEMENT:g} x its ICP distance {edges[worst].max_distance:.4g}"
        )
    all_residuals = {
        k: _residual(edges[k], poses) for k in range(len(edges)) if {edges[k].source, edges[k].target} <= set(poses)
    }
    return Graph(
        poses=poses,
        tree=tree,
        pruned=pruned,
        displacement={k: r[0] for k, r in all_residuals.items()},
        rotation_deg={k: r[1] for k, r in all_residuals.items()},
        translation={k: r[2] for k, r in all_residuals.items()},
    )
