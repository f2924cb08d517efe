"""Weighted first and second moments of a pair of point sets, with few passes over the data."""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np

from ...errors import InputError
from ..statistics.passes import populated, recycling_active, release, row_strided, rows_of
from .transform import FloatArray

# Rows of the strided sample that estimates where the data are and how far they spread.
_REFERENCE_SAMPLE = 256
# Raw second moments lose about eps * (|centroid| / spread)^2 to cancellation; past this offset
# ratio the data are first shifted to a reference point near their centroid.
_SHIFT_RATIO = 8.0
# Width of the rows of the reshaped view used for the shift (see _shifted).
_SHIFT_BLOCK = 1024
# Rows of a strided view copied at a time by rowwise (the elementwise results do not depend on it).
_STRIDED_BLOCK = 1 << 16


@dataclass(frozen=True)
class Moments:
    """Centroids and covariances of source (x) and target (y), weighted by w.

    ``cross`` is Umeyama's (1991) eq. (38), ``sum w (y - mu_y)(x - mu_x)^T / sum w``.
    """

    count: int
    weight_sum: float
    mean_source: FloatArray
    mean_target: FloatArray
    cov_source: FloatArray
    cov_target: FloatArray
    cross: FloatArray
    magnitude: float  # largest absolute coordinate, the scale that rounding errors are relative to


# Weights are relative (only their ratios matter); beyond this one times a squared coordinate near the coordinates'
# own limit (1e50) comes near float64's 1.8e308.
WEIGHT_LIMIT = 1e100


def real_array(values: object, name: str) -> FloatArray:
    """``values`` as float64, refusing complex numbers (numpy would drop their imaginary parts, with only a
    warning), naming the argument."""
    array = np.asarray(values)
    if array.dtype.kind == "c":
        raise InputError(
            f"{name}: complex numbers (dtype {array.dtype}), whose imaginary parts would be lost: give real ones"
        )
    return np.asarray(array, dtype=np.float64)


def as_point_pairs(
    source: object, target: object, weights: object | None
) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    """Validate shapes and weights at the API boundary; return float64 arrays."""
    x = real_array(source, "source")
    y = real_array(target, "target")
    if x.ndim != 2 or y.ndim != 2:
        raise InputError(f"points must be (N, d) arrays, got shapes {x.shape} and {y.shape}")
    if x.shape != y.shape:
        raise InputError(f"source and target must have the same shape, got {x.shape} and {y.shape}")
    if x.shape[1] < 1:
        raise InputError("points need at least one coordinate")
    w = None
    if weights is not None:
        w = real_array(weights, "weights").reshape(-1)
        if w.shape[0] != x.shape[0]:
            raise InputError(f"expected {x.shape[0]} weights, got {w.shape[0]}")
        bad = ~(np.isfinite(w) & (w >= 0))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InputError(f"weight of pair {i} is {float(w[i])!r}: weights must be finite and >= 0")
        huge = w > WEIGHT_LIMIT
        if huge.any():
            i = int(np.flatnonzero(huge)[0])
            raise InputError(
                f"weight of pair {i} is {float(w[i])!r}: weights are relative, and one beyond {WEIGHT_LIMIT:g} "
                "overflows the weighted sums (scale the weights down)"
            )
    return x, y, w


_ONES: list[weakref.ref] = []  # the last vector of ones handed out, while someone holds it


def ones(n: int) -> FloatArray:
    """A read-only vector of ``n`` ones, the same array while one is held: the unit weights of an
    unweighted fit (BLAS sums ``ones @ x`` in its own order, so the sums need the vector itself), shared
    by the fit and its adjustment instead of a fresh 80 MB each per 10M pairs."""
    held = _ONES[0]() if _ONES else None
    if held is not None and held.shape == (n,):
        return held
    vector = populated(n)
    vector.fill(1.0)
    vector.flags.writeable = False
    _ONES[:] = [weakref.ref(vector)]
    return vector


def _shifted(points: FloatArray, offset: FloatArray) -> FloatArray:
    """``points - offset``, fast (``rowwise``)."""
    return rowwise(np.subtract, points, offset)


def rowwise(ufunc: np.ufunc, points: FloatArray, offset: FloatArray, out: FloatArray | None = None) -> FloatArray:
    """``ufunc(points, offset)`` for (n, d) points and one d-vector (into ``out``, which may be ``points``),
    fast: numpy's broadcast over rows of d values runs a d-long inner loop (10M points: 0.45 s), so the
    bulk is viewed as rows of ``_SHIFT_BLOCK`` points against a tiled offset (0.05 s). The same numbers."""
    n, d = points.shape
    out = np.empty((n, d)) if out is None else out
    if not points.flags.c_contiguous and n > _STRIDED_BLOCK:  # a view of a wider table: block by block
        for start in range(0, n, _STRIDED_BLOCK):
            end = min(n, start + _STRIDED_BLOCK)
            rowwise(ufunc, np.ascontiguousarray(points[start:end]), offset, out[start:end])
        return out
    bulk = (n // _SHIFT_BLOCK) * _SHIFT_BLOCK
    src = np.ascontiguousarray(points)
    if bulk:
        ufunc(
            src[:bulk].reshape(-1, d * _SHIFT_BLOCK),
            np.tile(offset, _SHIFT_BLOCK),
            out=out[:bulk].reshape(-1, d * _SHIFT_BLOCK),
        )
    ufunc(src[bulk:], offset, out=out[bulk:])
    return out


def _reference(points: FloatArray) -> tuple[FloatArray, FloatArray]:
    """A reference point near the centroid (the origin when the data already surround it)."""
    sample = points[:: max(1, points.shape[0] // _REFERENCE_SAMPLE)]
    centre = sample.mean(axis=0)
    spread = float(np.sqrt(((sample - centre) ** 2).sum(axis=1).mean()))
    if float(np.linalg.norm(centre)) <= _SHIFT_RATIO * spread:
        return np.zeros(points.shape[1]), points
    return centre, _shifted(points, centre)


def _second_moments(left: FloatArray, right: FloatArray) -> FloatArray:
    """``left^T right`` as one matrix-vector product per column: BLAS gemv streams an (N, d) array
    several times faster than gemm does for this tall, thin shape."""
    d = right.shape[1]
    out = np.empty((left.shape[1], d))
    for b in range(d):
        out[:, b] = left.T @ right[:, b]
    return out


def _views_of_c_ordered(x: FloatArray, y: FloatArray) -> bool:
    """Strided views that the pairs use case (core.statistics.passes.recycling) takes as C-ordered sides; elsewhere
    (trajectories, clouds) views keep the sums they always had."""
    if x.flags.c_contiguous and y.flags.c_contiguous:
        return False
    return recycling_active() and row_strided(x) and row_strided(y)


def _strided_moments(
    w: FloatArray, x: FloatArray, y: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """``(w @ x, w @ y, x^T x, y^T y, y^T x)`` of unit weights ``w`` and two strided views (the sides of one table
    of pairs) with the bits of C-ordered sides. BLAS's gemv sums the rows of a strided matrix in another order
    (``w @ x``), so each side is copied in turn into one C-ordered buffer; the column products (one strided
    column at a time, summed in order whatever the strides) are taken on the buffer where they can, which
    reads half the memory of the view. The buffer is then released (core.statistics.passes.recycling: the adjustment's
    residuals take it)."""
    buffer = populated(x.shape)
    rows_of(buffer)[:] = rows_of(x)
    sum_x, xx, yx = w @ buffer, _second_moments(buffer, buffer), _second_moments(y, buffer)
    rows_of(buffer)[:] = rows_of(y)
    sum_y, yy = w @ buffer, _second_moments(buffer, buffer)
    release(buffer)
    return sum_x, sum_y, xx, yy, yx


def weighted_moments(source: FloatArray, target: FloatArray, weights: FloatArray | None) -> Moments:
    """Centroids and (cross-)covariances of the two sets.

    Coordinates of 1e6-1e7 (UTM, ECEF) keep their precision: such data are shifted to a reference
    point near their centroid before any product is formed.
    """
    n = source.shape[0]
    ref_x, x = _reference(source)
    ref_y, y = _reference(target)
    if weights is None:
        count = n
        w = ones(n)
        wx, wy = x, y
    else:
        count = int(np.count_nonzero(weights))
        w = weights
        wx, wy = x * w[:, None], y * w[:, None]
    weight_sum = float(w.sum())
    if not weight_sum > 0:
        raise InputError("all weights are zero")
    if weights is None and _views_of_c_ordered(x, y):
        sum_x, sum_y, xx, yy, yx = _strided_moments(w, x, y)
    else:
        sum_x, sum_y = w @ x, w @ y
        xx, yy, yx = _second_moments(wx, x), _second_moments(wy, y), _second_moments(wy, x)
    mean_x = sum_x / weight_sum
    mean_y = sum_y / weight_sum
    cov_x = xx / weight_sum - np.outer(mean_x, mean_x)
    cov_y = yy / weight_sum - np.outer(mean_y, mean_y)
    cross = yx / weight_sum - np.outer(mean_y, mean_x)
    if not (np.all(np.isfinite(cov_x)) and np.all(np.isfinite(cov_y)) and np.all(np.isfinite(cross))):
        raise InputError("points contain NaN or infinite coordinates")
    magnitude = float(
        max(np.abs(ref_x + mean_x).max(), np.abs(ref_y + mean_y).max(), np.sqrt(max(cov_x.trace(), cov_y.trace())))
    )
    return Moments(
        count=count,
        weight_sum=weight_sum,
        mean_source=ref_x + mean_x,
        mean_target=ref_y + mean_y,
        cov_source=0.5 * (cov_x + cov_x.T),
        cov_target=0.5 * (cov_y + cov_y.T),
        cross=cross,
        magnitude=magnitude,
    )
