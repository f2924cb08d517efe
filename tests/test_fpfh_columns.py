"""FPFH on (3, P) columns and the dense weighted sum give the same bits as the (P, 3) formulation with
np.einsum, np.cross, np.linalg.norm and the rank-by-rank sparse sum (kept here as the oracle); normals on
cache-sized chunks the same bits as on one block."""

from __future__ import annotations

import itertools

import numpy as np

from pointalign.core.registration.features import BINS, _bin, estimate_normals, fpfh, narrower, neighbourhoods


def _pair_features_rows(p1, n1, p2, n2):  # type: ignore[no-untyped-def]
    dp = p2 - p1
    f4 = np.linalg.norm(dp, axis=1)
    safe = np.where(f4 > 0, f4, 1.0)
    angle1 = np.einsum("ij,ij->i", n1, dp) / safe
    angle2 = np.einsum("ij,ij->i", n2, dp) / safe
    swap = np.arccos(np.clip(np.abs(angle1), 0, 1)) > np.arccos(np.clip(np.abs(angle2), 0, 1))
    a = np.where(swap[:, None], n2, n1)
    b = np.where(swap[:, None], n1, n2)
    dp = np.where(swap[:, None], -dp, dp)
    f3 = np.where(swap, -angle2, angle1)
    v = np.cross(dp, a)
    v_norm = np.linalg.norm(v, axis=1)
    ok = (f4 > 0) & (v_norm > 0)
    v = v / np.where(v_norm > 0, v_norm, 1.0)[:, None]
    w = np.cross(a, v)
    f2 = np.einsum("ij,ij->i", v, b)
    f1 = np.arctan2(np.einsum("ij,ij->i", w, b), np.einsum("ij,ij->i", a, b))
    zero = ~ok
    return np.where(zero, 0.0, f1), np.where(zero, 0.0, f2), np.where(zero, 0.0, f3)


def _fpfh_rows(points, normals, found):  # type: ignore[no-untyped-def]
    """The formulation before the columns (pointalign 0.1): every pair at once, the sum rank by rank."""
    n = points.shape[0]
    distances, indices = found
    present = np.isfinite(distances)
    counts = present.sum(axis=1)
    rows, cols = np.nonzero(present[:, 1:])
    cols = cols + 1
    neighbour = indices[rows, cols]
    spfh = np.zeros((n, 3 * BINS))
    f1, f2, f3 = _pair_features_rows(points[rows], normals[rows], points[neighbour], normals[neighbour])
    increment = 100.0 / np.maximum(counts[rows] - 1, 1)
    for block, values, (low, high) in ((0, f1, (-np.pi, np.pi)), (1, f2, (-1.0, 1.0)), (2, f3, (-1.0, 1.0))):
        flat = rows * 3 * BINS + block * BINS + _bin(values, low, high)
        spfh += np.bincount(flat, weights=increment, minlength=n * 3 * BINS).reshape(n, -1)
    squared = distances[rows, cols] ** 2
    keep = squared > 0
    rows, neighbour, weight = rows[keep], neighbour[keep], 1.0 / squared[keep]
    order = np.lexsort((neighbour, rows))
    rows, neighbour, weight = rows[order], neighbour[order], weight[order]
    weighted = np.zeros((n, 3 * BINS))
    if rows.size:
        starts = np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]])
        rank = np.arange(rows.size) - np.repeat(starts, np.diff(np.r_[starts, rows.size]))
        by_rank = np.argsort(rank, kind="stable")
        edges = np.searchsorted(rank[by_rank], np.arange(int(rank.max()) + 2))
        for lo, hi in itertools.pairwise(edges):
            pick = by_rank[lo:hi]
            weighted[rows[pick]] += weight[pick, None] * spfh[neighbour[pick]]
    sums = weighted.reshape(n, 3, BINS).sum(axis=2)
    scale = np.where(sums != 0, 100.0 / np.where(sums != 0, sums, 1.0), 0.0)
    feature = weighted * np.repeat(scale, BINS, axis=1) + spfh
    feature[counts <= 1] = 0.0
    return feature


def _surface(rng: np.random.Generator, n: int, scale: float) -> np.ndarray:
    u, v = rng.uniform(-1, 1, (2, n))
    points = np.column_stack([u, v, 0.3 * np.sin(3 * u) * np.cos(2 * v)]) + rng.normal(0, 0.003, (n, 3))
    return points * scale


def test_columns_and_dense_sum_give_the_same_bits_as_the_rows() -> None:
    rng = np.random.default_rng(12)
    for n, scale, radius, duplicates in ((3000, 1.0, 0.25, 0), (2000, 1e-3, 2.5e-4, 300), (400, 50.0, 20.0, 40),
                                         (6, 1.0, 5.0, 2), (1, 1.0, 1.0, 0)):  # fmt: skip
        points = _surface(rng, n, scale)
        points[:duplicates] = points[n - duplicates :]  # repeated points: neighbours at distance 0
        found = neighbourhoods(points, radius, 100)
        normals = estimate_normals(points, 0.4 * radius, 30, found=narrower(found, 0.4 * radius, 30))
        ours = fpfh(points, normals, radius, 100, found=found)
        assert ours.tobytes() == _fpfh_rows(points, normals, found).tobytes()
        assert n < 10 or np.count_nonzero(ours) > ours.size // 10  # real histograms, not zeros


def _normals_one_block(points, radius, max_nn):  # type: ignore[no-untyped-def]
    """Normals with every neighbourhood at once (the formulation before the chunks)."""
    distances, indices = neighbourhoods(points, radius, max_nn)
    valid = np.isfinite(distances)
    count = valid.sum(axis=1)
    safe = np.where(valid, indices, 0)
    neighbours = points[safe] * valid[..., None]
    mean = neighbours.sum(axis=1) / np.maximum(count, 1)[:, None]
    centred = (points[safe] - mean[:, None, :]) * valid[..., None]
    normals = np.linalg.eigh(np.einsum("nki,nkj->nij", centred, centred))[1][:, :, 0].copy()
    normals[count < 3] = np.array([0.0, 0.0, 1.0])
    normals[np.einsum("ij,ij->i", normals, points - points.mean(axis=0)) < 0] *= -1.0
    return normals


def test_normals_on_chunks_give_the_same_bits_as_one_block() -> None:
    rng = np.random.default_rng(13)
    for n, radius in ((5000, 0.1), (3001, 0.05), (40, 1.0), (2, 1.0)):
        points = _surface(rng, n, 1.0)
        points[: n // 10] = points[n - n // 10 :]
        for max_nn in (30, 7):
            ours = estimate_normals(points, radius, max_nn)
            assert ours.tobytes() == _normals_one_block(points, radius, max_nn).tobytes()
            found = neighbourhoods(points, radius, max_nn)
            assert estimate_normals(points, radius, max_nn, found=found).tobytes() == ours.tobytes()
