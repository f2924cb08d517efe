"""core.registration.tracked_nearest: queries that move a little between calls get exactly the tree's answers (distances
to the last bit, indices, "none within the bound"), whatever the moves, ties and bounds."""

from __future__ import annotations

import numpy as np
import pytest

from pointalign.core.registration.nearest import NearestTree
from pointalign.core.registration.tracked_nearest import TrackedNearest


def _walk(points: np.ndarray, queries: np.ndarray, steps: list[tuple[float, float]], seed: int) -> int:
    """Move the queries step by step (each step: a jitter of ``size`` and a search distance ``bound``) and
    compare every answer with the tree's; returns how many answers were proved without the tree."""
    rng = np.random.default_rng(seed)
    tree = NearestTree(points)
    tracked = TrackedNearest(tree)
    asked = []
    ask = tree.neighbourhoods

    def counting(q, k, radius):  # type: ignore[no-untyped-def]
        asked.append(q.shape[0])
        return ask(q, k, radius)

    tree.neighbourhoods = counting  # type: ignore[method-assign]
    for size, bound in steps:
        queries = queries + rng.normal(size=queries.shape) * size
        expected = NearestTree.nearest(tree, queries, bound)
        found = tracked.nearest(queries, bound)
        assert np.array_equal(found[0], expected[0]) and np.array_equal(found[1], expected[1])
    return len(steps) * queries.shape[0] - sum(asked)


def test_small_moves_are_answered_exactly_and_mostly_without_the_tree() -> None:
    rng = np.random.default_rng(0)
    points = rng.normal(size=(4000, 3))
    queries = rng.normal(size=(3000, 3)) * 1.3  # some far outside: none within the bound
    steps = [(1e-2, 0.3), (1e-3, 0.3), (1e-4, 0.2), (1e-5, 0.2), (1e-6, 0.12), (1e-7, 0.12), (0.0, 0.12)]
    proved = _walk(points, queries, steps, 1)
    assert proved > 0.5 * len(steps) * queries.shape[0]


@pytest.mark.parametrize("dimension", [2, 3])
def test_big_moves_and_growing_bounds_fall_back_to_the_tree(dimension: int) -> None:
    rng = np.random.default_rng(dimension)
    points = rng.uniform(size=(2000, dimension))
    queries = rng.uniform(size=(1500, dimension))
    _walk(points, queries, [(0.0, 0.05), (0.2, 0.05), (0.0, 0.5), (1e-3, 0.01), (0.05, 1.0), (0.0, 1.0)], 3)


def test_ties_and_duplicates_name_the_point_a_single_query_names() -> None:
    lattice = np.stack(np.meshgrid(*[np.arange(8.0)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
    points = np.vstack([lattice, lattice[::7]])  # duplicates too
    queries = lattice[::3] + 0.5  # equally far from eight lattice points
    tree = NearestTree(points)
    tracked = TrackedNearest(tree)
    for bound in (0.9, 0.9, 1.2, 0.5):
        expected = tree.nearest(queries, bound)
        found = tracked.nearest(queries, bound)
        assert np.array_equal(found[0], expected[0]) and np.array_equal(found[1], expected[1])


def test_a_one_point_tree_and_a_changed_query_set() -> None:
    tracked = TrackedNearest(NearestTree(np.zeros((1, 3))))
    for _ in range(2):
        d, i = tracked.nearest(np.ones((4, 3)), 2.0)
        assert np.allclose(d, np.sqrt(3.0)) and np.all(i == 0)
    tracked = TrackedNearest(NearestTree(np.eye(3)))
    tracked.nearest(np.zeros((5, 3)), 2.0)
    d, i = tracked.nearest(np.zeros((2, 3)), 2.0)  # other queries: asked afresh
    assert np.allclose(d, 1.0) and i.shape == (2,)
