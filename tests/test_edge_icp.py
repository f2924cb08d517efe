"""The last ICP of a register edge (pipeline/many_scans/edges/edge_icp.py): mutually nearest pairs, so that the source
points past the edge of a partial overlap do not pull the pose."""

import numpy as np
import pytest

from pointalign.core.geometry.transform import Transform
from pointalign.core.registration.icp import icp
from pointalign.core.registration.nearest import NearestTree
from pointalign.pipeline.many_scans.edges.edge_icp import _LazyNormals, edge_icp


def _surface(rng, n, low, high):
    """Two samplings of one curved surface z(x, y) never share a point; 1 mm noise on a 1-unit patch."""
    x, y = rng.uniform(low, high, n), rng.uniform(-0.5, 0.5, n)
    z = 0.3 * x**2 + 0.2 * np.sin(3 * y) + 0.1 * x * y
    return np.column_stack([x, y, z]) + rng.normal(0, 0.001, (n, 3))


def _error(matrix):
    angle = np.degrees(np.arccos(np.clip((np.trace(matrix[:3, :3]) - 1) / 2, -1, 1)))
    return angle, float(np.linalg.norm(matrix[:3, 3]))


def test_a_partial_overlap_is_not_pulled_by_the_pairs_past_its_edge():
    rng = np.random.default_rng(1)
    source, target = _surface(rng, 20_000, -1.0, 0.3), _surface(rng, 20_000, -0.3, 1.0)  # share x in [-0.3, 0.3]
    distance = 0.03  # about four point spacings
    tree = NearestTree(target)
    normals = _LazyNormals(target, tree, distance)
    plain = icp(
        source, target, Transform.identity(3), distance, method="plane", target_normals=normals, target_tree=tree
    )
    plain_degrees, plain_shift = _error(plain.transform.matrix)
    found = edge_icp(source, target, np.eye(4), distance)
    degrees, shift = _error(found.transform)
    # Every nearest pair: the points past x = -0.3 pair with the target's edge and slide the source along x.
    assert plain_degrees > 0.15 and plain_shift > 0.15 * distance
    assert found.converged and degrees < 0.1 and shift < 0.1 * distance
    assert 0.4 < found.fitness < 0.6 and found.rmse < 0.3 * distance  # the source shares 46 % of its x range
    assert np.isclose(found.moved_deg, degrees) and np.isclose(found.moved_translation, shift)


def test_edge_icp_works_in_the_clouds_own_frames_far_from_the_origin():
    rng = np.random.default_rng(2)
    source = _surface(rng, 8000, -0.5, 0.5)
    turn = Transform.from_matrix(np.array([[0.0, -1, 0, 4e5], [1, 0, 0, 6e6], [0, 0, 1, 30.0], [0, 0, 0, 1]]))
    target = turn.apply(_surface(rng, 8000, -0.5, 0.5))
    start = Transform(turn.rotation, turn.translation + np.array([0.004, -0.003, 0.002])).matrix  # 5 mm off
    found = edge_icp(source, target, start, 0.03)
    degrees, _ = _error(np.linalg.inv(turn.matrix) @ found.transform)
    assert degrees < 0.05 and np.linalg.norm(found.transform[:3, 3] - turn.translation) < 0.002


def test_a_last_icp_that_leaves_the_verified_pose_is_not_kept(monkeypatch, rng):
    from pointalign.pipeline.many_scans.edges import edge_icp as module
    from pointalign.pipeline.many_scans.graph.pose_graph import Edge

    source = rng.normal(size=(500, 3)) * 0.1
    target = source + rng.normal(0, 0.001, source.shape)
    edge = Edge(1, 0, np.eye(4), np.eye(6), 0.9, 0.001, 0.01, source.mean(axis=0), np.cov(source.T, bias=True))
    near = module.polish_edge(edge, source, target)
    assert near.last_icp["kept"] and near.last_icp["moved_points_rms"] < 0.01
    far = np.eye(4)
    far[:3, 3] = [0.05, 0.0, 0.0]  # five ICP distances away
    found = module.EdgeIcp(far, True, 3, 0.0, 0.05, 0.5, 0.004)
    monkeypatch.setattr(module, "edge_icp", lambda *args, **kwargs: found)
    slid = module.polish_edge(edge, source, target)
    assert not slid.last_icp["kept"] and slid.last_icp["moved_points_rms"] == pytest.approx(0.05)
    assert np.array_equal(slid.transform, edge.transform) and np.array_equal(slid.information, edge.information)


def test_the_mutual_test_on_the_fixed_source_keeps_the_pairs_of_a_tree_of_the_moved_source(monkeypatch):
    """icp's reciprocal pairs (rigid): the target points taken into the source's frame and tracked on the
    source's one tree, not a tree of the moved source each step; the same pairs, so the same pose."""
    import pointalign.core.registration.icp as icp_module

    rng = np.random.default_rng(3)
    source, target = _surface(rng, 8_000, -1.0, 0.3), _surface(rng, 8_000, -0.3, 1.0)
    start = Transform.from_matrix(np.eye(4))
    tracked = icp(source, target, start, 0.03, method="point", iterations=30, reciprocal=True)
    asked: list[int] = []

    class Fresh:  # a tree of the moved source at every step (the mutual test before), and no tracking
        def __init__(self, tree):
            self.tree = tree

        def nearest(self, queries, bound):
            asked.append(queries.shape[0])
            return self.tree.nearest(queries, bound)

    monkeypatch.setattr(icp_module, "TrackedNearest", Fresh)
    fresh = icp(source, target, start, 0.03, method="point", iterations=30, reciprocal=True)
    assert asked and tracked.iterations == fresh.iterations > 1
    np.testing.assert_array_equal(tracked.transform.matrix, fresh.transform.matrix)
    # and the pairs of a tree of the moved source, asked directly
    moved = tracked.transform.apply(source)
    found, index = NearestTree(target).nearest(moved, 0.03)
    matched = np.flatnonzero(np.isfinite(found))
    old = NearestTree(moved).nearest(target[index[matched]])[1]
    new = NearestTree(source).nearest(tracked.transform.inverse().apply(target[index[matched]]), 0.03)[1]
    np.testing.assert_array_equal(old, new)
