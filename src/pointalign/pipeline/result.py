"""The one result object of an alignment, and its JSON document (schema pointalign.result/1)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core.estimators.conditioning import Conditioning
from ..core.geometry.transform import Transform
from ..core.statistics.metrics import ResidualStats
from ..io.files import InputInfo
from ..version import __version__
from .gates import Gate

SCHEMA = "pointalign.result/1"


@dataclass(frozen=True)
class RansacInfo:
    seed: int
    iterations: int
    confidence: float
    threshold: float
    max_iterations: int
    stopped: str  # "confidence" (adaptive stop) or "max_iterations"

    @classmethod
    def from_result(cls, result: Any, max_iterations: int) -> RansacInfo:
        """From a core RansacResult and the sample budget it was given."""
        return cls(result.seed, result.iterations, result.confidence, result.threshold, max_iterations, result.stopped)

    def to_dict(self) -> dict[str, Any]:
        return {
            "seed": self.seed,
            "iterations": self.iterations,
            "confidence": self.confidence,
            "threshold": self.threshold,
            "max_iterations": self.max_iterations,
            "stopped": self.stopped,
        }


@dataclass(frozen=True)
class IcpInfo:
    method: str
    iterations: int
    converged: bool
    max_distance: float
    fitness: float
    rmse: float
    history: tuple[tuple[int, float, float, float], ...]  # (iteration, max_distance, fitness, rmse)
    levels: tuple[int, ...] = ()  # iterations per level (coarse, fine) when ICP ran coarse to fine

    @classmethod
    def from_result(cls, result: Any, method: str) -> IcpInfo:
        steps = tuple((s.iteration, s.max_distance, s.fitness, s.rmse) for s in result.history)
        levels = tuple(getattr(result, "levels", ()))
        return cls(
            method, result.iterations, result.converged, result.max_distance, result.fitness, result.rmse, steps, levels
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "iterations": self.iterations,
            "converged": self.converged,
            "max_distance": self.max_distance,
            "fitness": self.fitness,
            "rmse": self.rmse,
            "history": [{"iteration": i, "max_distance": d, "fitness": f, "rmse": r} for i, d, f, r in self.history],
            "levels": [
                {"level": name, "iterations": n}
                for name, n in zip(("coarse", "fine") if len(self.levels) == 2 else (), self.levels, strict=False)
            ],
        }


@dataclass(frozen=True)
class AlignResult:
    transform: Transform
    model: str
    method: str
    pairing: str
    residuals: np.ndarray  # per pair, all pairs (inliers and outliers)
    inlier_mask: np.ndarray  # per pair
    stats: ResidualStats  # over the inliers
    inlier_threshold: float | None
    conditioning: Conditioning
    inputs: tuple[InputInfo, ...]
    timing: dict[str, float]
    ransac: RansacInfo | None = None
    gates: tuple[Gate, ...] = ()
    pairing_detail: dict[str, Any] = field(default_factory=dict)
    dropped_rows: int = 0
    ids: list[str] | None = None
    icp: IcpInfo | None = None
    source_cloud: Any = None  # the source Cloud when the inputs were clouds (for -o)
    source_points: Any = None  # what was aligned (pairs or clouds), for the report's views
    target_points: Any = None
    warnings: tuple[str, ...] = ()
    up: str | None = None  # the vertical axis of a constrained model (yaw, yaw-similarity, planar)
    pairing_rule: str | None = None  # which rule of --pairing chose the pairing (pipeline.pairs.pairing.PAIRING_RULES)
    survey: Any = None  # pipeline.pairs.survey.Survey for correspondence fits: the uncertainty block
    helmert_convention: str = "position_vector"
    verification: Any = None  # pipeline.verify.verification.Verification, for registrations of clouds

    @property
    def dimension(self) -> int:
        return self.transform.dimension

    @property
    def status(self) -> str:
        if self.verification is not None and not self.verification.confident:
            return "unverified"  # only with --accept-unverified: otherwise the registration raised
        return "ok" if all(g.passed for g in self.gates) else "gate_failed"

    @property
    def inlier_count(self) -> int:
        return int(np.count_nonzero(self.inlier_mask))

    def __repr__(self) -> str:
        """One line a Python user can read (the arrays are in the fields and in ``to_dict()``)."""
        rmse = self.stats.rmse
        shown = "None" if rmse is None else f"{rmse:.6g}"
        return (
            f"AlignResult(status={self.status!r}, model={self.model!r}, dimension={self.dimension}, "
            f"pairing={self.pairing!r}, rotation_deg={self.transform.rotation_angle_deg:.6g}, rmse={shown}, "
            f"inliers={self.inlier_count}/{int(self.inlier_mask.shape[0])})"
        )

    def to_dict(self) -> dict[str, Any]:
        t = self.transform
        total = int(self.inlier_mask.shape[0])
        document: dict[str, Any] = {
            "schema": SCHEMA,
            "version": __version__,
            "status": self.status,
            "model": self.model,
            "dimension": self.dimension,
            "pairing": self.pairing,
            "pairing_rule": self.pairing_rule,
            "transform": transform_block(t),
            "residuals": self.stats.to_dict(),
            "inliers": {
                "count": self.inlier_count,
                "total": total,
                "ratio": self.inlier_count / total if total else None,
                "threshold": self.inlier_threshold,
            },
            "conditioning": self.conditioning.to_dict(),
            "ransac": None if self.ransac is None else self.ransac.to_dict(),
            "icp": None if self.icp is None else self.icp.to_dict(),
            "verification": None if self.verification is None else self.verification.to_dict(),
            "gates": [g.to_dict() for g in self.gates],
            "inputs": [i.to_dict() for i in self.inputs],
            "method": self.method,
            "dropped_rows": self.dropped_rows,
            "timing_s": dict(self.timing),
        }
        if self.pairing_detail:
            document["pairing_detail"] = self.pairing_detail
        if self.warnings:
            document["warnings"] = list(self.warnings)
        if self.up is not None:
            document["up"] = self.up
        from .pairs.survey import survey_blocks  # the survey's blocks live with the survey

        document.update(survey_blocks(t, self.survey, self.ids, self.inlier_mask, self.helmert_convention))
        return document


def transform_block(t: Transform) -> dict[str, Any]:
    """The document's ``transform``: the matrix, its parts and its inverse, source to target."""
    axis = t.rotation_axis
    return {
        "maps": "source_to_target",
        "matrix": t.matrix.tolist(),
        "rotation": t.rotation.tolist(),
        "translation": t.translation.tolist(),
        "scale": t.scale,
        "inverse": t.inverse().matrix.tolist(),
        "rotation_angle_deg": t.rotation_angle_deg,
        "rotation_axis": None if axis is None else axis.tolist(),
    }


def error_document(kind: str, message: str) -> dict[str, Any]:
    return {"schema": SCHEMA, "version": __version__, "status": "error", "error": {"kind": kind, "message": message}}
