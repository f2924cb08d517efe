"""A cheap look at a pair before its registration: is there a pose under which the two scans' surfaces
coincide at all?

A pair that does not overlap is the most expensive kind for the two-cloud pipeline: RANSAC finds some
consensus in chance matches, and every distinct pose then goes through coarse and fine ICP and the
verification (the refusal search) before the pair is refused; 10-160 s on the bunny where a good edge takes
2-17. The screen runs on what each scan already has (its grid, normals and FPFH, the pair's descriptor
matches): the pipeline's first searches (RANSAC on the mutual matches, then on every cell's nearest match,
each from two seeds) with a budget of ``SCREEN_SAMPLES`` each, a few point-to-point ICP steps on the grids
from each consensus, and at the pose they reach two measures (``Look``):
- the overlap: the larger of the shares of either grid within 1.5 voxels (tau) of the other;
- the spread: the RMS point-to-plane distance of the source cells within tau of the target, over tau.
  Surfaces that coincide leave distances of the grids' own scatter about their surface; surfaces that only
  cross or touch leave them spread over the whole distance (uniformly: about 0.5 tau in the plane's normal),
  the rule of an edge's residual spread (pipeline/many_scans/edges/edge.py's ``SPREAD``) at the screen's scale.
A pose *supports* the pair when its overlap is at least ``SCREEN_SHARE`` of --min-overlap and its spread at
most ``SCREEN_SPREAD``; the first that does ends the screen. When no pose of either order of the pair (a
second, independent search: RANSAC misses a right pose now and then in one order) supports it, the pair
is refused (kind ``screened``) without the full search. Measured against the full search on every pair of
the bunny's ten scans and the dragon's five: docs/register.md, benchmarks/bench_register_screen.py.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ....errors import PointAlignError
from ...options import AlignOptions

SCREEN_SAMPLES = 20_000  # RANSAC samples a search: the dragon's 0 -> 72 (30 % overlap) needs more than 5000
SCREEN_SHARE = 0.8  # of --min-overlap, as the predicted overlap of prediction.py
# Of tau. Labelled on every pair of the bunny's ten scans and the dragon's five (the full search's verdict):
# every edge has a pose at 0.09-0.34 (the highest: top3 -> bun180, fitness 0.25, at the --min-overlap limit),
# the best poses of the pairs with no edge are at 0.29-0.54 (14 of 22 above 0.4), crossing surfaces at 0.5.
SCREEN_SPREAD = 0.4
_ICP_STEPS = 10
_MIN_MATCHES = 30  # as global registration: fewer mutual matches, search the nearest ones only


@dataclass(frozen=True)
class Look:
    """What one of the screen's poses shows: ``overlap`` (the larger of either grid's share within tau of
    the other) and ``spread`` (RMS point-to-plane distance of the source cells within tau, over tau)."""

    overlap: float
    spread: float
    pose: Any = field(default=None, compare=False, repr=False)  # the Transform looked at (local frames)

    def supports(self, limit: float) -> bool:
        return self.overlap >= limit and self.spread <= SCREEN_SPREAD


@dataclass(frozen=True)
class Screen:
    """The screen's verdict on a pair: ``refused`` when no pose it found, in either order, supports it;
    ``best`` the look with the largest overlap (for the reason), ``looks`` how many poses it judged."""

    refused: bool
    best: Look
    looks: int
    pose: np.ndarray | None = field(default=None, compare=False, repr=False)  # the supporting pose (4x4, the
    # source into the target in the scans' own frames), for register's predicted pairs (edge.py)
    tau: float = 0.0  # the screen's correspondence distance (1.5 voxels of the target's grid)


def screen_pair(
    source: Any, target: Any, matches: Any, options: AlignOptions, limit: float, settle: bool = False
) -> Screen | None:
    """The pair's looks (``looks_at``), then the pair the other way round's, until one supports it. None
    when the scans have no features at the pair's voxel (the pipeline then says why). ``settle``: the
    supporting pose refined by point-to-plane ICP on the grids at tau first (the look's ten point-to-point
    steps leave a low-overlap pair's pose a voxel or more from where it settles)."""
    seen: list[Look] = []
    for one, other, known in ((source, target, matches), (target, source, None)):
        found = looks_at(one, other, known, options)
        if found is None:
            return None
        for look in found:
            seen.append(look)
            if look.supports(limit):
                pose = _settled(one, other, look.pose, 1.5 * other.voxel) if settle else look.pose
                pose = _in_scan_frames(pose.matrix, one.origin, other.origin)
                if one is target:  # found the other way round
                    pose = np.linalg.inv(pose)
                return Screen(False, look, len(seen), pose, 1.5 * other.voxel)
    best = max(seen, key=lambda k: k.overlap, default=Look(0.0, 1.0))
    return Screen(True, best, len(seen))


def looks_at(source: Any, target: Any, matches: Any, options: AlignOptions) -> Iterator[Look] | None:
    """The looks of the pipeline's first searches of the source onto the target, one at a time: RANSAC on
    the mutual matches (when there are enough), then on every source cell's nearest match, each from the
    seed and the seed + 1. None without features."""
    from ....core.registration.features import descriptor_matches

    if source.fpfh is None or target.fpfh is None or target.normals is None or source.engine != target.engine:
        return None
    forward, mutual = matches if matches is not None else descriptor_matches(source.fpfh, target.fpfh)
    every = np.arange(forward.size)
    sets = [(every, forward)]
    if mutual.sum() >= _MIN_MATCHES:
        sets.insert(0, (every[mutual], forward[mutual]))
    return _looks(source, target, sets, options)


def _looks(
    source: Any, target: Any, sets: list[tuple[np.ndarray, np.ndarray]], options: AlignOptions
) -> Iterator[Look]:
    from ....core.registration.nearest import NearestTree

    tree = NearestTree(target.down)
    tau = 1.5 * target.voxel
    seed = options.consensus.seed
    for i, j in sets:
        for s in (seed, seed + 1):
            pose = _pose_from(source.down, target.down, i, j, tree, tau, options, s)
            yield Look(0.0, 1.0) if pose is None else _look(source.down, target, pose, tree, tau)


def _settled(source: Any, target: Any, pose: Any, tau: float) -> Any:
    from ....core.registration.icp import icp

    found = icp(source.down, target.down, pose, tau, method="plane", target_normals=target.normals, iterations=30)
    return found.transform


def _in_scan_frames(local: np.ndarray, source_origin: np.ndarray, target_origin: np.ndarray) -> np.ndarray:
    """A pose between the scans' local frames (each scan less its origin) as one between their own frames."""
    matrix = np.array(local, dtype=float)
    matrix[:3, 3] = local[:3, 3] + target_origin - local[:3, :3] @ source_origin
    return matrix


def _pose_from(
    source: np.ndarray, target: np.ndarray, i: np.ndarray, j: np.ndarray, tree: Any, tau: float, options: AlignOptions,
    seed: int,
) -> Any:  # fmt: skip
    """RANSAC on the matches (i, j), then ICP steps on the grids; None: no consensus (or one on a line)."""
    from ....core.estimators.closed_form import fit
    from ...clouds.challenger import ransac_on_matches

    try:
        pose = ransac_on_matches(source[i], target[j], tau, options, SCREEN_SAMPLES, seed).transform
    except PointAlignError:
        return None
    for _ in range(_ICP_STEPS):
        distance, nearest = tree.nearest(pose.apply(source), tau)
        near = np.isfinite(distance)
        if near.sum() < 3:
            break
        pose = fit(source[near], target[nearest[near]], model=options.estimation.model)
    return pose


def _look(source: np.ndarray, target: Any, pose: Any, tree: Any, tau: float) -> Look:
    from ....core.registration.nearest import NearestTree

    moved = pose.apply(source)
    distance, nearest = tree.nearest(moved, tau)
    near = np.isfinite(distance)
    back = NearestTree(moved).distances(target.down, tau)
    # Either way: a scan that sees more than the other (the dragon's 0 and 72) overlaps it by a small share
    # of its own grid and a large share of the other's; the registration's fitness is the smaller one.
    overlap = max(float(near.mean()), float(np.isfinite(back).mean()))
    if not near.any():
        return Look(overlap, 1.0, pose)
    offsets = moved[near] - target.down[nearest[near]]
    plane = np.einsum("ij,ij->i", offsets, target.normals[nearest[near]])
    return Look(overlap, float(np.sqrt(np.mean(plane**2))) / tau, pose)
