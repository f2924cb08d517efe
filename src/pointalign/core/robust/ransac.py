"""RANSAC for point pairs with outliers (Arun et al. 1987, section V; Fischler & Bolles 1981).

Minimal samples are drawn in vectorised batches, rejected cheaply when their edge lengths cannot
come from inliers, fitted in closed form, scored with the truncated quadratic of MSAC (Torr &
Zisserman 2000) and, when one beats the best so far, locally optimised (LO-RANSAC, Chum et al.
2003). The number of samples follows the classic adaptive bound ``k = log(1-p) / log(1-w^m)``.
A consensus is accepted only if chance cannot explain it (the a-contrario test of Moisan & Stival
2004): every result that comes out of here is one a user can trust, or a NoConsensusError.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ... import defaults
from ...errors import DegenerateError, InputError, NoConsensusError
from ..estimators.closed_form import MODELS, estimate, transform_from_moments
from ..estimators.conditioning import Conditioning, minimal_pairs
from ..estimators.constrained import planar_equivalent
from ..estimators.minimal import fit_samples, plausible_samples, squared_residuals, well_shaped
from ..geometry.moments import as_point_pairs, weighted_moments
from ..geometry.transform import FloatArray, Transform

DEFAULT_MAX_ITERATIONS = defaults.MAX_ITERATIONS
_FIRST_BATCH = 256
_LARGEST_BATCH = 32_768
_SCORE_SUBSET = 4096  # pairs that every hypothesis is first scored on
_SCORE_ELEMENTS = 1 << 21  # hypotheses x pairs per scoring block: bounds memory to tens of MB
_FULL_SCORES_PER_BATCH = 4
_LO_ROUNDS = 20


@dataclass(frozen=True)
class RansacResult:
    transform: Transform
    inliers: np.ndarray  # boolean mask over the pairs
    iterations: int  # samples drawn
    hypotheses: int  # samples that passed the cheap tests and were scored
    threshold: float
    confidence: float
    seed: int
    stopped: str  # "confidence" or "max_iterations"
    conditioning: Conditioning

    @property
    def inlier_ratio(self) -> float:
        return float(np.count_nonzero(self.inliers)) / self.inliers.shape[0]

    def __repr__(self) -> str:
        t = self.transform
        return (
            f"RansacResult(inliers={int(np.count_nonzero(self.inliers))}/{self.inliers.shape[0]}, "
            f"iterations={self.iterations}, threshold={self.threshold:.6g}, stopped={self.stopped!r}, "
            f"rotation_angle_deg={t.rotation_angle_deg:.6g}, scale={t.scale:.6g})"
        )


def samples_needed(inlier_ratio: float, sample_size: int, confidence: float) -> float:
    """Samples for ``confidence`` of drawing one all-inlier sample: log(1-p) / log(1-w^m)."""
    good = inlier_ratio**sample_size
    if good >= 1.0:
        return 1.0
    if good <= 0.0:
        return math.inf
    return math.log(1.0 - confidence) / math.log1p(-good)


def chance_inlier_probability(target: FloatArray, threshold: float) -> float:
    """Probability that a point spread uniformly over the target's bounding box lands within
    ``threshold`` of a predicted position: the ball's volume over the box's (sides >= 2 threshold)."""
    d = target.shape[1]
    extent = np.maximum(target.max(axis=0) - target.min(axis=0), 2.0 * threshold)
    ball = math.pi ** (d / 2) / math.gamma(d / 2 + 1) * threshold**d
    return min(1.0, ball / float(np.prod(extent)))


def log_tail_bound(trials: int, successes: int, p: float) -> float:
    """Chernoff bound on log P[Binomial(trials, p) >= successes] (0 when successes <= mean)."""
    if trials <= 0 or successes <= trials * p:
        return 0.0
    if successes >= trials:
        return trials * math.log(p) if p > 0 else -math.inf
    q = successes / trials
    if p <= 0:
        return -math.inf
    kl = q * math.log(q / p) + (1 - q) * math.log((1 - q) / (1 - p))
    return -trials * kl


def smallest_significant(pairs: int, sample_size: int, hypotheses: int, p_chance: float) -> int | None:
    """The fewest inliers :func:`is_significant` accepts after ``hypotheses`` scored hypotheses, or None when no
    count does (chance explains even a consensus of every pair). The tail bound falls as the count grows past
    the mean, so the predicate is monotone and a bisection finds the threshold."""
    low, high = sample_size + 1, pairs
    if high < low or not is_significant(high, pairs, sample_size, hypotheses, p_chance):
        return None
    while low < high:
        middle = (low + high) // 2
        if is_significant(middle, pairs, sample_size, hypotheses, p_chance):
            high = middle
        else:
            low = middle + 1
    return low


def is_significant(inliers: int, pairs: int, sample_size: int, hypotheses: int, p_chance: float) -> bool:
    """A-contrario test: expected number of hypotheses (out of those tried) that chance alone would
    give this many inliers beyond their own sample is below one."""
    extra = inliers - sample_size
    if extra <= 0:
        return False
    log_nfa = math.log(max(hypotheses, 1)) + log_tail_bound(pairs - sample_size, extra, p_chance)
    return log_nfa < 0.0


class _Search:
    """State of one RANSAC run: the data, the best model so far and the sampling budget."""

    def __init__(
        self,
        x: FloatArray,
        y: FloatArray,
        w: FloatArray | None,
        model: str,
        threshold: float,
        confidence: float,
        max_iterations: int,
        rng: np.random.Generator,
        up: str = "z",
    ) -> None:
        self.x, self.y, self.w = x, y, w
        self.model = model
        self.up = up
        self.tau2 = threshold * threshold
        self.threshold = threshold
        self.confidence = confidence
        self.max_iterations = max_iterations
        self.rng = rng
        self.n, self.d = x.shape
        self.m = minimal_pairs(model, self.d)
        subset = min(self.n, _SCORE_SUBSET)
        self.subset = np.sort(rng.choice(self.n, size=subset, replace=False)) if subset < self.n else None
        self.best_cost = math.inf
        self.best_subset_cost = math.inf
        self.best_inliers: np.ndarray | None = None
        self.drawn = 0
        self.scored = 0
        self.needed = math.inf
        self.p_chance = chance_inlier_probability(y, threshold)  # what the a-contrario test judges the result by

    def _cost(self, r2: FloatArray) -> FloatArray:
        return np.minimum(r2, self.tau2).sum(axis=-1)  # MSAC: inliers pay r^2, outliers tau^2

    def _score_subset(self, rot: FloatArray, trans: FloatArray, scale: FloatArray) -> FloatArray:
        xs = self.x if self.subset is None else self.x[self.subset]
        ys = self.y if self.subset is None else self.y[self.subset]
        costs = np.empty(rot.shape[0])
        block = max(1, _SCORE_ELEMENTS // xs.shape[0])
        for start in range(0, rot.shape[0], block):
            sl = slice(start, start + block)
            costs[sl] = self._cost(squared_residuals(rot[sl], trans[sl], scale[sl], xs, ys))
        return costs

    def _full_residuals(self, transform: Transform) -> FloatArray:
        diff = transform.apply(self.x)
        diff -= self.y
        return np.einsum("ij,ij->i", diff, diff)

    def _refit(self, inliers: np.ndarray) -> Transform | None:
        if np.count_nonzero(inliers) < self.m:
            return None
        w = None if self.w is None else self.w[inliers]
        if w is not None and not np.any(w > 0):
            return None
        moments = weighted_moments(self.x[inliers], self.y[inliers], w)
        try:
            return transform_from_moments(moments, self.model, up=self.up)
        except ValueError:  # a refit with zero scale: keep the hypothesis we had
            return None

    def _local_optimisation(self, transform: Transform) -> tuple[np.ndarray, float]:
        """LO-RANSAC: refit on the inliers while the MSAC cost falls; (inlier mask, cost) at the end."""
        r2 = self._full_residuals(transform)
        inliers = r2 <= self.tau2
        cost = float(self._cost(r2))
        for _ in range(_LO_ROUNDS):
            refined = self._refit(inliers)
            if refined is None:
                break
            r2_new = self._full_residuals(refined)
            cost_new = float(self._cost(r2_new))
            if cost_new >= cost:
                break
            transform, inliers, cost = refined, r2_new <= self.tau2, cost_new
        return inliers, cost

    def run_batch(self, size: int) -> None:
        samples = self.rng.integers(0, self.n, size=(size, self.m))
        self.drawn += size
        if self.m > 1:
            samples = samples[plausible_samples(self.x, self.y, samples, self.model, self.threshold)]
        xs, ys = self.x[samples], self.y[samples]
        keep = well_shaped(xs, ys, self.model, self.up) if self.m > 1 else np.ones(samples.shape[0], dtype=bool)
        if not keep.any():
            return
        rot, trans, scale = fit_samples(xs[keep], ys[keep], self.model, self.up)
        usable = np.isfinite(scale) & (scale > 0)
        rot, trans, scale = rot[usable], trans[usable], scale[usable]
        self.scored += int(rot.shape[0])
        if rot.shape[0] == 0:
            return
        costs = self._score_subset(rot, trans, scale)
        order = np.argsort(costs, kind="stable")[:_FULL_SCORES_PER_BATCH]
        for i in order:
            if costs[i] > self.best_subset_cost:
                break
            candidate = Transform(rot[i], trans[i], float(scale[i]))
            inliers, cost = self._local_optimisation(candidate)
            if cost < self.best_cost:
                self.best_cost, self.best_inliers = cost, inliers
                self.best_subset_cost = float(costs[i])
                ratio = np.count_nonzero(inliers) / self.n
                self.needed = samples_needed(ratio, self.m, self.confidence)

    def hopeless(self) -> bool:
        """Whether, with the search's confidence, no consensus chance cannot explain remains to be found.

        The a-contrario test (:func:`is_significant`, Moisan & Stival 2004) needs at least k inliers after H
        scored hypotheses, and k only grows with H: every consensus found from now on needs at least
        k_min = smallest_significant(H now). Had the pairs held a consensus of k_min or more, an all-inlier sample
        of it would have been drawn with probability 1 - (1 - (k_min/n)^m)^drawn (Fischler & Bolles 1981: the
        bound RANSAC's own adaptive stop takes for the best consensus so far); once that reaches the confidence
        and the best consensus is below k_min, the search can only end in NoConsensusError, so it ends now.
        ORSA (Moisan, Moulon & Monasse 2012) stops its a-contrario RANSAC on the same reasoning."""
        least = smallest_significant(self.n, self.m, self.scored, self.p_chance)
        if least is None:
            return True  # chance explains any consensus at all: the answer cannot be a pose
        best = 0 if self.best_inliers is None else int(np.count_nonzero(self.best_inliers))
        if best >= least:
            return False
        return self.drawn >= samples_needed(least / self.n, self.m, self.confidence)

    def search(self) -> str:
        size = _FIRST_BATCH
        while True:
            budget = min(self.needed, self.max_iterations)
            if self.drawn >= budget:
                return "confidence" if self.needed <= self.max_iterations else "max_iterations"
            if self.hopeless():
                return "hopeless"
            self.run_batch(int(min(size, self.max_iterations - self.drawn, max(budget - self.drawn, 1))))
            size = min(2 * size, _LARGEST_BATCH)


def ransac(
    source: object,
    target: object,
    threshold: float,
    model: str = "rigid",
    confidence: float = defaults.CONFIDENCE,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
    seed: int = defaults.SEED,
    weights: object | None = None,
    method: str = "svd",
    up: str = "z",
) -> RansacResult:
    """Robustly fit ``target ~ s R source + t``; raise NoConsensusError rather than guess.

    ``up`` is the vertical axis of the constrained models (yaw, yaw-similarity, planar)."""
    if not (threshold > 0 and math.isfinite(threshold)):
        raise InputError(f"threshold must be a positive number, got {threshold!r}")
    if not 0.0 < confidence < 1.0:
        raise InputError(f"confidence must be between 0 and 1 (exclusive), got {confidence}")
    if max_iterations < 1:
        raise InputError(f"max_iterations must be at least 1, got {max_iterations}")
    x, y, w = as_point_pairs(source, target, weights)
    n, d = x.shape
    if model not in MODELS:
        raise InputError(f"unknown model {model!r}: expected one of {', '.join(MODELS)}")
    model = planar_equivalent(model, d, up)
    m = minimal_pairs(model, d)
    if n < m:
        raise DegenerateError(f"too few points: a {d}-D {model} RANSAC needs at least {m} pairs, got {n}")
    search = _Search(x, y, w, model, threshold, confidence, max_iterations, np.random.default_rng(seed), up)
    stopped = search.search()
    inliers = search.best_inliers
    p_chance = search.p_chance
    count = 0 if inliers is None else int(np.count_nonzero(inliers))
    if inliers is None or count < m + 1 or not is_significant(count, n, m, search.scored, p_chance):
        early = " (the search stopped once no consensus chance cannot explain could remain)"
        raise NoConsensusError(
            f"no consensus: the best of {search.drawn} samples ({search.scored} scored hypotheses) has "
            f"{count} inliers of {n} ({count / n:.1%}) within {threshold:g}, "
            "which chance alone explains; check the threshold and the pairs"
            + (early if stopped == "hopeless" else "")
        )
    # The result is the closed form on all inliers, iterated until the inlier set is stable.
    final = estimate(
        x[inliers], y[inliers], model=model, weights=None if w is None else w[inliers], method=method, up=up
    )
    transform = final.transform
    for _ in range(_LO_ROUNDS):
        r2 = search._full_residuals(transform)
        updated = r2 <= search.tau2
        if np.array_equal(updated, inliers) or np.count_nonzero(updated) < m:
            break
        inliers = updated
        final = estimate(
        x[inliers], y[inliers], model=model, weights=None if w is None else w[inliers], method=method, up=up
    )
        transform = final.transform
    return RansacResult(
        transform=transform,
        inliers=inliers,
        iterations=search.drawn,
        hypotheses=search.scored,
        threshold=threshold,
        confidence=confidence,
        seed=seed,
        stopped=stopped,
        conditioning=final.conditioning,
    )
