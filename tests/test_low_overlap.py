"""pipeline/clouds/low_overlap.py: below half the source explained, the other poses are verified too; the clearly
sharper confident pose is kept, two that no margin separates are ambiguous, a refuted rival changes nothing."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from pointalign.core.geometry.transform import Transform
from pointalign.pipeline.clouds.low_overlap import SHARPER, Verified, choose_among, needs_rivals
from pointalign.pipeline.verify.verification import AMBIGUOUS, CONFIDENT, UNSUPPORTED, Signal, Verification


@dataclass(frozen=True)
class Coarse:
    transform: Transform
    fitness: float


def _turn(degrees: float) -> Transform:
    a = np.radians(degrees)
    return Transform(np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]]), np.zeros(3))


def _verified(degrees: float, sharpness: float, verdict: str = CONFIDENT, overlap: float = 0.2) -> Verified:
    signals = {
        "overlap_source": Signal(overlap, 0.1, True),
        "residual_sharpness": Signal(sharpness, 0.38, verdict == CONFIDENT),
    }
    return Verified(_turn(degrees), Verification(verdict, signals, ()), payload=degrees)


def _same(a: Transform, b: Transform) -> bool:
    return bool(np.allclose(a.matrix, b.matrix, atol=1e-9))


def _choose(chosen: Verified, rivals: dict[float, Verified], fitness: float = 0.2) -> tuple[Verified, list[float]]:
    asked: list[float] = []

    def refine_and_verify(hypothesis: float, _: Coarse) -> Verified:
        asked.append(hypothesis)
        return rivals[hypothesis]

    candidates = [(degrees, Coarse(_turn(degrees), fitness)) for degrees in rivals]
    return choose_among(chosen, candidates, refine_and_verify, _same, 0.25), asked


def test_only_a_pose_that_explains_less_than_half_the_source_calls_for_rivals():
    assert needs_rivals(_verified(0.0, 0.2, overlap=0.3).verification)
    assert not needs_rivals(_verified(0.0, 0.2, overlap=0.9).verification)


def test_the_clearly_sharper_confident_rival_replaces_the_best_fitting_pose():
    """The bunny crop's figures: the wrong pose 0.352, the right one 0.206 (benchmarks/overlap_crops.py)."""
    picked, asked = _choose(_verified(140.0, 0.352), {0.0: _verified(0.0, 0.206)})
    assert asked == [0.0] and picked.payload == 0.0 and picked.verification.verdict == CONFIDENT


def test_a_sharper_chosen_pose_stays_and_a_refuted_rival_changes_nothing():
    chosen = _verified(0.0, 0.2)
    picked, _ = _choose(chosen, {140.0: _verified(140.0, 0.33), 90.0: _verified(90.0, 0.1, UNSUPPORTED)})
    assert picked is chosen


def test_two_confident_poses_no_margin_separates_are_ambiguous():
    picked, _ = _choose(_verified(0.0, 0.30), {140.0: _verified(140.0, 0.30 / SHARPER * 0.99)})
    assert picked.payload == 0.0 and picked.verification.verdict == AMBIGUOUS
    assert "two poses 140 degrees apart are both verified" in picked.verification.reasons[0]


@pytest.mark.parametrize("fitness", [0.05, 0.2])
def test_a_rival_that_fits_far_less_is_not_refined(fitness):
    _, asked = _choose(_verified(140.0, 0.35), {0.0: _verified(0.0, 0.2)}, fitness)
    assert asked == ([] if fitness < 0.3 * 0.25 else [0.0])


def test_a_candidate_refuted_before_its_fine_icp_counts_as_tried():
    """``refine_and_verify`` returns None for a pose a signal no ICP changes already refutes
    (pipeline/clouds/early_refusal.py): it is not confident, and it takes one of the MAX_CANDIDATES places, as
    the full work's refused pose did, so the poses tried after it are the same."""
    from pointalign.pipeline.clouds.low_overlap import MAX_CANDIDATES

    asked: list[float] = []

    def refine_and_verify(hypothesis: float, _: Coarse) -> Verified | None:
        asked.append(hypothesis)
        return None if hypothesis <= MAX_CANDIDATES else _verified(hypothesis * 20.0, 0.1)

    candidates = [(float(k), Coarse(_turn(20.0 * k), 0.2)) for k in range(1, MAX_CANDIDATES + 2)]
    chosen = _verified(0.0, 0.3)
    picked = choose_among(chosen, candidates, refine_and_verify, _same, 0.25)
    assert picked is chosen and len(asked) == MAX_CANDIDATES
