"""Low overlap: when the verified pose explains less than half of the source, the other poses are verified too.

At full overlap the best-fitting pose is the right one; at 10-30 % overlap a wrong pose often fits more of the
source than the right one (on crops of the bunny and dragon pairs, 137-157 degrees off with coarse fitness 0.15-0.27
against the truth's 0.09-0.24) and can pass every signal. Its residuals give it away only beside the right pose:
on the same clouds and the same inlier distance, a wrong pose lies beside the surface, the right one on it
(residual sharpness, the overlap's median residual over the inlier distance: 0.18-0.22 for the right poses of
benchmarks/overlap_crops.py, 0.29-0.35 for the wrong ones that passed). So below half the source explained, the
search's other distinct poses (RANSAC's next ones and the correspondence graph's) are refined and verified, and
among the confident ones the sharpest is kept only when it is clearly sharper than every other (at most
``SHARPER`` of the next one's value: the observed ratios of right to wrong are 0.59-0.65); two confident poses
that no such margin separates are an ambiguous answer, a refusal. Above half the source explained nothing runs:
the full pairs cost what they cost before.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace
from typing import Any

from ...core.geometry.transform import Transform, rotation_difference_deg
from ..verify.verification import AMBIGUOUS, Verification
from .global_registration import graph_fallback, same_pose

LOW_OVERLAP = 0.5  # below this share of the source explained, another pose can explain a different part as well
SHARPER = 0.8  # the kept pose's residual sharpness is at most this share of every other confident pose's
MIN_FITNESS = 0.3  # candidates whose coarse fitness is below this share of the verified pose's are not worth it
MAX_CANDIDATES = 6  # distinct poses refined and verified at most (each is a fine ICP and a verification)


@dataclass(frozen=True)
class Verified:
    """A refined pose and its verification, with whatever the caller needs to return it (``payload``)."""

    transform: Transform
    verification: Verification
    payload: Any = None


def needs_rivals(verification: Verification) -> bool:
    """Whether the verified pose leaves more than half of the source unexplained."""
    overlap = verification.signals.get("overlap_source")
    return overlap is not None and overlap.value is not None and overlap.value < LOW_OVERLAP


def rival_candidates(found, grids, plan, options, refuted):  # type: ignore[no-untyped-def]
    """The search's other distinct poses (pipeline/clouds/global_registration.py), RANSAC's next ones, then the
    correspondence graph's (searched only when reached), without those the verification already refuted: each
    as (the hypothesis with its rival, its coarse ICP result)."""

    def unrefuted(hypotheses):  # type: ignore[no-untyped-def]
        for hypothesis in hypotheses:
            if not any(same_pose(hypothesis[1].transform, r, plan.voxel) for r in refuted):
                yield hypothesis, hypothesis[1]

    yield from unrefuted(found.alternatives)
    yield from unrefuted(graph_fallback(found, grids, plan, options, refuted))


def choose_among(
    chosen: Verified,
    candidates: Iterable[tuple[Any, Any]],
    refine_and_verify: Callable[[Any, Any], Verified | None],
    same_pose: Callable[[Transform, Transform], bool],
    coarse_fitness: float,
) -> Verified:
    """``chosen`` (confident), or the clearly sharper confident candidate, or ``chosen`` with an ambiguous verdict
    naming the rival that no margin separates. ``candidates``: (hypothesis, coarse ICP result) pairs, best coarse
    fitness first; ``refine_and_verify`` turns one into a ``Verified``, or None when a signal no ICP changes already
    refutes it (pipeline/clouds/early_refusal.py: no fine ICP; it counts as tried all the same)."""
    confident = [chosen]
    tried = 0
    for hypothesis, coarse in candidates:
        if tried >= MAX_CANDIDATES:
            break
        if coarse.fitness < MIN_FITNESS * coarse_fitness or any(
            same_pose(coarse.transform, c.transform) for c in confident
        ):
            continue
        tried += 1
        made = refine_and_verify(hypothesis, coarse)
        if made is None or not made.verification.confident:
            continue
        if not any(same_pose(made.transform, c.transform) for c in confident):
            confident.append(made)
    if len(confident) == 1:
        return chosen
    ranked = sorted(confident, key=_sharpness)  # stable: a tie keeps the search's order
    best, second = ranked[0], ranked[1]
    if _sharpness(best) <= SHARPER * _sharpness(second):
        return best
    degrees = rotation_difference_deg(best.transform, second.transform)
    reason = (
        f"ambiguous registration: two poses {degrees:.0f} degrees apart are both verified (residual sharpness "
        f"{_sharpness(best):.3f} and {_sharpness(second):.3f}, not {SHARPER:.0%} apart) and each explains less than "
        f"{LOW_OVERLAP:.0%} of the source: the overlap does not fix the pose"
    )
    return replace(chosen, verification=replace(chosen.verification, verdict=AMBIGUOUS, reasons=(reason,)))


def _sharpness(made: Verified) -> float:
    signal = made.verification.signals.get("residual_sharpness")
    return float("inf") if signal is None or signal.value is None else float(signal.value)
