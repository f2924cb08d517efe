"""CI gates: limits on residuals, inlier ratio and the distance to an expected transform.

A failed gate is a result (status gate_failed, exit 3), not an error: outputs are still written.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.geometry.transform import Transform, rotation_difference_deg
from ..core.statistics.metrics import ResidualStats
from .options import Distance


@dataclass(frozen=True)
class Gate:
    name: str
    limit: float
    value: float
    passed: bool
    reason: str | None = None  # why a gate failed that its value alone does not explain

    def to_dict(self) -> dict[str, Any]:
        document = {"name": self.name, "limit": self.limit, "value": self.value, "passed": self.passed}
        if self.reason is not None:
            document["reason"] = self.reason
        return document


@dataclass(frozen=True)
class GateLimits:
    max_rmse: Distance | None = None
    max_p95: Distance | None = None
    min_inlier_ratio: float | None = None
    expect: Transform | None = None
    max_rotation_error: float | None = None  # degrees
    max_translation_error: Distance | None = None


def evaluate_gates(
    limits: GateLimits | object,
    stats: ResidualStats,
    inliers: np.ndarray,
    diagonal: float,
    transform: Transform | None = None,
) -> tuple[Gate, ...]:
    """Gates of ``limits`` (a GateLimits or anything with the same attributes, such as AlignOptions)."""
    get = lambda name: getattr(limits, name, None)  # noqa: E731
    gates: list[Gate] = []
    # Residual statistics over no inliers are zeros, not evidence: a cloud that misses its target
    # entirely must fail a residual gate, not pass it.
    empty = "no inliers: the statistic is over no points" if stats.count == 0 else None
    if get("max_rmse") is not None:
        limit = get("max_rmse").resolve(diagonal)
        gates.append(Gate("max_rmse", limit, stats.rmse, empty is None and stats.rmse <= limit, empty))  # type: ignore[arg-type,operator]
    if get("max_p95") is not None:
        limit = get("max_p95").resolve(diagonal)
        gates.append(Gate("max_p95", limit, stats.p95, empty is None and stats.p95 <= limit, empty))  # type: ignore[arg-type,operator]
    if get("min_inlier_ratio") is not None:
        ratio = float(np.count_nonzero(inliers)) / max(inliers.shape[0], 1)
        gates.append(Gate("min_inlier_ratio", get("min_inlier_ratio"), ratio, ratio >= get("min_inlier_ratio")))
    expected = get("expect")
    if expected is not None and transform is not None:
        if get("max_rotation_error") is not None:
            error = rotation_difference_deg(transform, expected)
            gates.append(
                Gate("max_rotation_error", get("max_rotation_error"), error, error <= get("max_rotation_error"))
            )
        if get("max_translation_error") is not None:
            limit = get("max_translation_error").resolve(diagonal)
            error = float(np.linalg.norm(transform.translation - expected.translation))
            gates.append(Gate("max_translation_error", limit, error, error <= limit))
    return tuple(gates)


def gate_summary(gates: tuple[Gate, ...]) -> str:
    """One line naming every failed gate, its value and its limit."""
    parts = []
    for g in gates:
        if not g.passed and g.reason is not None:
            parts.append(f"{g.name}: {g.reason}")
        elif not g.passed:
            relation = "<" if g.name == "min_inlier_ratio" else ">"
            parts.append(f"{g.name} {g.value:.6g} {relation} limit {g.limit:.6g}")  # value None has a reason
    return "; ".join(parts)
