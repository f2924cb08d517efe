"""The consensus RANSAC did not report: a second search on the matches the chosen pose leaves unexplained.

RANSAC returns one consensus, the largest. On a repeated structure (a stretch of terrain, a facade, shelving
that repeats) the matches hold two: the true pose and the pose shifted by the repeat, and the shifted one can
gather more feature inliers (the repeated part's matches point at either copy) while explaining far less of
the clouds. Searching again after removing the first consensus's matches is sequential RANSAC (Vincent &
Laganiere 2001; Kanazawa & Kawakami 2004 call it multi-model RANSAC). The second consensus must pass
RANSAC's own a-contrario test, and after coarse ICP it replaces the chosen pose only when it fits more of the
source (the rule that chose the first: the best coarse fitness wins); otherwise nothing of it is kept, so a
pair whose first consensus is the best fit gives the result it gave before.
"""

from __future__ import annotations

import math

import numpy as np

from ...core.estimators.conditioning import minimal_pairs
from ...core.geometry.transform import Transform
from ...core.registration.icp import IcpResult
from ...core.robust.ransac import (
    RansacResult,
    chance_inlier_probability,
    is_significant,
    ransac,
    samples_needed,
)
from ...errors import DegenerateError, NoConsensusError
from ...progress import report
from ..options import AlignOptions

MatchSet = tuple[str, np.ndarray, np.ndarray]


def remaining_matches(
    sets: list[MatchSet], name: str, source_down: np.ndarray, target_down: np.ndarray, pose: Transform, tau: float
) -> tuple[np.ndarray, np.ndarray] | None:
    """The matches of set ``name`` that ``pose`` does not explain (farther than ``tau`` after moving)."""
    for set_name, i, j in sets:
        if set_name == name:
            residual = np.linalg.norm(pose.apply(source_down[i]) - target_down[j], axis=1)
            keep = residual > tau
            return i[keep], j[keep]
    return None


def challenger(
    sets: list[MatchSet],
    chosen: tuple[str, int, RansacResult],
    coarse: IcpResult,
    source_down: np.ndarray,
    target_down: np.ndarray,
    tau: float,
    options: AlignOptions,
    budget_cap: int,
) -> tuple[str, int, RansacResult] | None:
    """RANSAC on the matches of the chosen hypothesis's set that its coarse pose leaves unexplained, or
    None when chance explains whatever consensus they hold, or the pose explains no consensus of the set
    (``holds_a_consensus``: nothing was removed to search beside).

    The budget: as many samples as the first search drew, and at least enough to find, with the requested
    confidence, a consensus as large as the first one among the remaining matches (the size a rival needs
    to compete), capped at ``budget_cap``."""
    name, _, first = chosen
    left = remaining_matches(sets, name, source_down, target_down, coarse.transform, tau)
    if left is None:
        return None
    i, j = left
    size = int(np.count_nonzero(first.inliers))
    sample = minimal_pairs(options.estimation.model, source_down.shape[1])
    targets = next(target_down[k] for set_name, _, k in sets if set_name == name)
    if i.size <= sample or not holds_a_consensus(first, i.size, sample, targets, tau):
        return None
    needed = samples_needed(min(1.0, size / i.size), sample, options.consensus.confidence)
    budget = max(first.iterations, math.ceil(needed) if math.isfinite(needed) else budget_cap)
    budget = max(1, min(budget, budget_cap, options.consensus.max_iterations))
    report("RANSAC", f"{i.size} {name} feature matches the chosen pose leaves unexplained")
    try:
        result = ransac_on_matches(source_down[i], target_down[j], tau, options, budget, options.consensus.seed)
    except (NoConsensusError, DegenerateError):
        return None
    return name, int(i.size), result


def holds_a_consensus(first: RansacResult, left: int, sample: int, targets: np.ndarray, tau: float) -> bool:
    """Whether the chosen coarse pose explains a consensus of its match set that chance cannot (RANSAC's
    a-contrario test, at the first search's count of hypotheses). Sequential RANSAC searches again once the first
    consensus is removed; a pose that explains fewer matches than that removed none, and the search would be
    the seeds' own search again (the same set, the same seed, a few matches fewer), whose consensuses the coarse
    ICP has already judged. ``targets``: the set's matched target points, whose box RANSAC's chance is of.
    On the refused negatives the coarse ICP slides off its consensus (it keeps 1-9 of
    2380-19594 nearest matches), and that second search took 0.2-0.5 s of CPU."""
    pairs = first.inliers.shape[0]
    p_chance = chance_inlier_probability(targets, tau)
    return is_significant(pairs - left, pairs, sample, first.hypotheses, p_chance)


def ransac_on_matches(
    source: np.ndarray, target: np.ndarray, tau: float, options: AlignOptions, budget: int, seed: int
) -> RansacResult:
    """RANSAC on matched grid points with the pair's model and confidence: every search of global registration
    (the first ones and the second) runs through here."""
    return ransac(
        source,
        target,
        tau,
        model=options.estimation.model,
        up=options.estimation.up,
        confidence=options.consensus.confidence,
        max_iterations=budget,
        seed=seed,
    )


def fits_more_at_start(
    source_down: np.ndarray, target_down: np.ndarray, rival: Transform, chosen: Transform, tau: float
) -> bool:
    """Whether the rival hypothesis, as RANSAC left it, already explains more of the source grid within ``tau``
    than the chosen one as RANSAC left it: the two compared at the same stage, before either's ICP. Only such
    a rival is worth the coarse ICP that decides (on the real pairs the second consensus is a fringe of the
    first or a handful of matches chance barely fails to explain, and it never passes this)."""
    from ...core.registration.nearest import NearestTree

    tree = NearestTree(target_down)
    near = [np.count_nonzero(np.isfinite(tree.nearest(pose.apply(source_down), tau)[0])) for pose in (rival, chosen)]
    return bool(near[0] > near[1])
