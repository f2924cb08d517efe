"""Residual statistics: the numbers a user reads to decide whether to trust an alignment."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..geometry.transform import FloatArray, Transform


@dataclass(frozen=True)
class ResidualStats:
    count: int
    rmse: float | None  # None over no residuals: a statistic of nothing is not 0
    mean: float | None
    median: float | None
    p95: float | None
    max: float | None

    def to_dict(self) -> dict[str, float | int | None]:
        return asdict(self)


def pair_residuals(transform: Transform, source: FloatArray, target: FloatArray) -> FloatArray:
    """Euclidean distances ``|target_i - T(source_i)|``."""
    diff = transform.apply(source)
    diff -= target
    return np.sqrt(np.einsum("ij,ij->i", diff, diff))


# From this many residuals the percentiles and the mean square are found in one pass of cache-sized blocks
# (core.statistics.order_statistics: the same numbers as np.percentile and np.mean(r * r), without their copies).
_BLOCKED_FROM = 1 << 18


def residual_stats(residuals: FloatArray) -> ResidualStats:
    r = np.asarray(residuals, dtype=np.float64)
    if r.size == 0:
        return ResidualStats(0, None, None, None, None, None)
    if r.ndim == 1 and r.size >= _BLOCKED_FROM and r.flags.c_contiguous:
        from .order_statistics import linear_percentiles, mean_of_squares

        median, p95 = linear_percentiles(r, (50.0, 95.0))
        mean_square = mean_of_squares(r)
    else:
        from .plain_order import percentiles

        median, p95 = percentiles(r, (50.0, 95.0))
        mean_square = float(np.mean(r * r))
    return ResidualStats(
        count=int(r.size),
        rmse=float(np.sqrt(mean_square)),
        mean=float(np.mean(r)),
        median=float(median),
        p95=float(p95),
        max=float(np.max(r)),
    )
