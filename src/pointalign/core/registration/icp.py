"""Iterative closest point: point-to-point (Besl & McKay 1992, each step the closed form of Arun/
Umeyama) and point-to-plane (Chen & Medioni 1992, linearised), with robust weights and a
correspondence distance that may shrink; numpy and one k-d tree (core.registration.nearest)."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..estimators.closed_form import transform_from_moments
from ..estimators.constrained import axes
from ..geometry.moments import weighted_moments
from ..geometry.transform import FloatArray, Transform
from .nearest import NearestTree
from .tracked_nearest import TrackedNearest

_ROTATION_TOL = 1e-7  # radians per step
_TRANSLATION_TOL = 1e-7  # relative to max_distance per step
SHRINK = 0.6  # factor applied to the correspondence distance each time the estimate settles
_COARSE_RMSE = 1e-4  # relative rmse change that settles a level above the final distance
_CYCLE = 8  # an rmse seen again within this many steps means the iteration cycles: settled


@dataclass(frozen=True)
class IcpStep:
    iteration: int
    max_distance: float
    fitness: float
    rmse: float


@dataclass(frozen=True)
class IcpResult:
    transform: Transform
    iterations: int
    converged: bool
    max_distance: float  # the final correspondence distance
    fitness: float  # source points with a target within max_distance, over all source points
    rmse: float  # over those inlier correspondences
    history: tuple[IcpStep, ...] = field(default=())
    levels: tuple[int, ...] = ()  # iterations of each level when several ran one after another (coarse, fine)


def _weights(residuals: FloatArray, max_distance: float, weighting: str, trim: float) -> FloatArray:
    if weighting == "none":
        return np.ones_like(residuals)
    if weighting == "trimmed":
        keep = max(3, int(np.ceil(trim * residuals.size)))
        if keep >= residuals.size:
            return np.ones_like(residuals)
        cut = np.partition(residuals, keep - 1)[keep - 1]
        return (residuals <= cut).astype(np.float64)
    if weighting == "huber":  # full weight up to a third of the distance, then 1/r
        return np.minimum(1.0, (max_distance / 3.0) / np.maximum(residuals, 1e-300))
    u = residuals / max_distance  # Tukey's biweight: smoothly from 1 at r = 0 to 0 at max_distance
    return np.where(u < 1.0, (1.0 - u * u) ** 2, 0.0)


def _point_to_plane_step(
    x: FloatArray, y: FloatArray, normals: FloatArray, w: FloatArray, model: str = "rigid", up: str = "z"
) -> Transform:
    """One Gauss-Newton step of sum w ((R x + t - y) . n)^2 with R ~ I + [a]x: solve the 6x6 system.

    For ``yaw`` the rotation vector a is restricted to the up axis (a 4x4 system: a_v, t); for
    ``planar`` also t_v = 0 (3x3): the same linearisation with the fixed columns left out."""
    a = np.hstack([np.cross(x, normals), normals])
    b = np.einsum("ij,ij->i", y - x, normals)
    if model in ("yaw", "planar"):
        h1, h2, v = axes(up)
        free = [v, 3, 4, 5] if model == "yaw" else [v, 3 + h1, 3 + h2]
        reduced = _solve_weighted(a[:, free], b, w)
        full = np.zeros(6)
        full[free] = reduced
        return _step_transform(full)
    return _step_transform(_solve_weighted(a, b, w))


def _solve_weighted(a: FloatArray, b: FloatArray, w: FloatArray) -> FloatArray:
    aw = a * w[:, None]
    lhs = aw.T @ a
    rhs = aw.T @ b
    try:
        return np.asarray(np.linalg.solve(lhs, rhs), dtype=np.float64)
    except np.linalg.LinAlgError:
        return np.asarray(np.linalg.lstsq(lhs, rhs, rcond=None)[0], dtype=np.float64)


def _step_transform(delta: FloatArray) -> Transform:
    """The rigid motion of a linearised step (rotation vector, translation), the rotation made exact."""
    angle = float(np.linalg.norm(delta[:3]))
    if angle > 0:
        k = delta[:3] / angle
        skew = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        rotation = np.eye(3) + np.sin(angle) * skew + (1 - np.cos(angle)) * skew @ skew
    else:
        rotation = np.eye(3)
    return Transform(rotation, delta[3:])


def icp(
    source: FloatArray,
    target: FloatArray,
    init: Transform,
    max_distance: float,
    *,
    method: str = "point",
    target_normals: Any = None,  # (M, d) array, or anything indexed like one (normals[indices])
    target_tree: NearestTree | None = None,
    model: str = "rigid",
    up: str = "z",
    iterations: int = 50,
    weighting: str = "tukey",
    trim: float = 0.9,
    final_distance: float | None = None,
    relative_rmse: float = 1e-6,
    reciprocal: bool = False,
) -> IcpResult:
    """Refine ``init`` so that ``source`` lies on ``target``.

    The correspondence distance starts at ``max_distance``; each time the estimate settles it shrinks
    by ``SHRINK``, down to ``final_distance`` (default: no shrinking).
    Converged when a step moves the estimate by less than 1e-7 (radians, and relative to the
    distance) and the rmse changes by less than ``relative_rmse``.
    ``reciprocal``: only mutually nearest pairs (as the similarity models always do): a source point past
    the edge of the target's surface pairs with the edge, whose nearest source point is another one.
    """
    if method == "plane" and target_normals is None:
        raise ValueError("point-to-plane ICP needs target normals")
    tree = target_tree if target_tree is not None else NearestTree(target)
    # the source's nearest target points, step after step: only the queries a step may have changed are searched
    tracked = TrackedNearest(tree)
    transform = init
    distance = max_distance
    floor = final_distance if final_distance is not None else max_distance
    history: list[IcpStep] = []
    converged = False
    recent: deque[float] = deque(maxlen=_CYCLE)
    n = source.shape[0]
    # Rigid: the mutual test asks the fixed source's tree for the target points taken into the source's frame
    # (the same distances as to the moved source), tracked from step to step, instead of a tree of the moved
    # source each step. A matched target point's nearest source point is within the search distance, so the
    # bounded search finds it. It asks every target point: not for a target many times the source (a strided sample).
    tracks = reciprocal and model == "rigid" and target.shape[0] <= 2 * source.shape[0]
    back_tracked = TrackedNearest(NearestTree(source)) if tracks else None
    for iteration in range(1, iterations + 1):
        moved = transform.apply(source)
        found, index = tracked.nearest(moved, distance)
        inlier = np.isfinite(found)
        if reciprocal or model in ("similarity", "yaw-similarity"):
            # Reciprocal pairs only: with one-way nearest neighbours, source points past the overlap
            # pull inwards and the scale shrinks step after step towards zero.
            if back_tracked is not None:
                back = back_tracked.nearest(transform.inverse().apply(target), distance)[1][index[inlier]]
            else:
                back = NearestTree(moved).nearest(target[index[inlier]])[1]
            keep = np.zeros(n, dtype=bool)
            keep[np.flatnonzero(inlier)[back == np.flatnonzero(inlier)]] = True
            inlier = keep
        count = int(inlier.sum())
        if count < 3:
            break
        residual = found[inlier]
        rmse = float(np.sqrt(np.mean(residual * residual)))
        history.append(IcpStep(iteration, distance, count / n, rmse))
        w = _weights(residual, distance, weighting, trim)
        matched = target[index[inlier]]
        if method == "plane":
            normals = target_normals[index[inlier]]  # type: ignore[index]
            step = _point_to_plane_step(moved[inlier], matched, normals, w, model, up)
            updated = step.compose(transform)
        else:
            moments = weighted_moments(source[inlier], matched, w if np.any(w > 0) else None)
            updated = transform_from_moments(moments, model, up=up)
        change_rotation = float(np.linalg.norm(updated.rotation - transform.rotation))
        change_translation = float(np.linalg.norm(updated.translation - transform.translation)) / max(distance, 1e-300)
        transform = updated
        # Settled: the step is tiny, or the rmse repeats one of the last few (correspondences
        # flipping back and forth in a short cycle, common with point-to-plane).
        # Above the final distance the estimate only has to be good enough for the next, tighter one.
        final_level = distance <= floor * (1 + 1e-12)
        tolerance = (relative_rmse if final_level else _COARSE_RMSE) * max(rmse, 1e-300)
        settled = (change_rotation < _ROTATION_TOL and change_translation < _TRANSLATION_TOL) or any(
            abs(earlier - rmse) <= tolerance for earlier in recent
        )
        recent.append(rmse)
        if settled:
            if final_level:
                converged = True
                break
            distance = max(floor, distance * SHRINK)  # settled at this distance: tighten it
            recent.clear()
    moved = transform.apply(source)
    found, _ = tracked.nearest(moved, distance)
    inlier = np.isfinite(found)
    fitness = float(inlier.mean()) if n else 0.0
    rmse = float(np.sqrt(np.mean(found[inlier] ** 2))) if inlier.any() else 0.0
    return IcpResult(transform, len(history), converged, distance, fitness, rmse, tuple(history))
