"""Ambiguity by construction: the poses the scene's symmetry allows, tried after ICP.

Every confident wrong answer of issue #22 was a pose about 180 degrees from the truth, and the true pose was
never among the hypotheses the feature search produced: a plane, a corridor, a cylinder or a nearly symmetric
room lies on itself turned half a turn about one of its principal axes, so nothing the search visits says so.
Here the rivals are made instead of waited for: the final pose composed with a 180-degree turn about each
principal axis of the overlap (through its centroid) and about ``--up``, each refined by the same two ICP
levels. A rival that lands away from the final pose (more than ``DISTINCT_DEG``) and fits about as well
(fitness at least ``MIN_RIVAL_FITNESS`` of the best's, residual sharpness within ``MAX_SHARPNESS_GAP``), or
fits more of the source (``BETTER_FITNESS``) with a mean inlier residual within ``MAX_RESIDUAL_GAP_BETTER`` of the
final pose's, makes the verdict ``ambiguous``. docs/verification.md: how the bounds were measured on right poses.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ...core.estimators.constrained import axes as up_axes
from ...core.geometry.transform import Transform, rotation_difference_deg
from ...core.registration.verification_signals import overlap, residual_sharpness

MIN_RIVAL_FITNESS = 0.80  # a turned rival fitting at least this share of the best's fitness ties with it
MAX_SHARPNESS_GAP = 0.05  # ... with a median residual (over the inlier distance) at most this much larger
# A rival that fits more of the source than the final pose has more support than it; only how close its points lie
# speaks against it, judged over all its inliers: the mean inlier residual (over the inlier distance), not the
# median. A right pose lies closer than its rival at every quantile; a mirror image laid on a nearly symmetric
# street has a sharp core (the ground) and an even rest, and its turned rival the same rest: its median is +0.067
# worse, its mean +0.033, its upper quartile +0.021. Right poses' rivals that fit more: mean +0.089 (PCL's office
# keypoints; median +0.099), +0.086 under --model yaw, and more (low-overlap crops, +0.112 at a median of +0.105).
# The bound is about the geometric middle of 0.033 and 0.086 (docs/verification.md, "A rival that fits more").
BETTER_FITNESS = 1.0
MAX_RESIDUAL_GAP_BETTER = 0.054
DISTINCT_DEG = 20.0  # a rival that ICP brings back within this of the final pose is the final pose
# After the coarse ICP level a rival whose grid fitness is below this share of the final pose's cannot tie
# (0.80 at the fine level): it skips the fine level. On the real pairs most rivals stop here (0.2-0.65 fine),
# which keeps the check at a fraction of the registration's time; the symmetric scenes measure 0.9-1.1.
HOPELESS = 0.6
# Before any ICP: a half turn about an axis of symmetry lays the overlap on itself, so the turned pose's grid
# fitness is already most of the final pose's; a turn that leaves less than this share cannot become a tie
# (the symmetric scenes of tests/test_symmetry.py start at 0.5 or more), and its two ICP levels are not run.
UNTURNED_HOPELESS = 0.3
_PROBES = 6000  # source points each pose is measured on (strided: deterministic)
_MIN_OVERLAP_POINTS = 30


@dataclass(frozen=True)
class SymmetryRival:
    """The closest turned rival: its fitness over the best's, its sharpness minus the best's (inf where the check
    stopped before the fine level), the angle."""

    fitness_ratio: float
    sharpness_gap: float
    degrees: float
    axis: str  # "principal 1..3" or "up"
    residual_gap: float = np.inf  # its mean inlier residual minus the best's, over the inlier distance

    @property
    def close(self) -> bool:
        """It fits about as well and is about as sharp (the median)."""
        return self.fitness_ratio >= MIN_RIVAL_FITNESS and self.sharpness_gap <= MAX_SHARPNESS_GAP

    @property
    def ties(self) -> bool:
        return self.close or (self.fitness_ratio >= BETTER_FITNESS and self.residual_gap <= MAX_RESIDUAL_GAP_BETTER)


def half_turn(axis: np.ndarray, centre: np.ndarray) -> Transform:
    """The 180-degree turn about ``axis`` (a unit vector) through ``centre``: R = 2 a a^T - I."""
    rotation = 2.0 * np.outer(axis, axis) - np.eye(3)
    return Transform(rotation, centre - rotation @ centre, 1.0)


def turn_axes(overlap_points: np.ndarray, up: str) -> list[tuple[str, np.ndarray]]:
    """The overlap's principal axes (largest spread first) and the ``up`` axis unless it is one of them."""
    centred = overlap_points - overlap_points.mean(axis=0)
    _, _, vh = np.linalg.svd(centred, full_matrices=False)
    found = [(f"principal {k + 1}", vh[k]) for k in range(3)]
    vertical = np.zeros(3)
    vertical[up_axes(up)[2]] = 1.0
    if all(abs(float(axis @ vertical)) < np.cos(np.radians(DISTINCT_DEG)) for _, axis in found):
        found.append(("up", vertical))
    return found


def _measure(probe: np.ndarray, pose: Transform, tree: Any, distance: float) -> tuple[float, float | None, float]:
    """(fitness, residual sharpness, mean inlier residual over the inlier distance) of ``pose`` on the source
    probes at the inlier distance."""
    found = tree.nearest(pose.apply(probe), distance)[0]
    inliers = found[found <= distance]
    mean = float(inliers.mean()) / distance if inliers.size and distance > 0 else np.inf
    return overlap(found, distance) or 0.0, residual_sharpness(found, distance), mean


def closest_rival(
    source: np.ndarray,
    transform: Transform,
    target_tree: Any,
    distance: float,
    icp: Any,
    up: str,
    visited: list[tuple[str, Transform]] | None = None,
) -> SymmetryRival | None:
    """The turned rival of ``transform`` closest to tying with it, or None (no overlap to turn about, or
    every rival ICP brought back to the final pose or found hopeless). ``icp`` is the pipeline's two levels:
    ``icp.grid_fitness(pose)``, ``icp.coarse(start) -> (pose, state)``, ``icp.fine(state) -> Transform``.
    ``visited`` (calibration, pipeline/verify/recording.py): every distinct rival, refined by both levels even
    where the check stopped early, is appended as (axis, pose); the answer is the same with or without it."""
    probe = source[:: max(1, -(-source.shape[0] // _PROBES))]
    moved = transform.apply(probe)
    near = np.isfinite(target_tree.nearest(moved, distance)[0])
    if int(near.sum()) < _MIN_OVERLAP_POINTS:
        return None
    best_fitness, best_sharpness, best_mean = _measure(probe, transform, target_tree, distance)
    if best_fitness <= 0 or best_sharpness is None:
        return None
    inside = moved[near]
    centre = inside.mean(axis=0)
    closest: SymmetryRival | None = None
    grid_best = icp.grid_fitness(transform)
    for name, axis in turn_axes(inside, up):
        start = half_turn(axis, centre).compose(transform)
        start_ratio = icp.grid_fitness(start) / grid_best if grid_best > 0 else 0.0
        if start_ratio < UNTURNED_HOPELESS:
            found = SymmetryRival(start_ratio, np.inf, rotation_difference_deg(start, transform), name)
            closest = found if closest is None or _closer(found, closest) else closest
            if visited is not None:
                _visit(visited, name, icp.fine(icp.coarse(start)[1]), transform)
            continue
        coarse, state = icp.coarse(start)
        if rotation_difference_deg(coarse, transform) <= DISTINCT_DEG:
            continue
        grid_ratio = icp.grid_fitness(coarse) / grid_best if grid_best > 0 else 0.0
        if grid_ratio < HOPELESS:
            found = SymmetryRival(grid_ratio, np.inf, rotation_difference_deg(coarse, transform), name)
            closest = found if closest is None or _closer(found, closest) else closest
            if visited is not None:
                _visit(visited, name, icp.fine(state), transform)
            continue
        rival = icp.fine(state)
        if visited is not None:
            _visit(visited, name, rival, transform)
        degrees = rotation_difference_deg(rival, transform)
        if degrees <= DISTINCT_DEG:
            continue
        fitness, sharpness, mean = _measure(probe, rival, target_tree, distance)
        if sharpness is None:
            continue
        found = SymmetryRival(fitness / best_fitness, sharpness - best_sharpness, degrees, name, mean - best_mean)
        if closest is None or _closer(found, closest):
            closest = found
    return closest


def _visit(visited: list[tuple[str, Transform]], name: str, rival: Transform, final: Transform) -> None:
    if rotation_difference_deg(rival, final) > DISTINCT_DEG:
        visited.append((name, rival))


def _closer(a: SymmetryRival, b: SymmetryRival) -> bool:
    """A tying rival before one that does not; then the higher fitness."""
    return (a.ties, a.fitness_ratio) > (b.ties, b.fitness_ratio)
