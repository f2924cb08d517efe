"""Normals and FPFH descriptors (Rusu et al. 2009), computed as Open3D's ComputeFPFHFeature does.

Neighbourhoods are hybrid searches (at most ``max_nn`` neighbours within ``radius``) on one k-d tree
(core.registration.nearest); every per-pair quantity is vectorised, histograms are built with bincount and the
neighbours' weighted sum pass by pass over index-sorted neighbours. Descriptor matches come from a float32
matrix product, the near ties from the k-d tree (the tree's answers, at a fraction of its cost).
"""

from __future__ import annotations

import numpy as np

from ..geometry.transform import FloatArray
from .nearest import NearestTree

BINS = 11
_PAIRS_PER_BLOCK = 1 << 20  # point pairs processed at once: bounds the temporaries to ~200 MB
_NORMALS_CHUNK = 1 << 15  # (point, neighbour) pairs whose covariances are formed at once: in cache
_FPFH_PAIRS_PER_BLOCK = 1 << 15  # the pair features' block: its thirty (P,) temporaries stay in cache (2x faster)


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
        chunk = max(1, _NORMALS_CHUNK // max_nn)  # the covariances on cache-sized chunks of the block
        for first in range(0, distances.shape[0], chunk):
            valid = np.isfinite(distances[first : first + chunk])
            count = valid.sum(axis=1)
            safe = np.where(valid, indices[first : first + chunk], 0)
            gathered = points[safe]  # (chunk, max_nn, 3), gathered once
            mean = (gathered * valid[..., None]).sum(axis=1) / np.maximum(count, 1)[:, None]
            centred = (gathered - mean[:, None, :]) * valid[..., None]
            covariance = np.einsum("nki,nkj->nij", centred, centred)
            _, vectors = np.linalg.eigh(covariance)
            into = normals[start + first : start + first + count.shape[0]]
            into[:] = vectors[:, :, 0]
            into[count < 3] = np.array([0.0, 0.0, 1.0])
    outward = np.einsum("ij,ij->i", normals, points - points.mean(axis=0)) < 0
    normals[outward] *= -1.0
    return normals


def _dot(a: FloatArray, b: FloatArray) -> FloatArray:
    """Row-wise dot products of (3, P) arrays, as ``np.einsum("ij,ij->i")`` sums the (P, 3) ones: x and z
    first, then y (the order its vectorised loop adds them in; the same bits)."""
    return (a[0] * b[0] + a[2] * b[2]) + a[1] * b[1]


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Cross products of (3, P) arrays: the products and differences ``np.cross`` forms, in its order."""
    out = np.empty_like(a)
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        np.multiply(a[j], b[k], out=out[i])
        out[i] -= a[k] * b[j]
    return out


def _norm(a: FloatArray) -> FloatArray:
    """Lengths of (3, P) columns, summed in order as ``np.linalg.norm(axis=1)`` sums (P, 3) rows."""
    return np.sqrt((a[0] * a[0] + a[1] * a[1]) + a[2] * a[2])


def _pair_features(p1, n1, p2, n2):  # type: ignore[no-untyped-def]
    """Open3D's ComputePairFeatures, for arrays of pairs given as (3, P) columns (x, y, z rows, each
    contiguous: a third of the time of (P, 3) rows): (f1, f2, f3) of shape (P,) each."""
    dp = p2 - p1
    f4 = _norm(dp)
    safe = np.where(f4 > 0, f4, 1.0)
    angle1 = _dot(n1, dp) / safe
    angle2 = _dot(n2, dp) / safe
    swap = np.arccos(np.clip(np.abs(angle1), 0, 1)) > np.arccos(np.clip(np.abs(angle2), 0, 1))
    a = np.where(swap, n2, n1)
    b = np.where(swap, n1, n2)
    dp = np.where(swap, -dp, dp)
    f3 = np.where(swap, -angle2, angle1)
    v = _cross(dp, a)
    v_norm = _norm(v)
    ok = (f4 > 0) & (v_norm > 0)
    v = v / np.where(v_norm > 0, v_norm, 1.0)
    w = _cross(a, v)
    f2 = _dot(v, b)
    f1 = np.arctan2(_dot(w, b), _dot(a, b))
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
    rows = np.nonzero(present[:, 1:])[0]
    neighbour = indices[:, 1:][present[:, 1:]]  # row by row, as the nonzero rows
    spfh = np.zeros((n, 3 * BINS))
    columns, normal_columns = points.T.copy(), normals.T.copy()  # (3, N): each coordinate contiguous
    step = max(1, _FPFH_PAIRS_PER_BLOCK // max_nn)  # rows per block (a row's pairs are never split)
    edges = np.searchsorted(rows, np.arange(0, n + step, step))  # rows are sorted: each block's pairs
    for start, lo, hi in zip(range(0, n, step), edges[:-1], edges[1:], strict=False):
        r, nb = rows[lo:hi], neighbour[lo:hi]
        f1, f2, f3 = _pair_features(
            columns.take(r, axis=1), normal_columns.take(r, axis=1), columns.take(nb, axis=1),
            normal_columns.take(nb, axis=1),
        )  # fmt: skip
        increment = 100.0 / np.maximum(counts[r] - 1, 1)
        m = min(step, n - start)
        for block, values, (low, high) in ((0, f1, (-np.pi, np.pi)), (1, f2, (-1.0, 1.0)), (2, f3, (-1.0, 1.0))):
            flat = (r - start) * 3 * BINS + block * BINS + _bin(values, low, high)
            spfh[start : start + m] += np.bincount(flat, weights=increment, minlength=m * 3 * BINS).reshape(m, -1)
    # FPFH(p) = SPFH(p) + normalised sum of neighbours' SPFH weighted by 1 / squared distance.
    weighted = _weighted_sum(spfh, distances, indices, present)
    sums = weighted.reshape(n, 3, BINS).sum(axis=2)
    scale = np.where(sums != 0, 100.0 / np.where(sums != 0, sums, 1.0), 0.0)
    feature = weighted * np.repeat(scale, BINS, axis=1) + spfh
    feature[counts <= 1] = 0.0
    return feature


_ROWS_PER_BLOCK = 1 << 16  # points whose neighbours' weighted sum is formed at once: (block, k) temporaries


def _weighted_sum(spfh: FloatArray, distances: FloatArray, indices: np.ndarray, present: np.ndarray) -> FloatArray:
    """Each point's sum of its neighbours' SPFH (not itself, nor points at distance 0), weighted by
    1 / squared distance, added in the neighbours' index order: the same additions, in the same order, as
    the sparse (N x N) by (N x 33) product it replaces (scipy's csr_matvecs, a canonical row holding its
    columns by index), so the same bits. Pass c adds the c-th neighbour by index of every point that has more
    than c: the rows ranked by their count, a prefix of them per pass, each temporary (block, 33)."""
    n, width = spfh.shape
    k = distances.shape[1] - 1  # column 0: the point itself
    padded = np.vstack([spfh, np.zeros((1, width))])  # row N: the missing neighbours' zeros
    weighted = np.zeros_like(spfh)
    for start in range(0, n, _ROWS_PER_BLOCK):
        block = slice(start, start + _ROWS_PER_BLOCK)
        squared = distances[block, 1:] ** 2
        keep = present[block, 1:] & (squared > 0)
        count = keep.sum(axis=1)
        rank = np.argsort(-count, kind="stable")  # the rows by neighbour count, most first
        # each row's neighbours by index, and their columns: one sort of integer (index, column) keys, a
        # fifth of an argsort's time (the missing, index N, last)
        key = np.where(keep, indices[block, 1:], n)[rank].astype(np.int64) * k + np.arange(k)
        key.sort(axis=1)
        column = key % k
        neighbour = (key // k).T.copy()  # transposed: pass c reads row c of each, contiguous
        weight = np.where(keep, 1.0 / np.where(keep, squared, 1.0), 0.0)[rank]
        weight = np.take_along_axis(weight, column, axis=1).T.copy()
        ranked = count[rank]
        into = np.zeros((ranked.shape[0], width))
        term = np.empty_like(into)
        for c, m in enumerate(np.searchsorted(-ranked, -np.arange(int(ranked.max(initial=0))), side="left")):
            t = term[:m]  # the rows with more than c neighbours
            np.take(padded, neighbour[c, :m], axis=0, out=t)
            t *= weight[c, :m, None]
            into[:m] += t
        weighted[block][rank] = into
    return weighted


def descriptor_matches(source_features: FloatArray, target_features: FloatArray) -> tuple[np.ndarray, np.ndarray]:
    """(forward, mutual): each source descriptor's nearest target descriptor, and whether that target's
    nearest source descriptor is the same one (a mutual match)."""
    if source_features.shape[0] == 0 or target_features.shape[0] == 0:
        forward = NearestTree(target_features).nearest(source_features)[1]
        backward = NearestTree(source_features).nearest(target_features)[1]
    else:
        a, b = (np.ascontiguousarray(f, dtype=np.float64) for f in (source_features, target_features))
        forward, backward = _nearest_rows(a, b), _nearest_rows(b, a)
    return forward, backward[forward] == np.arange(source_features.shape[0])


_MATCH_BLOCK = 1 << 21  # descriptor distances formed at once (float32: 8 MB)
# float32's error on |a|^2 + |b|^2 - 2 a.b, for 33 dimensions: below 40 units of 2^-24 of |a|^2 + |b|^2 (the
# dot product's 33 roundings, the conversions, the sums), so within twice that of the smallest, a row has every
# descriptor that may be its nearest
_MATCH_MARGIN = 1e-5


def _nearest_rows(a: FloatArray, b: FloatArray) -> np.ndarray:
    """Each row of ``a``'s nearest row of ``b``: the k-d tree's answer (``NearestTree(b).nearest(a)``) at a
    sixth of its CPU. The squared distances come from a float32 matrix product in blocks; a row whose
    second-nearest lies within the product's error of its nearest (equal descriptors: isolated points' zeros,
    copies) is asked of the tree, so a tie is broken as the tree breaks it and every answer is the tree's,
    whatever BLAS's threads or kernel."""
    a32, b32 = a.astype(np.float32), b.astype(np.float32) * np.float32(-2.0)  # x2: exact, one pass fewer
    na, nb = np.einsum("ij,ij->i", a, a), np.einsum("ij,ij->i", b, b)
    offset = nb.astype(np.float32)
    top = float(nb.max())
    out = np.empty(a.shape[0], dtype=np.intp)
    unsure = []
    step = max(1, _MATCH_BLOCK // b.shape[0])
    for start in range(0, a.shape[0], step):
        rows = slice(start, start + step)
        d = a32[rows] @ b32.T
        d += offset  # |b|^2 - 2 a.b: the squared distances less each row's |a|^2
        nearest = d.argmin(axis=1)
        index = np.arange(d.shape[0])
        low = d[index, nearest]
        d[index, nearest] = np.inf
        second = d.min(axis=1) if d.shape[1] > 1 else np.full(d.shape[0], np.inf, dtype=np.float32)
        within = second - low <= np.float32(_MATCH_MARGIN) * (na[rows] + top).astype(np.float32)
        out[rows] = nearest
        unsure.append(start + np.flatnonzero(within))
    ask = np.concatenate(unsure)
    if ask.size:
        out[ask] = NearestTree(b).nearest(a[ask])[1]
    return out


def ratio_matches(
    source_features: FloatArray, target_features: FloatArray, ratio: float
) -> tuple[np.ndarray, np.ndarray]:
    """Lowe's (2004) ratio test: (i, j) where target j is source i's nearest descriptor and clearly
    nearer than the second nearest (d1 < ratio * d2)."""
    distances, indices = NearestTree(target_features).neighbourhoods(source_features, 2, None)
    keep = distances[:, 0] < ratio * distances[:, 1]
    return np.flatnonzero(keep), indices[keep, 0]
