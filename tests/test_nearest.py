"""The clouds path's k-d tree (core.registration.nearest): exact answers, scipy's conventions, no scipy imported by
``align`` of two clouds, the same bytes whatever the thread count."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

from pointalign.core.registration.features import estimate_normals, fpfh, narrower, neighbourhoods
from pointalign.core.registration.nearest import NearestTree, nearest_distances

from .import_probe import probe
from .import_probe import sample_scans as _scans


def _brute(points: np.ndarray, queries: np.ndarray) -> np.ndarray:
    return np.sqrt(((queries[:, None, :] - points[None, :, :]) ** 2).sum(axis=2))


def test_queries_are_exact_and_follow_scipys_conventions() -> None:
    rng = np.random.default_rng(3)
    points, queries = rng.normal(size=(500, 3)), rng.normal(size=(200, 3)) * 2.0
    tree = NearestTree(points)
    every = _brute(points, queries)
    distances, indices = tree.nearest(queries)
    assert np.allclose(distances, every.min(axis=1)) and np.array_equal(indices, every.argmin(axis=1))
    bound = float(np.median(distances))
    bounded, bounded_index = tree.nearest(queries, bound)
    far = distances >= bound
    assert np.all(np.isinf(bounded[far])) and np.all(bounded_index[far] == points.shape[0])
    assert np.array_equal(bounded[~far], distances[~far])
    d, i = tree.neighbourhoods(queries, 5, 0.5)
    assert d.shape == i.shape == (200, 5)
    expected = np.sort(every, axis=1)[:, :5]
    assert np.allclose(np.where(expected < 0.5, expected, np.inf), d)
    assert np.all(i[np.isinf(d)] == points.shape[0])
    assert tree.neighbourhoods(queries[:3], 900, None)[0].shape == (3, 500)  # k capped at N


def test_an_empty_tree_finds_nothing() -> None:
    d, i = NearestTree(np.empty((0, 3))).nearest(np.zeros((2, 3)))
    assert np.all(np.isinf(d)) and np.all(i == 0)


def test_bounded_residuals_leave_far_points_infinite_unless_exact() -> None:
    rng = np.random.default_rng(4)
    points = rng.normal(size=(300, 3))
    queries = np.vstack([points[:50] + 0.001, points[:20] + 5.0])
    tree = NearestTree(points)
    exact = nearest_distances(tree, queries, 0.1)
    assert np.allclose(exact, _brute(points, queries).min(axis=1))
    bounded = nearest_distances(tree, queries, 0.1, exact=False)
    assert np.array_equal(bounded[:50], exact[:50]) and np.all(np.isinf(bounded[50:]))
    # a point at exactly the bound is found by the bounded pass (inliers are distances <= bound)
    assert nearest_distances(tree, queries[:1], float(exact[0]), exact=False)[0] == exact[0]


def test_one_wide_neighbourhood_serves_normals_and_fpfh_bit_for_bit() -> None:
    rng = np.random.default_rng(5)
    points = rng.normal(size=(800, 3)) * np.array([1.0, 1.0, 0.05])
    wide = neighbourhoods(points, 0.5, 100)
    normals = estimate_normals(points, 0.2, 30)
    assert np.array_equal(normals, estimate_normals(points, 0.2, 30, found=narrower(wide, 0.2, 30)))
    assert np.array_equal(fpfh(points, normals, 0.5, 100), fpfh(points, normals, 0.5, 100, found=wide))


def _align(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return probe("align", *args, env=env)[0]


def _scipy(*args: str) -> tuple[subprocess.CompletedProcess[str], list[str]]:
    """The finished ``align ARGS`` and the scipy modules it imported."""
    done, modules, _ = probe("align", *args)
    return done, sorted(m for m in modules if m.split(".")[0] == "scipy")


@pytest.mark.long
def test_align_of_two_clouds_does_not_import_scipy() -> None:
    a, b = _scans()
    done, scipy = _scipy(a, b, "--json", "-q")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["pairing"] == "features"
    assert "MODULES" in done.stderr and scipy == [], scipy
    # ICP from the identity lands in a local minimum here, which the verification refuses: kept, for the imports
    nearest, scipy = _scipy(a, b, "--pairing", "nearest", "--accept-unverified", "--json", "-q")
    assert nearest.returncode == 0 and "MODULES" in nearest.stderr and scipy == []


@pytest.mark.long
def test_clouds_give_the_same_bytes_whatever_the_thread_count(tmp_path) -> None:  # type: ignore[no-untyped-def]
    a, b = _scans()
    outputs = []
    for threads in ("1", "2"):
        residuals = tmp_path / f"residuals_{threads}.csv"
        done = _align(a, b, "--json", "-q", "--residuals-out", str(residuals), env={"OMP_NUM_THREADS": threads})
        assert done.returncode == 0, done.stderr
        document = json.loads(done.stdout)
        document.pop("timing_s")
        outputs.append((document, residuals.read_bytes()))
    assert outputs[0] == outputs[1]


@pytest.mark.long
def test_far_residuals_are_searched_only_when_an_output_shows_them(tmp_path, cli) -> None:  # type: ignore[no-untyped-def]
    a, b = _scans()
    plain = cli("align", a, b, "--json", "-q")
    residuals = tmp_path / "residuals.csv"
    with_file = cli("align", a, b, "--json", "-q", "--residuals-out", residuals)
    assert plain.code == with_file.code == 0
    documents = [json.loads(run.out) for run in (plain, with_file)]
    for document in documents:
        document.pop("timing_s")
    assert documents[0] == documents[1]  # the statistics never needed the far points
    rows = np.loadtxt(residuals, delimiter=",", skiprows=1)
    threshold = documents[0]["inliers"]["threshold"]
    far = rows[:, 2] == 0
    assert far.sum() > 1000 and np.all(np.isfinite(rows[:, 1]))  # outside the overlap: exact distances
    assert np.all(rows[far, 1] > threshold) and np.all(rows[~far, 1] <= threshold)
    from pointalign import align

    library = align(a, b)  # the library's residuals are exact by default
    assert np.array_equal(library.residuals, rows[:, 1])
    bounded = align(a, b, exact_residuals=False)
    assert np.all(np.isinf(bounded.residuals[far])) and np.array_equal(bounded.residuals[~far], rows[~far, 1])


@pytest.mark.parametrize("d", [2, 3])
def test_z_ordered_trees_and_queries_give_the_callers_indices(d: int) -> None:
    from scipy.spatial import cKDTree  # the oracle

    rng = np.random.default_rng(9)
    points = rng.uniform(-50, 50, (20_000, d))
    queries = rng.uniform(-60, 60, (9_000, d))
    tree = NearestTree(points)
    assert tree._original is not None  # enough points: the tree holds them in Z-order
    distances, indices = tree.nearest(queries, 1.0)
    expected, expected_index = cKDTree(points).query(queries, distance_upper_bound=1.0)
    assert np.array_equal(distances, expected) and np.array_equal(indices, expected_index)
    d5, i5 = tree.neighbourhoods(queries, 5, None)
    e5, ei5 = cKDTree(points).query(queries, k=5)
    assert np.array_equal(d5, e5) and np.array_equal(i5, ei5)
    assert np.array_equal(np.linalg.norm(points[i5[:, 0]] - queries, axis=1), d5[:, 0])


@pytest.mark.parametrize(("n", "d"), [(40_000, 3), (70_001, 2), (5_000, 3), (300_001, 3)])
def test_z_order_is_morton_order_then_index(n: int, d: int) -> None:
    """z_order against a plain Morton code (each coordinate's bits interleaved one by one), across its chunks."""
    from pointalign.core.registration.nearest import z_order

    rng = np.random.default_rng(n)
    points = np.round(rng.normal(size=(n, d)) * [40.0, 3.0, 0.5][:d], 3)  # repeated values too
    index_bits = (n - 1).bit_length()
    bits = min(21 if d == 3 else 32, (64 - index_bits) // d)
    low, high = points.min(axis=0), points.max(axis=0)
    scale = (2.0**bits - 1.0) / float((high - low).max())
    code = np.zeros(n, dtype=np.uint64)
    for axis in range(d):
        x = ((points[:, axis] - low[axis]) * scale).astype(np.uint64)
        for bit in range(bits):
            code |= ((x >> np.uint64(bit)) & np.uint64(1)) << np.uint64(d * bit + axis)
    expected = np.lexsort((np.arange(n), code))
    assert np.array_equal(z_order(points), expected)


@pytest.mark.parametrize("d", [2, 3])
def test_the_spreading_steps_dropped_change_no_code(d: int) -> None:
    """z_order drops the leading steps that leave every value of its bits as it is (16 bits or fewer in 3-D):
    for every bit count, the steps kept spread every value (all of them up to 16 bits) as all the steps do."""
    from pointalign.core.registration.nearest import _SPREAD, _needed

    most, steps = _SPREAD[d]

    def spread(values: np.ndarray, chosen: tuple[tuple[int, int], ...]) -> np.ndarray:
        for shift, mask in chosen:
            values = (values | (values << np.uint64(shift))) & np.uint64(mask)
        return values

    rng = np.random.default_rng(d)
    dropped = []
    for bits in range(1, most + 1):
        top = 1 << bits
        values = np.arange(top, dtype=np.uint64) if bits <= 16 else rng.integers(0, top, 100_000, dtype=np.uint64)
        values = np.concatenate([values, np.array([(1 << bits) - 1], dtype=np.uint64)])
        kept = _needed(steps, bits)
        assert kept == steps[len(steps) - len(kept) :]  # only leading steps go
        assert np.array_equal(spread(values, kept), spread(values, steps)), bits
        dropped.append(len(steps) - len(kept))
    assert dropped[13] >= 1 and dropped[-1] == 0  # 14 bits (1M points in 3-D) skip one; all bits, none
