"""Refusals decided early: the verification signals that no ICP can change, judged before a pose's fine ICP.

Two of the verification's signals (pipeline/verify/verification.py) are fixed before the fine ICP: the best
distinct rival's fitness over the pose's (``unique_optimum``: both after coarse ICP, the search's own result) and
the significance of the pose's feature consensus against chance (``significance``: the RANSAC or graph
consensus, a-contrario NFA). When either already fails, the fine ICP and the rest of the signals cannot make the
pose confident: the fine ICP is skipped (on wrong poses it is the costliest step, 100-200 iterations per level
where a right pose settles in 10-20). Measured on the negative controls in docs/performance.md.
"""

from __future__ import annotations

import math
from typing import Any

from ...core.registration.verification_signals import log10_false_alarms
from ..verify.verification import MAX_LOG10_FALSE_ALARMS, MAX_RIVAL


def fixed_failure(rival_ratio: float | None, consensus: Any) -> str | None:
    """The name of the ICP-independent signal that already fails (the verification's thresholds), else None."""
    if rival_ratio is not None and rival_ratio > MAX_RIVAL:
        return "unique_optimum"
    if consensus is not None and log10_false_alarms(*consensus) > MAX_LOG10_FALSE_ALARMS:
        return "significance"
    return None


# The fallback screen: a fallback or low-overlap candidate pose is first refined by the fine ICP on a strided
# sample of SCREEN_POINTS source points (a seventh of the fine level's 15 000) and verified there; only a pose
# that the screen does not clearly refute gets the full fine ICP and verification. A wrong pose slides for
# 100-370 fine iterations (0.5-9 s each on the negative controls), and on the sample each costs a seventh.
SCREEN_POINTS = 2000
# Clearly: some per-pose signal beyond its threshold by more than this margin (the natural-log unit of
# pipeline/verify/margins.py). The screen verifies its pose on the whole source, so it differs from the full work
# only by the pose, and a right pose settles where the full fine ICP settles: every confident pose measured (the
# right fallback and graph poses of the bunny and dragon crops that fallbacks solve, the controls';
# docs/performance.md, "The fallback screen's margin, on the right poses") screened within 0.01 of its full margin,
# the tightest 0.004 short. A wrong pose keeps sliding in the full fine ICP: of those the former margin (0.2) let
# through (all refuted in full), all but the shared-corner rooms' two (0.04 short, and passing) screened 0.10-0.18
# short. 0.08 is 8 times a right pose's largest shortfall.
SCREEN_MARGIN = 0.08
# The signals the screen judges: those the sample's pose reproduces. Not the basin's curvature: near zero on
# flat scenes, it follows the last iterations' precision (a plane's pose confident in full at 0.0021 measured
# 0.0016 on the sample, against a threshold of 0.002); nor the relational ones or the fixed ones (judged above).
SCREENED = ("overlap_source", "overlap_target", "residual_sharpness", "residual_spread", "normal_agreement")


def screen_refutes(verification: Any) -> bool:
    """Whether the screened pose's verification fails one of SCREENED by more than SCREEN_MARGIN: the full
    fine ICP would not make it confident (the sample's pose and residuals are those of the full one, give or
    take the sample's noise, which the margin covers)."""
    from ..verify.margins import SIGNAL_RULES

    for name, signal in verification.signals.items():
        if name not in SCREENED or signal.passed is not False or signal.value is None:
            continue
        ratio = max(float(signal.value), 1e-12) / signal.threshold
        margin = math.log(ratio if SIGNAL_RULES[name][1] else 1.0 / ratio)  # [1]: larger passes
        if margin < -SCREEN_MARGIN:
            return True
    return False


def screens_best(coarse_fitness: float, options: Any, screening: bool) -> bool:
    """Whether the search's best pose is screened before its full fine ICP, as the fallbacks are: when its coarse ICP
    leaves more than half of the source grid unexplained (pipeline/clouds/low_overlap.py: the regime where a wrong
    pose can fit best, and where the refused negatives' best poses lie: coarse fitness 0.02-0.23, against 0.44-1.00
    for the real pairs' right ones). Not when the pose is wanted whatever its verdict (--accept-unverified), when
    a fine ICP that does not converge must raise (--require-converged), nor while the calibration records (it
    judges the full work's signals)."""
    from ..verify import recording
    from .low_overlap import LOW_OVERLAP

    return (
        screening
        and coarse_fitness < LOW_OVERLAP
        and not options.verification.accept_unverified
        and not options.refinement.require_converged
        and not recording.active()
    )
