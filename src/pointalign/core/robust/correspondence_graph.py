"""Pose hypotheses from the consistency graph of candidate matches (beside RANSAC; arrays in, hypotheses out).

Two right matches (p_i, q_i), (p_j, q_j) keep their length under a rigid motion: | |p_i - p_j| - |q_i - q_j| |
stays below the noise. The graph joins every pair of candidates that does; the right matches form a
clique in it, wrong ones rarely do. Following SC²-PCR (Chen et al. 2022, eq. (3)-(5)), the second-order
consistency SC2_ij = C_ij * sum_k C_ik C_kj (common consistent neighbours) ranks the candidates; from
each of the best seeds a clique is grown greedily in SC2 order (a fast stand-in for the maximum clique of
TEASER++, Yang et al. 2020, or MAC, Zhang et al. 2023), and its closed-form pose (Arun/Umeyama) is one
hypothesis. Unlike RANSAC's random triples, it finds a consensus of 2 % of the matches as easily as one of
50 %: the lengths, not the luck of the draw, pick the inliers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import DegenerateError
from ..estimators.closed_form import estimate
from ..estimators.conditioning import Conditioning
from ..geometry.transform import FloatArray, Transform

MAX_CANDIDATES = 1000  # the graph is dense (candidates^2 entries): the best-ranked candidates only
_SEEDS = 40
_MIN_CLIQUE = 4


@dataclass(frozen=True)
class GraphHypothesis:
    transform: Transform
    inliers: np.ndarray  # boolean over the candidates: within ``threshold`` under ``transform``
    clique: np.ndarray  # indices of the candidates that fixed the pose
    conditioning: Conditioning  # of the clique's closed form


def top_k_candidates(
    source_features: FloatArray, target_features: FloatArray, k: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(source index, target index, descriptor distance) of each source descriptor's ``k`` nearest target
    descriptors (the k-d tree of core.registration.nearest, in descriptor space)."""
    from ..registration.nearest import NearestTree

    distances, indices = NearestTree(target_features).neighbourhoods(source_features, k, None)
    rows = np.repeat(np.arange(len(source_features)), distances.shape[1])
    return rows, indices.reshape(-1), distances.reshape(-1)


def graph_hypotheses(
    source: FloatArray,
    target: FloatArray,
    threshold: float,
    *,
    model: str = "rigid",
    order: np.ndarray | None = None,
    seeds: int = _SEEDS,
    up: str = "z",
) -> tuple[list[GraphHypothesis], int]:
    """Hypotheses from the candidate matches ``source[i] <-> target[i]`` (rows), best-ranked first in
    ``order`` (default: as given). Two candidates are consistent when their lengths differ by less than
    ``2 * threshold`` (each end may be off by ``threshold``). Returns (distinct hypotheses, best first by
    inlier count; the number of seeds tried)."""
    n = source.shape[0]
    chosen = (np.arange(n) if order is None else np.asarray(order))[:MAX_CANDIDATES]
    x, y = source[chosen], target[chosen]
    if chosen.size < _MIN_CLIQUE:
        return [], 0
    dx = np.sqrt(((x[:, None, :] - x[None, :, :]) ** 2).sum(-1))
    dy = np.sqrt(((y[:, None, :] - y[None, :, :]) ** 2).sum(-1))
    # Pairs of candidates closer together than the noise say nothing about the motion.
    compatible = (np.abs(dx - dy) < 2.0 * threshold) & (np.minimum(dx, dy) > 2.0 * threshold)
    del dx, dy
    graph = compatible.astype(np.float32)
    sc2 = graph * (graph @ graph)  # SC²-PCR eq. (5): consistent neighbours in common, on the edges
    strength = sc2.sum(axis=1)
    candidates = np.argsort(-strength, kind="stable")
    results: list[GraphHypothesis] = []
    tried = 0
    taken = np.zeros(chosen.size, dtype=bool)  # seeds inside an earlier clique would repeat it
    for seed in candidates[: 4 * seeds]:
        if tried >= seeds or strength[seed] <= 0:
            break
        if taken[seed]:
            continue
        tried += 1
        clique = _grow(seed, sc2[seed], compatible)
        if clique.size < _MIN_CLIQUE:
            continue
        taken[clique] = True
        try:
            fitted = estimate(x[clique], y[clique], model=model, up=up)  # up: the yaw model's axis
        except (DegenerateError, ValueError):  # a clique on one line: no pose, no hypothesis
            continue
        transform = fitted.transform
        residual = np.linalg.norm(transform.apply(source) - target, axis=1)
        results.append(GraphHypothesis(transform, residual <= threshold, chosen[clique], fitted.conditioning))
    results.sort(key=lambda h: -int(h.inliers.sum()))
    return results, tried


def _grow(seed: int, score: FloatArray, compatible: np.ndarray) -> np.ndarray:
    """A clique containing ``seed``: its consistent neighbours in decreasing SC2 order, each kept when it
    is consistent with every member so far (greedy; a maximal, not maximum, clique)."""
    neighbours = np.flatnonzero(compatible[seed])
    neighbours = neighbours[np.argsort(-score[neighbours], kind="stable")]
    members = [seed]
    alive = np.ones(neighbours.size, dtype=bool)
    for position, node in enumerate(neighbours):
        if not alive[position]:
            continue
        members.append(int(node))
        alive &= compatible[node, neighbours]  # what is left must agree with the new member too
    return np.array(members)
