"""The math layer: numpy and scipy only (and pykdtree, the k-d tree of core.nearest); no IO, no CLI, no open3d."""

from .closed_form import MODELS, Estimate, estimate, fit
from .conditioning import Conditioning
from .metrics import ResidualStats, pair_residuals, residual_stats
from .transform import Transform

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
