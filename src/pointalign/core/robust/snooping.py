"""Baarda's data snooping: test every coordinate's standardized residual, remove the worst point above the
critical value, refit, repeat (Baarda 1968, "A testing procedure for use in geodetic networks").

The w-test of coordinate j is ``w_j = v_j / (sigma sqrt(q_vv,jj))`` with ``Q_vv`` the cofactor matrix of the
residuals (core.estimators.uncertainty). With an a-priori sigma, w ~ N(0, 1) under H0 and the critical value is
``k = N^-1(1 - alpha0 / 2)`` (3.29 for alpha0 = 0.001). Without one, sigma0 of the same fit is used: the
statistic is then Pope's (1976) tau, whose critical value follows from Student's t with r - 1 degrees
of freedom, ``tau_c = sqrt(r) t_c / sqrt(r - 1 + t_c^2)``.

alpha0 = 0.001 is Baarda's B-method default: with power beta0 = 0.80 it gives the non-centrality
``lambda0 = (k_{1-alpha0/2} + k_{beta0})^2 = 17.07``, the size of blunder the test finds with 80 %
probability, and the minimal detectable bias ``MDB_j = sigma sqrt(lambda0 / (p_j r_j))``. A point is one
pair: its w is the largest |w| of its d coordinates, so one pass runs d N tests and the share of
blunder-free networks that lose a point is about ``1 - (1 - alpha0)^(d N)`` (measured in the tests).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

from ...errors import DegenerateError
from ..estimators.closed_form import Estimate, estimate
from ..estimators.conditioning import minimal_pairs
from ..estimators.constrained import planar_equivalent
from ..estimators.uncertainty import _CONTROLLED, Adjustment, adjust
from ..estimators.whitened import adjust_blocks, fit_generalised, scalar_weights
from ..geometry.transform import Transform

DEFAULT_ALPHA0 = 0.001
DEFAULT_POWER = 0.80
# A coordinate with a redundancy number below this is hardly controlled by the others: a blunder in it
# barely shows in its residual (Foerstner 1987: r < 0.1 is "badly controlled").
LOW_REDUNDANCY = 0.1
_NORMAL = NormalDist()  # Wichura's AS241 quantiles, accurate to 1e-16, without importing scipy


@dataclass(frozen=True)
class Removal:
    index: int  # into the pairs
    w: float  # the point's largest |w| when it was removed
    redundancy: float  # the redundancy number of that coordinate
    iteration: int


@dataclass(frozen=True)
class SnoopingResult:
    fit: Estimate
    kept: np.ndarray  # boolean mask over the pairs
    removed: tuple[Removal, ...]
    critical: float
    alpha0: float
    statistic: str  # "w" (a-priori sigma) or "tau" (sigma0)
    adjustment: Adjustment  # of the final fit
    stopped: str  # "no_blunder", "no_redundancy" or "degenerate"
    tests: int = 0  # w-tests of the first pass (controlled coordinates): the familywise rate is 1 - (1 - alpha0)^tests


def critical_value(alpha0: float, redundancy: int, known_sigma: bool) -> float | None:
    """k for a two-sided test at alpha0: normal with a known sigma, else Pope's tau (None when r < 2)."""
    if known_sigma:
        return _NORMAL.inv_cdf(1.0 - alpha0 / 2.0)
    if redundancy < 2:
        return None
    from scipy.special import stdtrit  # Student t quantile (scipy.stats would cost seconds to import)

    tc = float(stdtrit(redundancy - 1, 1.0 - alpha0 / 2.0))
    return math.sqrt(redundancy) * tc / math.sqrt(redundancy - 1 + tc * tc)


def familywise(alpha0: float, tests: int) -> float:
    """The chance that at least one of ``tests`` independent w-tests at ``alpha0`` rejects a blunder-free network."""
    return -math.expm1(tests * math.log1p(-alpha0))


def noncentrality(alpha0: float = DEFAULT_ALPHA0, power: float = DEFAULT_POWER) -> float:
    """Baarda's lambda0 = (k_{1-alpha0/2} + k_{power})^2."""
    return (_NORMAL.inv_cdf(1.0 - alpha0 / 2.0) + _NORMAL.inv_cdf(power)) ** 2


def point_statistics(
    adjustment: Adjustment, sigma: float, rows: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Per pair (of ``rows`` only, when given): the largest |w| over its coordinates (NaN when none is
    controlled) and the redundancy number of that coordinate."""
    numbers = adjustment.redundancy_numbers if rows is None else adjustment.numbers_at(rows)
    w = np.abs(adjustment.standardized_rows(rows, sigma))
    filled = np.where(np.isnan(w), -1.0, w)  # |w| >= 0: -1 marks an untested coordinate
    columns = np.argmax(filled, axis=1)
    at = np.arange(w.shape[0])
    worst = filled[at, columns]
    tested = worst >= 0
    number = np.where(tested, numbers[at, columns], np.nan)
    return np.where(tested, worst, np.nan), number


def snoop(
    source: np.ndarray,
    target: np.ndarray,
    model: str,
    weights: np.ndarray | None = None,
    up: str = "z",
    sigma_apriori: float | None = None,
    alpha0: float = DEFAULT_ALPHA0,
    used: np.ndarray | None = None,
    method: str = "svd",
    information: np.ndarray | None = None,
) -> SnoopingResult:
    """Remove blunders one at a time (worst w first) from the ``used`` pairs until none exceeds the critical value.
    ``information``: (N, d, d) weight matrices (per-axis sigmas or covariances, core.estimators.whitened)
    instead of weights."""
    n, d = source.shape
    kept = np.ones(n, dtype=bool) if used is None else np.asarray(used, dtype=bool).copy()
    if weights is not None:
        kept &= np.asarray(weights) > 0
    solved = planar_equivalent(model, d, up)
    smallest = minimal_pairs(solved, d)
    removed: list[Removal] = []

    def refit(mask: np.ndarray) -> Estimate:
        if information is None:
            return estimate(source[mask], target[mask], model, None if weights is None else weights[mask], method, up)
        start = estimate(source[mask], target[mask], model, scalar_weights(information[mask]), method, up)
        transform = fit_generalised(source, target, model, information, up, mask, start.transform, method)
        return Estimate(transform, start.conditioning)

    def adjusted(transform: Transform, mask: np.ndarray) -> Adjustment:
        if information is None:
            return adjust(transform, source, target, model, weights, up, sigma_apriori, mask)
        return adjust_blocks(transform, source, target, model, information, up, sigma_apriori, mask)

    fit = refit(kept)
    stopped = "no_blunder"
    tests = -1
    while True:
        adjustment = adjusted(fit.transform, kept)
        sigma = sigma_apriori if sigma_apriori is not None else adjustment.sigma0
        critical = critical_value(alpha0, adjustment.redundancy, sigma_apriori is not None)
        if sigma is None or critical is None or sigma == 0.0:
            stopped = "no_redundancy"
            break
        worst, number = point_statistics(adjustment, sigma)
        if tests < 0:
            tests = int(np.count_nonzero(adjustment.redundancy_numbers[kept] > _CONTROLLED))
        worst = np.where(kept, worst, np.nan)
        if np.all(np.isnan(worst)):
            break
        i = int(np.nanargmax(worst))
        if not worst[i] > critical:
            break
        if int(kept.sum()) - 1 <= smallest:  # removing it would leave no redundancy to test the rest
            stopped = "no_redundancy"
            break
        trial = kept.copy()
        trial[i] = False
        try:
            trial_fit = refit(trial)
        except DegenerateError:
            stopped = "degenerate"
            break
        removed.append(Removal(i, float(worst[i]), float(number[i]), len(removed) + 1))
        kept, fit = trial, trial_fit
    final_critical = critical if critical is not None else math.nan
    return SnoopingResult(
        fit=fit,
        kept=kept,
        removed=tuple(removed),
        critical=final_critical,
        alpha0=alpha0,
        statistic="w" if sigma_apriori is not None else "tau",
        adjustment=adjustment,
        stopped=stopped,
        tests=max(tests, 0),
    )
