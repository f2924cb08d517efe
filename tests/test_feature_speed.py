"""The faster features and matching (issue #26, item 2) give the answers of the formulations they replace, kept
here as the oracles: the descriptor matches are the k-d tree's, ties and near ties included; the point spacing is
the single wide search's."""

from __future__ import annotations

import numpy as np
import pytest

from pointalign.core.geometry.sampling import bounding_diagonal
from pointalign.core.geometry.spacing import DISTINCT, median_spacing
from pointalign.core.registration import features
from pointalign.core.registration.features import descriptor_matches
from pointalign.core.registration.nearest import NearestTree


def _tree_matches(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    forward = NearestTree(target).nearest(source)[1]
    backward = NearestTree(source).nearest(target)[1]
    return forward, backward[forward] == np.arange(source.shape[0])


def _descriptors(n: int, seed: int) -> np.ndarray:
    """FPFH-like rows: three 11-bin histograms of 100 each, non-negative."""
    rng = np.random.default_rng(seed)
    return np.hstack([rng.dirichlet(np.full(11, 0.7), n) * 100.0 for _ in range(3)])


def test_descriptor_matches_are_the_trees_with_copies_zeros_and_near_ties() -> None:
    source, target = _descriptors(1500, 1), _descriptors(1700, 2)
    source[:40] = 0.0  # isolated points: every zero descriptor ties with every other
    target[:25] = 0.0
    target[100:160] = target[40:100]  # exact copies: a tie the tree breaks its own way
    source[200:300] = target[300:400]
    # nearer to one another than float32 can tell (1e-9 of the descriptor's size): the float32 product cannot
    # order them, the exact distances can
    target[500:560] = target[400:460] * (1.0 + 1e-9 * np.random.default_rng(3).standard_normal((60, 33)))
    source[400:460] = target[400:460] + 1e-10
    forward, mutual = descriptor_matches(source, target)
    expected = _tree_matches(source, target)
    assert np.array_equal(forward, expected[0])
    assert np.array_equal(mutual, expected[1])
    assert 100 < mutual.sum() < source.shape[0]  # the case has both kinds


def test_near_ties_are_asked_of_the_tree_not_taken_from_float32(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without its margin, the float32 product would pick among descriptors it cannot tell apart: the near-tie
    rows above go wrong (the margin is what keeps the tree's answers)."""
    source, target = _descriptors(300, 4), _descriptors(300, 5)
    target[100:200] = target[:100] * (1.0 + 1e-9 * np.random.default_rng(6).standard_normal((100, 33)))
    source[:100] = target[:100] * (1.0 + 3e-10)
    expected = _tree_matches(source, target)
    assert np.array_equal(descriptor_matches(source, target)[0], expected[0])
    monkeypatch.setattr(features, "_MATCH_MARGIN", 0.0)
    assert not np.array_equal(descriptor_matches(source, target)[0], expected[0])


@pytest.mark.parametrize("shape", [(0, 33), (1, 33)])
def test_descriptor_matches_of_empty_and_single_clouds(shape: tuple[int, int]) -> None:
    source, target = np.zeros(shape), _descriptors(5, 7)
    for a, b in ((source, target), (target, source))[: 1 if shape[0] == 0 else 2]:  # no target: no match to index
        forward, mutual = descriptor_matches(a, b)
        expected = _tree_matches(a, b)
        assert np.array_equal(forward, expected[0]) and np.array_equal(mutual, expected[1])


def _one_wide_search(points: np.ndarray, sample: int = 20_000) -> float:
    """The spacing as it was measured before: every probe searched at 9 neighbours, then 65."""
    tree = NearestTree(points)
    same = DISTINCT * bounding_diagonal(points)
    probe = points[:: max(1, points.shape[0] // sample)]
    for k in (8, 64):
        distances, _ = tree.neighbourhoods(probe, k + 1, None)
        beyond = distances > same
        found = beyond.any(axis=1)
        if found.mean() >= 0.5 or k == 64 or distances.shape[1] < k + 1:
            break
    if not found.any():
        return 0.0
    first = np.argmax(beyond[found], axis=1)
    return float(np.median(distances[found][np.arange(first.shape[0]), first]))


def _cloud(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(0.0, 1.0, (n, 3)) * [1.0, 0.6, 0.05]


@pytest.mark.parametrize(
    "name",
    ["plain", "every point twice", "a tenth doubled", "most points ten copies", "one point", "three points"],
)
def test_the_spacing_is_the_wide_searchs(name: str) -> None:
    points = _cloud(30_000, 8)
    if name == "every point twice":
        points = np.repeat(points, 2, axis=0)
    elif name == "a tenth doubled":
        points = np.vstack([points, points[::10] + 1e-12])
    elif name == "most points ten copies":  # most probes see only copies at 9 neighbours: the 65-search decides
        points = np.vstack([np.repeat(points[:3000], 10, axis=0), points[3000:6000]])
    elif name == "one point":
        points = np.zeros((50, 3))
    elif name == "three points":
        points = points[:3]
    assert median_spacing(points) == _one_wide_search(points)


def test_descriptor_matches_whatever_blass_threads() -> None:
    """The float32 product's sums depend on BLAS's blocking and threads; the answers do not."""
    from threadpoolctl import threadpool_limits

    source, target = _descriptors(2000, 10), _descriptors(2100, 11)
    target[:300] = source[:300] * (1.0 + 1e-9)
    with threadpool_limits(1, "blas"):
        one = descriptor_matches(source, target)
    with threadpool_limits(2, "blas"):
        two = descriptor_matches(source, target)
    expected = _tree_matches(source, target)
    for found in (one, two):
        assert np.array_equal(found[0], expected[0]) and np.array_equal(found[1], expected[1])
