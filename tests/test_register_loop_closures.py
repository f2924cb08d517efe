"""prediction.loop_closures: past the candidate pairs, each scan takes at most ``per_scan`` of the pairs the
poses show overlapping, the largest predicted overlap first, so the pairs registered grow with the scans and
not with the pairs that overlap; pairs whose scans are far apart under the poses are never proposed."""

from __future__ import annotations

import itertools

import numpy as np

from pointalign.pipeline.many_scans.edges.edge import EdgeJob
from pointalign.pipeline.many_scans.graph.pose_graph import Edge
from pointalign.pipeline.many_scans.prediction import loop_closures, predicted_overlap
from pointalign.pipeline.options import AlignOptions

STEP = 1.0  # scans of a 10 x 4 strip, 1 apart along x: neighbours overlap by 90 %, 80 %, ...


def _scan(rng: np.random.Generator) -> np.ndarray:
    return np.column_stack([rng.uniform(0, 10, 3000), rng.uniform(0, 4, 3000), np.zeros(3000)])


def _chain(count: int) -> tuple[list[np.ndarray], list[np.ndarray], list[Edge]]:
    """Scans of one plane, each in its own frame (world = pose @ local), k at x = k STEP, and the edges
    k+1 -> k along the walk (their true relative poses)."""
    rng = np.random.default_rng(0)
    poses, local = [], []
    for k in range(count):
        pose = np.eye(4)
        turn = rng.uniform(0, 2 * np.pi)
        pose[:2, :2] = [[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]]
        pose[:3, 3] = rng.uniform(-5, 5, 3)
        world = _scan(rng) + np.array([k * STEP, 0.0, 0.0])
        local.append((world - pose[:3, 3]) @ pose[:3, :3])
        poses.append(pose)
    edges = [
        Edge(k + 1, k, np.linalg.inv(poses[k]) @ poses[k + 1], np.eye(6), 0.9, 0.01, 0.1, np.zeros(3), np.eye(3))
        for k in range(count - 1)
    ]
    return local, poses, edges


def _jobs(local: list[np.ndarray], edges: list[Edge]) -> list[EdgeJob]:
    linked = {(e.source, e.target) for e in edges}
    pairs = [(j, i) for i, j in itertools.combinations(range(len(local)), 2) if (j, i) not in linked]
    return [EdgeJob(s, t, local[s], local[t], ("", ""), AlignOptions(), 0.25) for s, t in pairs]


def test_each_scan_takes_at_most_its_share_of_loop_closures_best_predicted_first():
    local, _, edges = _chain(12)
    jobs = _jobs(local, edges)
    overlaps = [predicted_overlap(12, job, edges) for job in jobs]
    overlapping = [i for i, v in enumerate(overlaps) if v >= 0.25]
    assert len(overlapping) > 2 * 12  # every scan overlaps several beyond its chain neighbours
    chosen = loop_closures(12, jobs, edges, 0.25, per_scan=2)
    taken = np.zeros(12, int)
    for i in chosen:
        assert taken[jobs[i].source] < 2 or taken[jobs[i].target] < 2
        taken[jobs[i].source] += 1
        taken[jobs[i].target] += 1
    assert len(chosen) <= 2 * 12
    # the best predicted first: the scans two steps apart (80 %) before those three apart (70 %)
    gaps = [abs(jobs[i].source - jobs[i].target) for i in chosen]
    assert gaps == sorted(gaps) and gaps[0] == 2
    assert set(chosen) <= set(overlapping)
    assert loop_closures(12, jobs, edges, 0.25, per_scan=0) == []


def test_without_a_bound_every_pair_predicted_overlapping_is_proposed_and_far_pairs_never_are():
    local, _, edges = _chain(16)
    jobs = _jobs(local, edges)
    overlaps = [predicted_overlap(16, job, edges) for job in jobs]
    chosen = loop_closures(16, jobs, edges, 0.25, per_scan=len(jobs))
    assert sorted(chosen) == [i for i, v in enumerate(overlaps) if v >= 0.25]
    far = [i for i, job in enumerate(jobs) if abs(job.source - job.target) * STEP > 10]
    assert far and not set(far) & set(chosen)


def test_the_poses_and_the_nearest_tree_are_built_once_a_target_not_once_a_pair(monkeypatch):
    # The loop closures judge every pair outside the candidates (about N^2 / 2): one spanning tree and one
    # k-d tree a pair made that the slowest part of a hundred scans; the same choice from one a target.
    from pointalign.pipeline.many_scans.graph import pose_graph

    local, _, edges = _chain(16)
    jobs = _jobs(local, edges)
    expected = loop_closures(16, jobs, edges, 0.25, per_scan=len(jobs))
    calls = []
    real = pose_graph.spanning_tree
    monkeypatch.setattr(pose_graph, "spanning_tree", lambda *a: calls.append(a[2]) or real(*a))
    assert loop_closures(16, jobs, edges, 0.25, per_scan=len(jobs)) == expected
    targets = {job.target for job in jobs}
    assert len(jobs) > 3 * len(targets)
    assert len(calls) <= len(targets) + 1, len(calls)  # one for each target, and one for the group (_apart)
