"""The measurements that say whether a registered pose is supported by the data (numpy only).

Each function takes arrays the registration already has (nearest-neighbour distances, matched points,
normals) and returns one unitless number; the thresholds and the verdict live in the pipeline.
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry.transform import FloatArray
from ..robust.ransac import log_tail_bound
from ..statistics.bounded_median import median_within

AGREEING_NORMALS_DEG = 30.0  # two surface normals within this angle (either sign) describe one surface
CORE_RESIDUAL = 0.5  # pairs within this share of the inlier distance coincide (core_stability)


def overlap(distances: FloatArray, distance: float) -> float | None:
    """Share of the query points within ``distance`` of the other cloud (Open3D's fitness); None for none."""
    return float(np.mean(distances <= distance)) if distances.size else None


def residual_sharpness(residuals: FloatArray, distance: float) -> float | None:
    """Median inlier residual over the inlier distance.

    Inside the overlap of a right pose the residuals sit at the noise and sampling level, far below the
    inlier distance; a pose where surfaces only cross or slide over one another spreads them over the
    whole ball (points uniform in a ball of radius d have a median distance of 0.79 d, uniform near a
    plane 0.5 d). None when there are no inliers.
    """
    middle = median_within(np.asarray(residuals, dtype=np.float64), distance)  # np.median's float, no copy
    return middle / distance if middle is not None else None


def residual_spread(residuals: FloatArray, distance: float, quantile: float = 0.75) -> float | None:
    """Upper quartile of the inlier residuals over the inlier distance.

    At a right pose the residuals follow the sampling law: at worst (two independent uniform samplings of one
    surface) the nearest-neighbour law, a Rayleigh, whose upper quartile is 1.41 times its median (0.475 of a
    3-spacing inlier distance); where the surfaces cross, or only partly coincide (a sharp core and a rest
    spread evenly), the residuals are uniform up to the inlier distance, upper quartile 0.75. The upper
    quartile separates the two laws better than the median (Rayleigh to uniform 1.58 against 1.49), and a
    partial coincidence moves it first. None when there are no inliers.
    """
    inside = np.asarray(residuals, dtype=np.float64)
    inside = inside[inside <= distance]
    return float(np.quantile(inside, quantile)) / distance if inside.size else None


def normal_agreement(source_normals: FloatArray, target_normals: FloatArray) -> float | None:
    """Share of matched pairs whose unit normals agree within ``AGREEING_NORMALS_DEG`` (either sign:
    normals estimated without a viewpoint have no reliable orientation). A pose where points lie close
    but the surfaces cross (a mirrored or flipped scan) fails it."""
    if source_normals.shape[0] == 0:
        return None
    cosine = np.abs(np.einsum("ij,ij->i", source_normals, target_normals))
    return float(np.mean(cosine >= math.cos(math.radians(AGREEING_NORMALS_DEG))))


def basin_curvature(points: FloatArray, normals: FloatArray) -> tuple[float | None, FloatArray]:
    """How sharply the point-to-plane cost rises along its flattest direction, relative to its steepest.

    The cost sum ((R p + t - q) . n)^2 near the optimum is quadratic with Hessian J^T J, J's rows
    [p x n, n] (Chen & Medioni 1992's linearisation; Gelfand et al. 2003 use its eigenvalues to find the
    motions ICP cannot fix). Points are centred and scaled to unit rms radius so that rotations and
    translations compare. Returns (smallest / largest eigenvalue, the flattest 6-vector motion
    (rotation vector, translation) in those units); a plane gives 0 (it slides within itself), a
    corridor nearly 0, an object or a room with several wall directions much more. None for < 6 pairs.
    """
    if points.shape[0] < 6:
        return None, np.zeros(6)
    centred = points - points.mean(axis=0)
    radius = float(np.sqrt(np.mean(np.einsum("ij,ij->i", centred, centred))))
    if radius <= 0:
        return None, np.zeros(6)
    jacobian = np.hstack([np.cross(centred / radius, normals), normals])
    values, vectors = np.linalg.eigh(jacobian.T @ jacobian / points.shape[0])
    if values[-1] <= 0:
        return None, np.zeros(6)
    return float(max(values[0], 0.0) / values[-1]), vectors[:, 0]


def core_stability(points: FloatArray, normals: FloatArray, residuals: FloatArray, cosines: FloatArray) -> float | None:
    """How well the pairs that lie on each other with agreeing normals fix the pose, against all the pairs that lie
    on each other: the basin curvature (above) of the pairs within ``CORE_RESIDUAL`` of the inlier distance
    (``residuals``, over it) whose normals agree (``cosines``, absolute), over the same of every pair that close.

    At a right pose the close pairs are one surface seen twice: their normals agree wherever the surface is, and
    the agreeing part fixes the pose as all of them do (a ratio near 1; a narrow overlap's edge, where residuals
    grow, is out of both). At a wrong pose where surfaces cross or slide, close pairs with disagreeing normals lie
    on the structures that would fix the pose (the cross walls of a slid corridor, the turned body of a dragon),
    and the agreeing rest is flatter: the ratio falls. None when there is nothing to compare (fewer than 6 such
    pairs, or no curvature)."""
    close = residuals <= CORE_RESIDUAL
    whole = basin_curvature(points[close], normals[close])[0]
    if whole is None or whole <= 0:
        return None
    core = close & (cosines >= math.cos(math.radians(AGREEING_NORMALS_DEG)))
    curvature = basin_curvature(points[core], normals[core])[0]
    return None if curvature is None else float(curvature / whole)


def free_space_violations(
    moved_directions_distances: FloatArray, seen_distances: FloatArray, margin: float
) -> float | None:
    """Share of the moved points that lie in front of what the other scanner saw along the same ray:
    space it looked through, where no surface can be. ``moved_directions_distances`` are the moved
    points' ranges from that scanner, ``seen_distances`` the range of the other scan's point nearest in
    direction (NaN where no point of the scan lies in that direction); ``margin`` absorbs noise."""
    seen = np.isfinite(seen_distances)
    if not seen.any():
        return None
    return float(np.mean(moved_directions_distances[seen] < seen_distances[seen] - margin))


def log10_false_alarms(inliers: int, pairs: int, sample_size: int, hypotheses: int, p_chance: float) -> float:
    """log10 of the expected number of hypotheses that chance alone would give this many inliers (the
    a-contrario NFA of Moisan & Stival 2004, as RANSAC's stop test uses it): below 0 is significant."""
    extra = inliers - sample_size
    if extra <= 0:
        return 0.0
    bound = log_tail_bound(pairs - sample_size, extra, p_chance)
    return (math.log(max(hypotheses, 1)) + bound) / math.log(10.0)
