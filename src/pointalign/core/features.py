"""Normals and FPFH descriptors (Rusu et al. 2009), computed as Open3D's ComputeFPFHFeature does.

Neighbourhoods are hybrid searches (at most ``max_nn`` neighbours within ``radius``) on one k-d tree
(core.nearest); every per-pair quantity is vectorised, histograms are built with bincount and the
neighbours' weighted sum with a sorted ``np.add.reduceat``.
"""

from __future__ import annotations

import itertools

import numpy as np

from .nearest import NearestTree
from .transform import FloatArray

BINS = 11
_PAIRS_PER_BLOCK = 1 << 20  # point pairs processed at once: bounds the temporaries to ~200 MB


Neighbourhood = tuple[np.ndarray, np.ndarray]  # (distances, indices), (N, k), nearest first; missing: inf, N


def neighbourhoods(points: FloatArray, radius: float, max_nn: int) -> Neighbourhood:
    """Every point's hybrid neighbourhood in ``points`` (itself first, at distance 0)."""
    return NearestTree(points).neighbourhoods(points, max_nn, radius)


def narrower(found: Neighbourhood, radius: float, max_nn: int) -> Neighbourhood:
    """The hybrid neighbourhood (``max_nn``, ``radius``) inside a wider one (as many or more neighbours, a
    radius as large or larger) of the same N points: its first ``max_nn`` columns, those nearer than
    ``radius`` (the tree's bound is strict), the same neighbours in the same order as their own search."""
    distances, indices = found[0][:, :max_nn], found[1][:, :max_nn]
    missing = distances >= radius
    return np.where(missing, np.inf, distances), np.where(missing, found[1].shape[0], indices)


def estimate_normals(
    points: FloatArray, radius: float, max_nn: int = 30, found: Neighbourhood | None = None
) -> FloatArray:
    """Unit normals from the covariance of each hybrid neighbourhood (smallest-eigenvalue vector),
    oriented away from the cloud's centroid so that two scans of one surface agree in sign.
    ``found``: the neighbourhoods already searched (``neighbourhoods(points, radius, max_nn)``)."""
    tree = NearestTree(points) if found is None else None
    normals = np.empty_like(points)
    step = max(1, _PAIRS_PER_BLOCK // max_nn)
    for start in range(0, points.shape[0], step):  # blocks of points: (block, max_nn, 3) temporaries
        block = points[start : start + step]
        if tree is not None:
            distances, indices = tree.neighbourhoods(block, max_nn, radius)
        else:
            distances, indices = found[0][start : start + step], found[1][start : start + step]  # type: ignore[index]
        valid = np.isfinite(distances)
        count = valid.sum(axis=1)
        safe = np.where(valid, indices, 0)
        neighbours = points[safe] * valid[..., None]
        mean = neighbours.sum(axis=1) / np.maximum(count, 1)[:, None]
        centred = (points[safe] - mean[:, None, :]) * valid[..., None]
        covariance = np.einsum("nki,nkj->nij", centred, centred)
        _, vectors = np.linalg.eigh(covariance)
        normals[start : start + step] = vectors[:, :, 0]
        normals[start : start + step][count < 3] = np.array([0.0, 0.0, 1.0])
    outward = np.einsum("ij,ij->i", normals, points - points.mean(axis=0)) < 0
    normals[outward] *= -1.0
    return normals


def _pair_features(p1, n1, p2, n2):  # type: ignore[no-untyped-def]
    """Open3D's ComputePairFeatures, for arrays of pairs: (f1, f2, f3, f4) of shape (P,) each."""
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


def _bin(values: FloatArray, low: float, high: float) -> np.ndarray:
    index = np.floor(BINS * (values - low) / (high - low)).astype(np.int64)
    return np.clip(index, 0, BINS - 1)


def fpfh(
    points: FloatArray, normals: FloatArray, radius: float, max_nn: int = 100, found: Neighbourhood | None = None
) -> FloatArray:
    """(N, 33) FPFH descriptors, as Open3D computes them (rows here, columns there). ``found``: the
    neighbourhoods already searched (``neighbourhoods(points, radius, max_nn)``)."""
    n = points.shape[0]
    distances, indices = found if found is not None else neighbourhoods(points, radius, max_nn)
    # Column 0 is the point itself (distance 0), as in Open3D's loop that starts at k = 1.
    present = np.isfinite(distances)
    counts = present.sum(axis=1)
    rows, cols = np.nonzero(present[:, 1:])
    cols = cols + 1
    neighbour = indices[rows, cols]
    spfh = np.zeros((n, 3 * BINS))
    step = max(1, _PAIRS_PER_BLOCK // max_nn)
    edges = np.searchsorted(rows, np.arange(0, n + step, step))  # rows are sorted: each block's pairs
    for start, lo, hi in zip(range(0, n, step), edges[:-1], edges[1:], strict=False):
        r, nb = rows[lo:hi], neighbour[lo:hi]
        f1, f2, f3 = _pair_features(points[r], normals[r], points[nb], normals[nb])
        increment = 100.0 / np.maximum(counts[r] - 1, 1)
        m = min(step, n - start)
        for block, values, (low, high) in ((0, f1, (-np.pi, np.pi)), (1, f2, (-1.0, 1.0)), (2, f3, (-1.0, 1.0))):
            flat = (r - start) * 3 * BINS + block * BINS + _bin(values, low, high)
            spfh[start : start + m] += np.bincount(flat, weights=increment, minlength=m * 3 * BINS).reshape(m, -1)
    # FPFH(p) = SPFH(p) + normalised sum of neighbours' SPFH weighted by 1 / squared distance.
    squared = distances[rows, cols] ** 2
    keep = squared > 0
    rows, neighbour, weight = rows[keep], neighbour[keep], 1.0 / squared[keep]
    order = np.lexsort((neighbour, rows))  # each point's neighbours by index, as a canonical sparse row holds them
    rows, neighbour, weight = rows[order], neighbour[order], weight[order]
    # The weighted sum over each point's neighbours, in index order: the same additions, in the same order,
    # as the sparse (N x N) by (N x 33) product it replaces (scipy's csr_matvecs), so the same bits. Pass r
    # adds every point's r-th neighbour: vectorised over the points, each temporary at most (N, 33).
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


def descriptor_matches(source_features: FloatArray, target_features: FloatArray) -> tuple[np.ndarray, np.ndarray]:
    """(forward, mutual): each source descriptor's nearest target descriptor, and whether that target's
    nearest source descriptor is the same one (a mutual match)."""
    forward = NearestTree(target_features).nearest(source_features)[1]
    backward = NearestTree(source_features).nearest(target_features)[1]
    return forward, backward[forward] == np.arange(source_features.shape[0])


def ratio_matches(
    source_features: FloatArray, target_features: FloatArray, ratio: float
) -> tuple[np.ndarray, np.ndarray]:
    """Lowe's (2004) ratio test: (i, j) where target j is source i's nearest descriptor and clearly
    nearer than the second nearest (d1 < ratio * d2)."""
    distances, indices = NearestTree(target_features).neighbourhoods(source_features, 2, None)
    keep = distances[:, 0] < ratio * distances[:, 1]
    return np.flatnonzero(keep), indices[keep, 0]
