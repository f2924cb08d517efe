"""Batched closed-form fits on minimal samples, and the cheap tests that reject a sample before it is fitted."""

from __future__ import annotations

import numpy as np

from ..geometry.transform import FloatArray
from .constrained import CONSTRAINED_MODELS, batched_fit, horizontal_extent, planar_equivalent

# A sample triangle thinner than this (twice its area over its longest edge squared, i.e. about the
# sine of its smallest angle) fixes the rotation about its long axis badly: skip it.
_THIN_TRIANGLE = 1e-3


def distinct_indices(samples: np.ndarray) -> np.ndarray:
    """Rows of a (B, m) index array whose m indices are all different."""
    m = samples.shape[1]
    ok = np.ones(samples.shape[0], dtype=bool)
    for a in range(m):
        for b in range(a + 1, m):
            ok &= samples[:, a] != samples[:, b]
    return ok


def _edges(points: FloatArray) -> FloatArray:
    """Lengths of the m(m-1)/2 edges of each (B, m, d) sample."""
    m = points.shape[1]
    pairs = [(a, b) for a in range(m) for b in range(a + 1, m)]
    diff = np.stack([points[:, a] - points[:, b] for a, b in pairs], axis=1)
    return np.sqrt(np.einsum("bed,bed->be", diff, diff))


def consistent_edges(xs: FloatArray, ys: FloatArray, model: str, threshold: float) -> np.ndarray:
    """Samples whose edge lengths could come from inliers of a ``model`` transform.

    If two pairs both lie within ``threshold`` of the transform, a rigid motion changes the distance
    between them by at most 2 * threshold (the idea of Open3D's CorrespondenceCheckerBasedOnEdgeLength,
    made exact for the inlier bound); for a similarity, the intervals of scale that each edge allows
    must overlap.
    """
    if model == "translation" or xs.shape[1] < 2:
        return np.ones(xs.shape[0], dtype=bool)
    if model in CONSTRAINED_MODELS:  # rotations about up keep lengths as a rigid motion (or a similarity) does
        model = "similarity" if model == "yaw-similarity" else "rigid"
    dx = _edges(xs)
    dy = _edges(ys)
    slack = 2.0 * threshold
    if model == "rigid":
        return np.all(np.abs(dy - dx) <= slack, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        low = np.max((dy - slack) / dx, axis=1)
        high = np.min((dy + slack) / dx, axis=1)
    return (dx.min(axis=1) > 0) & (high > 0) & (low <= high)


def _length(a: FloatArray, b: FloatArray) -> FloatArray:
    diff = a - b
    return np.sqrt(np.einsum("bd,bd->b", diff, diff))


def plausible_samples(x: FloatArray, y: FloatArray, samples: np.ndarray, model: str, threshold: float) -> np.ndarray:
    """Indices into ``samples`` (B, m) of those worth fitting: distinct pairs whose edges pass
    :func:`consistent_edges`. For a rigid model each edge is tested on the survivors of the one
    before, so the bulk of random samples costs one edge, not all of them."""
    keep = np.flatnonzero(distinct_indices(samples))
    m = samples.shape[1]
    if model not in ("rigid", "yaw", "planar") or m < 2:
        chosen = samples[keep]
        ok = consistent_edges(x[chosen], y[chosen], model, threshold)
        return keep[ok]
    slack = 2.0 * threshold
    for a in range(m):
        for b in range(a + 1, m):
            if keep.size == 0:
                return keep
            ia, ib = samples[keep, a], samples[keep, b]
            ok = np.abs(_length(y[ia], y[ib]) - _length(x[ia], x[ib])) <= slack
            keep = keep[ok]
    return keep


def well_shaped(xs: FloatArray, ys: FloatArray, model: str = "rigid", up: str = "z") -> np.ndarray:
    """Samples that are not (nearly) coincident or, in 3-D, collinear on either side; for a rotation
    about ``up``, not on one vertical line."""
    ok = np.ones(xs.shape[0], dtype=bool)
    if xs.shape[2] == 3 and model in CONSTRAINED_MODELS:
        for p in (xs, ys):
            ok &= horizontal_extent(p, up) > _THIN_TRIANGLE * _edges(p).max(axis=1)
        return ok
    for p in (xs, ys):
        edges = _edges(p)
        longest = edges.max(axis=1)
        ok &= longest > 0
        if p.shape[2] == 3 and p.shape[1] == 3:
            twice_area = np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
            ok &= twice_area > _THIN_TRIANGLE * longest * longest
    return ok


def fit_samples(xs: FloatArray, ys: FloatArray, model: str, up: str = "z") -> tuple[FloatArray, FloatArray, FloatArray]:
    """Closed-form (Umeyama 1991) fits of B samples at once: rotations (B, d, d), translations (B, d), scales (B,)."""
    b, _, d = xs.shape
    model = planar_equivalent(model, d, up)
    if model in CONSTRAINED_MODELS:
        return batched_fit(xs, ys, model, up)
    mx = xs.mean(axis=1)
    my = ys.mean(axis=1)
    if model == "translation":
        return np.broadcast_to(np.eye(d), (b, d, d)), my - mx, np.ones(b)
    xc = xs - mx[:, None, :]
    yc = ys - my[:, None, :]
    cross = np.einsum("bmi,bmj->bij", yc, xc)  # eq. (38), up to the 1/m that cancels
    u, s, vh = np.linalg.svd(cross)
    signs = np.ones((b, d))
    signs[:, -1] = np.sign(np.linalg.det(u) * np.linalg.det(vh))  # eq. (39)
    signs[signs == 0] = 1.0
    rotations = np.einsum("bij,bj,bjk->bik", u, signs, vh)  # eq. (40)
    scales = np.ones(b)
    if model == "similarity":
        variance = np.einsum("bmi,bmi->b", xc, xc)
        with np.errstate(divide="ignore", invalid="ignore"):
            scales = np.einsum("bi,bi->b", s, signs) / variance  # eq. (42)
    translations = my - scales[:, None] * np.einsum("bij,bj->bi", rotations, mx)  # eq. (41)
    return rotations, translations, scales


_RESIDUAL_BLOCK = 1 << 16  # hypotheses x pairs formed at once in 3-D: the (block,) temporaries stay in cache


def squared_residuals(
    rotations: FloatArray, translations: FloatArray, scales: FloatArray, x: FloatArray, y: FloatArray
) -> FloatArray:
    """(B, N) squared distances ``|y - (s R x + t)|^2`` for B hypotheses."""
    linear = rotations * scales[:, None, None]
    if x.shape[1] == 3 and x.flags.c_contiguous and y.flags.c_contiguous:  # the einsums' order known (below)
        return _squared_residuals_3d(linear, translations, x, y)
    predicted = np.einsum("bij,nj->bni", linear, x) + translations[:, None, :]
    predicted -= y[None, :, :]
    return np.einsum("bni,bni->bn", predicted, predicted)


def _squared_residuals_3d(linear: FloatArray, translations: FloatArray, x: FloatArray, y: FloatArray) -> FloatArray:
    """The 3-D case one coordinate at a time, on blocks of hypotheses that stay in cache: 3.7x less CPU than
    the (B, N, 3) einsums it replaces, and the same bits (their vectorised loop adds the three terms of
    each sum as (first + third) + second for C-ordered points; so does this, and
    tests/test_ransac_residuals.py checks it). Strided points keep the einsums, which add in another order."""
    b, n = linear.shape[0], x.shape[0]
    xs, ys = x.T.copy(), y.T.copy()  # (3, N): each coordinate contiguous
    out = np.empty((b, n))
    step = max(1, _RESIDUAL_BLOCK // max(n, 1))
    for start in range(0, b, step):
        part, shift = linear[start : start + step], translations[start : start + step]
        parts = []
        for i in range(3):
            p = part[:, i, 0, None] * xs[0]
            p += part[:, i, 2, None] * xs[2]
            p += part[:, i, 1, None] * xs[1]
            p += shift[:, i, None]
            p -= ys[i]
            p *= p
            parts.append(p)
        parts[0] += parts[2]
        parts[0] += parts[1]
        out[start : start + step] = parts[0]
    return out
