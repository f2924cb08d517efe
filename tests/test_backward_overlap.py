"""pipeline/verify/backward_overlap.py: the same answers as a k-d tree of the whole cloud, without one."""

from __future__ import annotations

import numpy as np

from pointalign.core.registration.nearest import NearestTree, z_order
from pointalign.pipeline.verify import backward_overlap
from pointalign.pipeline.verify.backward_overlap import within


def _whole_tree(cloud: np.ndarray, queries: np.ndarray, distance: float) -> np.ndarray:
    return np.isfinite(NearestTree(cloud).nearest(queries, distance)[0])


def test_the_whole_trees_answers_on_a_partial_overlap(monkeypatch):
    """A surface half covered by the cloud, queries all over it and around it, some exactly one bound away
    from a cloud point along an axis: the sample settles most, the grid the rest, the same answers."""
    monkeypatch.setattr(backward_overlap, "WHOLE_TREE_BELOW", 1000)
    rng = np.random.default_rng(11)
    u, v = rng.uniform(0, 10, (2, 200_000))
    cloud = np.column_stack([u, v, np.sin(u) * 0.3]) + rng.normal(0, 0.01, (200_000, 3))
    cloud = cloud[cloud[:, 0] < 5.0]  # the other half of the surface has no cloud points
    cloud = cloud[z_order(cloud)]
    distance = 0.05
    queries = np.column_stack([rng.uniform(-1, 11, (3000, 2)), rng.uniform(-0.5, 0.5, 3000)])
    edge = cloud[rng.integers(0, cloud.shape[0], 200)] + np.array([distance, 0.0, 0.0])  # on the bound
    queries = np.vstack([queries, edge, cloud[::997] + 0.03])
    expected = _whole_tree(cloud, queries, distance)
    assert 0.1 < expected.mean() < 0.9  # both answers are common
    assert np.array_equal(within(cloud, queries, distance, coherent=True), expected)
    assert np.array_equal(within(cloud, queries, distance), expected)


def test_queries_far_from_every_point_and_a_coarse_grid(monkeypatch):
    """Queries spread over a box 1000 bounds wide (the grid's cells much wider than the bound) and a
    cloud they mostly miss."""
    monkeypatch.setattr(backward_overlap, "WHOLE_TREE_BELOW", 1000)
    rng = np.random.default_rng(12)
    cloud = rng.normal(0, 1.0, (100_000, 3))
    queries = np.vstack([rng.uniform(-50, 50, (2000, 3)), cloud[::50] + 0.04])
    expected = _whole_tree(cloud, queries, 0.05)
    assert np.array_equal(within(cloud, queries, 0.05), expected)
    assert not within(cloud, queries[:0], 0.05).size


def test_a_small_cloud_gets_its_one_tree():
    cloud = np.random.default_rng(13).normal(size=(500, 3))
    queries = cloud[:50] + 0.1
    assert np.array_equal(within(cloud, queries, 0.2), _whole_tree(cloud, queries, 0.2))
