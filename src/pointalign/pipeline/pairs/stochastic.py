"""The stochastic model of matched pairs: one weight or one sigma per pair, or per-axis sigmas and covariances
of the target coordinates (io.pairs.precision), turned into what the adjustment weighs the pairs with."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...io.pairs.precision import PairPrecision
from .survey import pair_weights


@dataclass(frozen=True)
class StochasticModel:
    """``weights`` (one per pair) or ``blocks`` (a weight matrix per pair), and the sigma of unit weight."""

    kind: str  # "unit", "weights", "sigma", or io.pairs.precision's kinds
    weights: np.ndarray | None
    blocks: np.ndarray | None
    unit: float | None  # the a-priori sigma of unit weight (None: no a-priori sigma, no global test)


def stochastic_model(
    weights: np.ndarray | None,
    sigmas: np.ndarray | None,
    precision: PairPrecision | None,
    sigma: float | None,
    up: str,
    path: str,
) -> StochasticModel:
    """The weights of the pairs. With per-axis sigmas or covariances ``C_i`` the weight matrices are
    ``P_i = sigma_u^2 C_i^-1`` with sigma_u = --sigma or, without it, the RMS of every coordinate's sigma
    (as the one-sigma column's RMS): sigma0 stays in data units and the global test compares with ``C_i``."""
    if precision is None:
        w, unit = pair_weights(weights, sigmas, sigma, path)
        kind = "sigma" if sigmas is not None else ("weights" if weights is not None else "unit")
        return StochasticModel(kind, w, None, unit)
    from ...core.estimators.whitened import scalar_weights, weight_blocks

    covariances = precision.covariances(up)
    rms = float(np.sqrt(np.mean(np.einsum("nii->n", covariances)) / covariances.shape[1]))
    unit = sigma if sigma is not None else rms
    blocks = weight_blocks(covariances, unit)
    return StochasticModel(precision.kind, scalar_weights(blocks), blocks, unit)
