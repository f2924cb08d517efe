"""The math layer: numpy and scipy only (and pykdtree, the k-d tree of core.registration.nearest); no IO, no
CLI, no open3d."""

from .estimators.closed_form import MODELS, Estimate, estimate, fit
from .estimators.conditioning import Conditioning
from .geometry.transform import Transform
from .statistics.metrics import ResidualStats, pair_residuals, residual_stats

__all__ = [
    "MODELS",
    "Conditioning",
    "Estimate",
    "ResidualStats",
    "Transform",
    "estimate",
    "fit",
    "pair_residuals",
    "residual_stats",
]
