"""Refusals decided early: the verification signals that no ICP can change, judged before a pose's fine ICP.

Two of the verification's signals (pipeline/verify/verification.py) are fixed before the fine ICP: the best
distinct rival's fitness over the pose's (``unique_optimum``: both after coarse ICP, the search's own result) and
the significance of the pose's feature consensus against chance (``significance``: the RANSAC or graph
consensus, a-contrario NFA). When either already fails, the fine ICP and the rest of the signals cannot make the
pose confident: the fine ICP is skipped (on wrong poses it is the costliest step, 100-200 iterations per level
where a right pose settles in 10-20). Measured on the negative controls in docs/performance.md.
"""

from __future__ import annotations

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
