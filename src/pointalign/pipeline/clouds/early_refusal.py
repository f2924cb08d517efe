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

from ...core.verification_signals import log10_false_alarms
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
# pipeline/verify/margins.py). Measured on every fallback and candidate pose of the real pairs, the negative
# controls and the bunny crops (docs/performance.md, "Refusals decided early"): the screened values of the
# poses the full work verifies confident all pass; of the refuted ones, most fail by more than this.
SCREEN_MARGIN = 0.2


def screen_refutes(verification: Any) -> bool:
    """Whether the screened pose's verification fails a per-pose signal by more than SCREEN_MARGIN: the full
    fine ICP would not make it confident (the sample's pose and residuals are those of the full one, give or
    take the sample's noise, which the margin covers)."""
    from ..verify.margins import RELATIONAL, SIGNAL_RULES

    for name, signal in verification.signals.items():
        if name in RELATIONAL or name not in SIGNAL_RULES or signal.passed is not False or signal.value is None:
            continue
        larger_is_better, scale = SIGNAL_RULES[name][1], SIGNAL_RULES[name][2]
        if scale == "log10":
            margin = (signal.threshold - signal.value) * math.log(10.0)
        else:
            ratio = max(float(signal.value), 1e-12) / signal.threshold
            margin = math.log(ratio if larger_is_better else 1.0 / ratio)
        if margin < -SCREEN_MARGIN:
            return True
    return False
