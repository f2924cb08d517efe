"""The verdict's margins (docs/verification.md, the calibration): how far each signal is from its threshold, in
one unit for all (a natural log of value over threshold), and the smallest over a pose's signals.
benchmarks/bench_verification.py prints them for every labelled pose; tests/test_verification_margin.py checks
them on synthetic ones."""

from __future__ import annotations

import numpy as np

from .verification import (
    MAX_FREE_SPACE,
    MAX_LOG10_FALSE_ALARMS,
    MAX_NORMAL_OFFSET,
    MAX_RIVAL,
    MAX_SHARPNESS,
    MAX_SPREAD,
    MIN_BASIN_CURVATURE,
    MIN_BEYOND_PLANES,
    MIN_CORE_STABILITY,
    MIN_NORMAL_AGREEMENT,
    MIN_OVERLAP,
    MIN_SHARED_SIDE,
)

# Each signal's threshold and direction (True: larger passes); residual_spread's is its bound at d >= 3 spacings.
SIGNAL_RULES: dict[str, tuple[float, bool, str]] = {
    "overlap_source": (MIN_OVERLAP, True, "ratio"),
    "overlap_target": (MIN_OVERLAP, True, "ratio"),
    "residual_sharpness": (MAX_SHARPNESS, False, "ratio"),
    "residual_spread": (MAX_SPREAD, False, "ratio"),
    "normal_agreement": (MIN_NORMAL_AGREEMENT, True, "ratio"),
    "normal_offset": (MAX_NORMAL_OFFSET, False, "ratio"),
    "basin_curvature": (MIN_BASIN_CURVATURE, True, "ratio"),
    "core_stability": (MIN_CORE_STABILITY, True, "ratio"),
    "shared_side": (MIN_SHARED_SIDE, True, "ratio"),
    "beyond_planes": (MIN_BEYOND_PLANES, True, "ratio"),
    "unique_optimum": (MAX_RIVAL, False, "ratio"),
    "free_space": (MAX_FREE_SPACE, False, "ratio"),
    "significance": (MAX_LOG10_FALSE_ALARMS, False, "log10"),
}
RELATIONAL = ("unique_optimum", "symmetric_rival")  # they compare the pose with another one


def signal_margins(values: dict[str, float | None]) -> dict[str, float]:
    """Each measured signal's margin as a natural log of its value over its threshold, signed so that a
    passing signal is positive: ln 2 is "twice as far from failing as the threshold is from 0" for every
    signal alike (significance is already a log10 of the false alarms over their bound of 1)."""
    margins = {}
    for name, (threshold, larger_is_better, scale) in SIGNAL_RULES.items():
        value = values.get(name)
        if value is None:
            continue
        if scale == "log10":
            margin = (threshold - value) * np.log(10.0)
        else:
            ratio = max(value, 1e-12) / threshold
            margin = float(np.log(ratio if larger_is_better else 1.0 / ratio))
        margins[name] = float(min(margin, 10.0))  # a signal far from its threshold says no more than "far"
    return margins


def pose_margin(values: dict[str, float | None]) -> float | None:
    """The verdict's margin on one pose: the smallest margin of its per-pose signals (those of
    ``SIGNAL_RULES`` but the relational ones); positive when every one passes. None: nothing measured."""
    margins = [m for name, m in signal_margins(values).items() if name not in RELATIONAL]
    return min(margins) if margins else None
