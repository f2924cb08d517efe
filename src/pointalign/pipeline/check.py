"""The ``check`` use case: how well does SOURCE (moved by a known transform) lie on TARGET? No estimation."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from .. import __version__
from ..core.metrics import ResidualStats, residual_stats
from ..core.sampling import bounding_diagonal, median_spacing
from ..core.transform import Transform
from ..errors import InputError
from ..io.cloud import Cloud
from ..io.clouds import read_cloud
from ..io.files import InputInfo
from ..io.transforms import read_transform_noted
from .gates import GateLimits, evaluate_gates
from .options import Distance
from .result import SCHEMA, Gate, transform_block


@dataclass(frozen=True)
class CheckResult:
    transform: Transform
    residuals: np.ndarray  # per source point: distance to the nearest target point
    inlier_mask: np.ndarray
    inlier_distance: float
    stats: ResidualStats
    gates: tuple[Gate, ...]
    inputs: tuple[InputInfo, ...]
    timing: dict[str, float]
    source_cloud: Cloud | None = None
    target_cloud: Cloud | None = None
    warnings: tuple[str, ...] = ()  # a --transform projected onto the nearest rotation, say

    @property
    def status(self) -> str:
        return "ok" if all(g.passed for g in self.gates) else "gate_failed"

    def to_dict(self) -> dict[str, Any]:
        t = self.transform
        total = int(self.inlier_mask.shape[0])
        count = int(np.count_nonzero(self.inlier_mask))
        document = {
            "schema": SCHEMA,
            "version": __version__,
            "status": self.status,
            "command": "check",
            "model": None,
            "dimension": t.dimension,
            "pairing": "nearest",
            "transform": transform_block(t),
            "residuals": self.stats.to_dict(),
            "inliers": {
                "count": count,
                "total": total,
                "ratio": count / total if total else 0.0,
                "threshold": self.inlier_distance,
            },
            "conditioning": None,
            "ransac": None,
            "icp": None,
            "gates": [g.to_dict() for g in self.gates],
            "inputs": [i.to_dict() for i in self.inputs],
            "timing_s": dict(self.timing),
        }
        if self.warnings:
            document["warnings"] = list(self.warnings)
        return document


def check(
    source: str,
    target: str,
    transform: str | None = None,
    inlier_distance: Distance | None = None,
    limits: GateLimits | None = None,
    nan: str = "error",
) -> CheckResult:
    """Nearest-neighbour residuals of ``source`` (moved by ``transform``, else as it is) on ``target``.

    The inlier distance defaults to three times the target's median point spacing; residual statistics
    are over the inliers, fitness (the inlier ratio) over all source points, as Open3D's evaluation.
    """
    started = time.perf_counter()
    with threadpool_limits(limits=1, user_api="blas"):
        src, dst = read_cloud(source, nan), read_cloud(target, nan)
        t, note = read_transform_noted(transform) if transform else (Transform.identity(src.dimension), None)
        if src.dimension != dst.dimension or t.dimension != src.dimension:
            named = f", {transform} is {t.dimension}-D" if transform else ""
            raise InputError(f"dimensions differ: {source} is {src.dimension}-D, {target} is {dst.dimension}-D{named}")
        read_done = time.perf_counter()
        diagonal = bounding_diagonal(dst.points)
        from scipy.spatial import cKDTree

        from ..core.nearest import nearest_distances

        tree = cKDTree(dst.points)  # one tree: the default inlier distance and the residuals
        distance = inlier_distance.resolve(diagonal) if inlier_distance else 3.0 * median_spacing(dst.points, tree=tree)
        residuals = nearest_distances(tree, t.apply(src.points), distance)
        inliers = residuals <= distance
        stats = residual_stats(residuals[inliers])
    gates = evaluate_gates(limits or GateLimits(), stats, inliers, diagonal, t)
    timing = {
        "read": read_done - started,
        "estimate": time.perf_counter() - read_done,
        "total": time.perf_counter() - started,
    }
    notes = (note,) if note else ()
    return CheckResult(t, residuals, inliers, distance, stats, gates, (src.info, dst.info), timing, src, dst, notes)
