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
from ..statistics.plain_order import median as plain_median
from ..statistics.plain_order import quantile as linear_quantile

AGREEING_NORMALS_DEG = 30.0  # two surface normals within this angle (either sign) describe one surface
CORE_RESIDUAL = 0.5  # pairs within this share of the inlier distance coincide (core_stability)
CORNER_PLANES = 3  # three planes that are not parallel fix a pose: every room and street corner has them
PLANE_TOLERANCE = 0.25  # of the inlier distance: a plane's points lie this close to it (a curved patch spreads wider)
MIN_REST = 0.05  # share of each cloud off those planes below which there is nothing else to compare
_PLANE_CANDIDATES = 128  # each plane is the best of this many (a strided sample of the points left) ...
_PLANE_SCORED = 2048  # ... scored on a strided sample of this many of them (a dominant plane holds hundreds)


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
    return linear_quantile(inside, quantile) / distance if inside.size else None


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


def normal_offset(points: FloatArray, others: FloatArray, normals: FloatArray, distance: float) -> float | None:
    """Median offset of the overlapping pairs along the second cloud's normals (``points`` minus ``others``,
    ``normals`` at ``others``), over the inlier distance.

    A nearest-point residual (``residual_sharpness``) is mostly the sampling: two scans of one surface sampled
    at different places are a fraction of a spacing apart along it (0.17-0.34 of a 3-spacing inlier distance by
    the sampling law) whatever the pose does across it. The offset along the normal leaves that out: at a right
    pose it is the scans' noise and misfit; where two curved patches only touch (a low-overlap pose laid on the
    wrong part of the other scan) the pairs off the line of contact stand off the surface, up to the inlier
    distance (spread evenly across that slab: 0.5). None when there are no pairs."""
    if points.shape[0] == 0:
        return None
    offsets = np.abs(np.einsum("ij,ij->i", points - others, normals))
    return plain_median(offsets, overwrite_input=True) / distance  # np.median's float, without numpy.ma


def surface_roughness(points: FloatArray, neighbours: FloatArray, normals: FloatArray, distance: float) -> float | None:
    """Median offset along ``normals`` (at ``points``) of each point's nearest other point of its own cloud
    (``neighbours``), over the inlier distance: the scan's own noise across its surface. Two scans of one surface
    at a right pose stand off each other by about as much (each pair is two noisy samples, as a point and its
    neighbour are), so ``normal_offset``'s bound rises with it on a noisy scanner. None when there are no points."""
    if points.shape[0] == 0:
        return None
    offsets = np.abs(np.einsum("ij,ij->i", neighbours - points, normals))
    return plain_median(offsets, overwrite_input=True) / distance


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


def _plane_distances(points: FloatArray, normals: FloatArray, offsets: FloatArray) -> FloatArray:
    """|p . n - offset| for every point (rows) and plane (columns), by elementwise products: the same bits
    whatever the BLAS threads."""
    dots = points[:, :1] * normals[:, 0]
    dots += points[:, 1:2] * normals[:, 1]
    dots += points[:, 2:3] * normals[:, 2]
    dots -= offsets
    return np.abs(dots, out=dots)


def _on_plane(
    points: FloatArray, normals: FloatArray, normal: FloatArray, offset: float, tolerance: float, cos: float
) -> np.ndarray:
    """Which points lie within ``tolerance`` of the plane with their normals within ``acos(cos)`` of its."""
    near = _plane_distances(points, normal[None, :], np.array([offset]))[:, 0] <= tolerance
    return near & (_plane_distances(normals, normal[None, :], np.zeros(1))[:, 0] >= cos)


def dominant_planes(
    points: FloatArray, normals: FloatArray, tolerance: float, count: int = CORNER_PLANES
) -> list[tuple[FloatArray, float]]:
    """Up to ``count`` planes (unit normal, offset) found in turn, each the one most of the points left lie on:
    the candidates are a strided sample of those points with their normals, a point lies on a plane within
    ``tolerance`` with its normal within ``AGREEING_NORMALS_DEG`` of the plane's (either sign), counted on a
    strided sample of the points left; the best is refitted to all its points (their centroid and smallest
    principal direction) and they are left out of the next. Deterministic: the first of equal counts wins."""
    cos = math.cos(math.radians(AGREEING_NORMALS_DEG))
    left = np.arange(points.shape[0])
    found: list[tuple[FloatArray, float]] = []
    while len(found) < count and left.size >= 6:
        p, n = points[left], normals[left]
        candidates = left[:: max(1, -(-left.size // _PLANE_CANDIDATES))]
        scored = left[:: max(1, -(-left.size // _PLANE_SCORED))]
        plane_normals = normals[candidates]
        offsets = np.einsum("ij,ij->i", points[candidates], plane_normals)
        aligned = _plane_distances(normals[scored], plane_normals, np.zeros(candidates.size)) >= cos  # |cosine|
        on = (_plane_distances(points[scored], plane_normals, offsets) <= tolerance) & aligned
        best = int(np.argmax(on.sum(axis=0)))
        members = p[_on_plane(p, n, plane_normals[best], float(offsets[best]), tolerance, cos)]
        centre = members.mean(axis=0)
        spread = np.einsum("ij,ik->jk", members - centre, members - centre)
        normal = np.linalg.eigh(spread)[1][:, 0]
        keep = _on_plane(p, n, normal, float(centre @ normal), tolerance, cos)
        if not keep.any():
            break
        found.append((normal, float(centre @ normal)))
        left = left[~keep]
    return found


def beyond_planes(
    points: FloatArray, normals: FloatArray, clouds: tuple[FloatArray, ...], distance: float
) -> float | None:
    """How much of the coincidence lies beyond the overlap's three dominant planes, against how much of the
    scenes does: the share of the pairs that lie on each other (``points``, their ``normals``: the target's
    side of the pairs within ``CORE_RESIDUAL`` of the inlier ``distance``) farther than ``PLANE_TOLERANCE`` of
    it from every one of the ``CORNER_PLANES`` planes most of them lie on, over the same share of each of
    ``clouds`` (samples of both clouds, in one frame), the smaller.

    Three planes that are not parallel fix a pose, and any two scenes with a floor and two walls (or a street,
    ground and two facades) share them: when they explain the whole coincidence while each scene has more
    (furniture, other walls), the data do not say the two are one scene (two rooms sharing a corner: 0.05-0.07).
    At a right pose the overlap is the same scene and holds its share of the rest (the real pairs: 0.69-1.0;
    a narrow crop's band of a curved surface from 0.5: it lies on no plane that closely). None when nothing is
    measured: fewer than 6 pairs, or a smaller share than ``MIN_REST`` of a cloud off the planes (the scenes are
    those planes: a plane, a corridor; basin curvature and the symmetric rivals judge them)."""
    if points.shape[0] < 6:
        return None
    tolerance = PLANE_TOLERANCE * distance
    planes = dominant_planes(points, normals, tolerance)
    if not planes:
        return None
    plane_normals = np.array([n for n, _ in planes])
    offsets = np.array([o for _, o in planes])

    def off(cloud: FloatArray) -> float:
        return float(np.mean(_plane_distances(cloud, plane_normals, offsets).min(axis=1) > tolerance))

    rest = min(off(cloud) for cloud in clouds)
    return None if rest < MIN_REST else off(points) / rest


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
