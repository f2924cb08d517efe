"""A cheap look at a pair before its registration: is there a pose under which the two scans overlap at all?

A pair that does not overlap is the most expensive kind for the two-cloud pipeline: RANSAC finds some
consensus in chance matches, and every distinct pose then goes through coarse and fine ICP and the
verification (the refusal search) before the pair is refused; 17-30 s on the bunny where a good edge takes
5. The screen runs on what each scan already has (its grid and FPFH, the pair's descriptor matches): a
small RANSAC on the matches (the pipeline's first search, with a budget of ``SCREEN_SAMPLES``; then on
the nearest matches, as the pipeline's next search, when the mutual ones found too little), a few
point-to-point ICP steps on the grids from the best consensus, and the share of the source grid within
1.5 voxels of the target grid (or of the target grid near the source grid, whichever is larger). Below
``SCREEN_SHARE`` of --min-overlap, no registration could make an edge of it (its ICP fitness at a finer
distance would be lower still); the pair is refused (kind ``screened``) without the full search.
Measured against the full search on every pair of the bunny's ten scans and the dragon's five, in both
orders: docs/register.md.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ...errors import PointAlignError
from ..options import AlignOptions

SCREEN_SAMPLES = 20_000  # RANSAC samples: the dragon's 0 -> 72 (30 % overlap) needs more than 5000
SCREEN_SHARE = 0.8  # of --min-overlap, as the predicted overlap of register.py: below it, refused
_ICP_STEPS = 10
_MIN_MATCHES = 30  # as global registration: fewer mutual matches, search the nearest ones


def screen_pair(source: Any, target: Any, matches: Any, options: AlignOptions, enough: float) -> float | None:
    """``screened_overlap`` of the pair, and, while below ``enough``, of the pair the other way round (a
    second, independent search: the screen's RANSAC misses a right pose now and then, in one order, on a
    low-overlap pair, as the bunny's top3 and bun180), the larger: the same verdict whichever order the
    pair is given in."""
    found = screened_overlap(source, target, matches, options, enough)
    if found is None or found >= enough:
        return found
    back = screened_overlap(target, source, None, options, enough)
    return found if back is None else max(found, back)


def screened_overlap(source: Any, target: Any, matches: Any, options: AlignOptions, enough: float) -> float | None:
    """The share of the source grid within 1.5 voxels of the target grid at the best pose the screen finds
    (0.0: RANSAC found no consensus): on the mutual matches (when there are enough), then, while below
    ``enough``, on every source cell's nearest match (as global registration searches both). None when the
    scans have no features at the pair's voxel (the pipeline then says why)."""
    from ...core.features import descriptor_matches
    from ...core.nearest import NearestTree

    if source.fpfh is None or target.fpfh is None or source.engine != target.engine:
        return None
    forward, mutual = matches if matches is not None else descriptor_matches(source.fpfh, target.fpfh)
    every = np.arange(forward.size)
    sets = [(every, forward)]
    if mutual.sum() >= _MIN_MATCHES:
        sets.insert(0, (every[mutual], forward[mutual]))
    tree = NearestTree(target.down)
    best = 0.0
    for i, j in sets:
        best = max(best, _overlap_from(source.down, target.down, i, j, tree, 1.5 * target.voxel, options))
        if best >= enough:
            break
    return best


def _overlap_from(
    source: np.ndarray, target: np.ndarray, i: np.ndarray, j: np.ndarray, tree: Any, tau: float, options: AlignOptions
) -> float:
    """RANSAC on the matches (i, j), ICP steps on the grids, and the larger of the shares of either grid
    within ``tau`` of the other."""
    from ...core.closed_form import fit
    from ...core.nearest import NearestTree
    from ..clouds.challenger import ransac_on_matches

    try:
        pose = ransac_on_matches(source[i], target[j], tau, options, SCREEN_SAMPLES, options.consensus.seed).transform
    except PointAlignError:  # no consensus, or one on a line: nothing overlaps by these matches
        return 0.0
    for _ in range(_ICP_STEPS):
        distance, nearest = tree.nearest(pose.apply(source), tau)
        near = np.isfinite(distance)
        if near.sum() < 3:
            break
        pose = fit(source[near], target[nearest[near]], model=options.estimation.model)
    distance, _ = tree.nearest(pose.apply(source), tau)
    back = NearestTree(pose.apply(source)).distances(target, tau)
    # Either way: a scan that sees more than the other (the dragon's 0 and 72) overlaps it by a small share
    # of its own grid and a large share of the other's; the registration's fitness is the smaller one.
    return max(float(np.isfinite(distance).mean()), float(np.isfinite(back).mean()))
