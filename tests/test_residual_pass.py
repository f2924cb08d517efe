"""The residual pass of big clouds: the source in Z-order once, moved per pose; the same numbers as the
plain queries, bit for bit, whatever the order, the thread that sorted it, or the tree's leaves."""

from __future__ import annotations

import numpy as np
import pytest

from pointalign.core.geometry.transform import Transform
from pointalign.core.registration.nearest import NearestTree, nearest_distances, z_order
from pointalign.io.clouds.formats import _plainly_finite
from pointalign.pipeline.clouds import residual_pass
from pointalign.pipeline.clouds.residual_pass import MovedSource


def _pose(degrees: float) -> Transform:
    a = np.radians(degrees)
    rotation = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    return Transform(rotation, np.array([0.05, -0.02, 0.01]))


def _clouds(n: int, seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    target = rng.uniform(-1, 1, (n, 3)) * [1.0, 1.0, 0.1]
    source = _pose(-4.0).apply(target[rng.permutation(n)[: n // 2]]) + rng.normal(0, 0.01, (n // 2, 3))
    return source, target


@pytest.mark.parametrize("n", [1000, 20_000])  # below and above the size that is put in Z-order
@pytest.mark.parametrize("exact", [False, True])
@pytest.mark.parametrize("early", [False, True])
def test_moved_source_residuals_are_the_plain_queries_bit_for_bit(monkeypatch, n, exact, early) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setattr(residual_pass, "_EARLY", 100)  # the early thread on these small clouds too
    monkeypatch.setattr(residual_pass, "_CHUNK", 777)  # chunk boundaries inside the cloud
    source, target = _clouds(n)
    tree = NearestTree(target)
    moving = MovedSource(source, early=early)
    for degrees in (4.0, 3.0):  # a second pose recomputes the moved points
        pose = _pose(degrees)
        expected = nearest_distances(tree, pose.apply(source), 0.02, exact)
        found = moving.distances(tree, pose, 0.02, exact)
        assert np.array_equal(found, expected)
        assert np.isinf(found).any() != exact  # far points exist: inf unless asked for
        index = np.array([5, 0, 5, source.shape[0] - 1, 17])  # unsorted, repeated
        assert np.array_equal(moving.rows(pose, index), pose.apply(source)[index])
        moving.release()


def test_z_order_is_a_permutation_with_duplicates_in_index_order() -> None:
    rng = np.random.default_rng(0)
    points = np.repeat(rng.uniform(0, 1, (3000, 3)), 3, axis=0)[rng.permutation(9000)]
    order = z_order(points)
    assert order is not None and order.dtype == np.int32
    assert np.array_equal(np.sort(order), np.arange(9000))
    ordered = points[order]
    same = np.all(ordered[1:] == ordered[:-1], axis=1)
    assert same.sum() == 6000 and np.all(order[1:][same] > order[:-1][same])  # copies: ascending index
    steps = np.linalg.norm(np.diff(ordered, axis=0), axis=1)
    assert np.median(steps) < 0.2 * np.median(np.linalg.norm(np.diff(points, axis=0), axis=1))  # local
    assert np.array_equal(z_order(points.copy()), order)  # deterministic


def test_plainly_finite_sends_every_doubtful_cloud_to_the_full_checks() -> None:
    points = np.zeros((10, 3))
    assert _plainly_finite(points)
    for value in (np.nan, np.inf, -np.inf, 1e51, -1e51):
        bad = points.copy()
        bad[4, 1] = value
        assert not _plainly_finite(bad)
    assert not _plainly_finite(np.zeros((0, 3)))


def test_a_one_point_last_chunk_moves_as_pose_apply_does(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    # numpy hands a one-row product to gemv, whose rounding differs from gemm's: no chunk is one row
    monkeypatch.setattr(residual_pass, "_CHUNK", 777)
    source, _ = _clouds(2 * (3 * 777 + 1))
    assert source.shape[0] % 777 == 1
    pose = _pose(7.0)
    moving = MovedSource(source)
    everything = np.arange(source.shape[0])
    assert moving.rows(pose, everything).tobytes() == pose.apply(source).tobytes()
