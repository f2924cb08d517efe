"""A debug hook for calibration: every pose a registration verifies, with its signals, handed to a callback.

``benchmarks/bench_verification.py`` labels these poses against ground truth: the wrong poses the search
visits on the way (RANSAC's other distinct poses, the correspondence graph's, the half-turned rivals) are free
negatives for the thresholds of docs/verification.md. Nothing is recorded, and nothing extra is computed,
unless a callback is installed with ``recording``; the result document never carries any of it.

    with recording(visits.append):
        pointalign.align(source, target, accept_unverified=True)
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field
from typing import Any

from ...core.geometry.transform import Transform


@dataclass(frozen=True)
class Visit:
    """One verified pose. ``stage``: ``final`` (the answer, with its symmetry check), ``search`` (another distinct
    pose of the feature search after coarse ICP), ``graph`` (a correspondence-graph pose) or ``half_turn`` (a
    symmetric rival of the final pose); every pose but the final went through fine ICP here."""

    stage: str
    transform: Transform  # source into target, in the clouds' own (global) frames
    verification: Any  # verification.Verification (not imported: verification asks this module)
    detail: dict[str, Any] = field(default_factory=dict)


_RECORDER: ContextVar[Callable[[Visit], None] | None] = ContextVar("pointalign_verification_recorder", default=None)


@contextmanager
def recording(callback: Callable[[Visit], None]) -> Iterator[None]:
    """Within this block every registration (in this thread or context) hands its verified poses to ``callback``.
    It also makes the registration verify the poses it would otherwise only have ranked (costs time)."""
    token = _RECORDER.set(callback)
    try:
        yield
    finally:
        _RECORDER.reset(token)


def active() -> bool:
    return _RECORDER.get() is not None


def record(stage: str, transform: Transform, verification: Any, **detail: Any) -> None:
    callback = _RECORDER.get()
    if callback is not None:
        callback(Visit(stage, transform, verification, detail))
