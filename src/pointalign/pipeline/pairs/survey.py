"""The surveyor's view of a correspondence fit: uncertainty, the global test, data snooping, per-point
residual components and the Helmert parameters (the ``uncertainty`` and ``helmert`` blocks)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ...core.estimators.constrained import axes
from ...core.estimators.helmert import CONVENTIONS, parameter_std, parameters
from ...core.geometry.transform import Transform
from ...errors import InputError
from ..gates import Gate

if TYPE_CHECKING:  # imported where used: a result document of two clouds needs only the Helmert block
    from ...core.estimators.uncertainty import Adjustment, GlobalTest
    from ...core.robust.snooping import Removal


@dataclass(frozen=True)
class Survey:
    """Everything the ``uncertainty`` block reports, for one fit."""

    model: str
    up: str
    adjustment: Adjustment
    test: GlobalTest | None
    alpha: float
    removed: tuple[Removal, ...]
    robust: str | None
    alpha0: float
    critical: float | None  # the w / tau critical value (snooping)
    statistic: str  # "w" or "tau"
    warnings: tuple[str, ...]
    stochastic: str = "unit"  # pipeline.pairs.stochastic's kind: unit, weights, sigma, axes, ...
    tests: int = 0  # the w-tests of snooping's first pass (controlled coordinates), for the familywise rate

    @property
    def sigma(self) -> float | None:
        return self.adjustment.sigma


def pair_weights(
    weights: np.ndarray | None, sigmas: np.ndarray | None, sigma: float | None, path: str
) -> tuple[Any, ...]:
    """(weights, sigma of unit weight) from a weight column, a per-pair sigma column and --sigma.

    With a sigma column the weights are ``p_i = sigma_u^2 / sigma_i^2`` (sigma_u = --sigma, or the RMS
    of the column), so that sigma0 stays in data units and the global test compares with sigma_i."""
    if sigmas is None:
        return weights, sigma
    if weights is not None:
        raise InputError(f"{path}: a weight column and a sigma column both weight the pairs: give one of them")
    unit = sigma if sigma is not None else float(np.sqrt(np.mean(sigmas * sigmas)))
    return (unit / sigmas) ** 2, unit


def survey_fit(
    transform: Transform,
    source: np.ndarray,
    target: np.ndarray,
    weights: np.ndarray | None,
    used: np.ndarray,
    options: Any,
    sigma: float | None,
    blocks: np.ndarray | None = None,
    stochastic: str = "unit",
) -> tuple[Transform, np.ndarray, Survey]:
    """Snooping (when asked) on the ``used`` pairs, then the adjustment of the final fit.
    Returns the (possibly refitted) transform, the final inlier mask and the Survey."""
    from ...core.estimators.uncertainty import adjust, global_test
    from ...core.estimators.whitened import adjust_blocks
    from ...core.robust.snooping import LOW_REDUNDANCY, snoop

    model, up = options.estimation.model, options.estimation.up
    removed: tuple[Removal, ...] = ()
    tests = 0
    critical = None
    statistic = "w" if sigma is not None else "tau"
    warnings: list[str] = []
    if options.survey.robust == "snooping":
        snooped = snoop(
            source, target, model, weights, up, sigma, options.survey.alpha0, used, options.estimation.method, blocks
        )
        tests = snooped.tests
        transform, used, adjustment = snooped.fit.transform, snooped.kept, snooped.adjustment
        removed, critical, statistic = snooped.removed, snooped.critical, snooped.statistic
        if snooped.stopped == "no_redundancy" and snooped.removed:
            warnings.append("data snooping stopped: removing another point would leave no redundancy")
        total = int(np.count_nonzero(used)) + len(removed)
        if len(removed) > max(1, total // 10):
            warnings.append(
                f"data snooping removed {len(removed)} of {total} pairs: that many blunders suggests a wrong model "
                "(a scale or a tilt it lacks) or too small a --sigma; gross contamination is --ransac's job"
            )
    elif blocks is not None:
        adjustment = adjust_blocks(transform, source, target, model, blocks, up, sigma, used)
    else:
        adjustment = adjust(transform, source, target, model, weights, up, sigma, used)
    test = global_test(adjustment, sigma, options.survey.alpha) if sigma is not None else None
    low = [int(i) for i in adjustment.weakly_controlled(LOW_REDUNDANCY)]
    if low:
        warnings.append(
            f"{len(low)} point(s) with a redundancy number below {LOW_REDUNDANCY:g} (not controlled by the others: "
            f"a blunder there hardly shows in the residuals): rows {', '.join(str(i) for i in low[:10])}"
            + (" ..." if len(low) > 10 else "")
        )
    if adjustment.redundancy <= 0:
        warnings.append("no redundancy: as many unknowns as observations, so sigma0 and the tests are undefined")
    survey = Survey(
        model,
        up,
        adjustment,
        test,
        options.survey.alpha,
        removed,
        options.survey.robust,
        options.survey.alpha0,
        critical,
        statistic,
        tuple(warnings),
        stochastic,
        tests,
    )
    return transform, used, survey


def _null(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


@dataclass(frozen=True)
class Flags:
    """Per-pair flags as boolean arrays; ``flags[i]`` lists pair i's names (built only for the rows shown)."""

    removed: np.ndarray
    outlier: np.ndarray
    low_redundancy: np.ndarray
    w_above_critical: np.ndarray

    def __getitem__(self, i: int) -> list[str]:
        names = ("removed", "outlier", "low_redundancy", "w_above_critical")
        return [name for name in names if getattr(self, name)[i]]


def point_table(survey: Survey, inliers: np.ndarray, rows: np.ndarray | None = None) -> dict[str, Any]:
    """Per pair (arrays; of ``rows`` only, in that order, when given): residual components, horizontal and
    vertical parts, redundancy, w, MDB and flags. Every value of a row depends on that pair alone."""
    from ...core.robust.snooping import LOW_REDUNDANCY, noncentrality, point_statistics

    adj = survey.adjustment

    def pick(values: np.ndarray) -> np.ndarray:
        return values if rows is None else values[rows]

    v = pick(adj.residuals)
    numbers = adj.redundancy_numbers if rows is None else adj.numbers_at(rows)
    used, weights = pick(adj.used), pick(adj.weights)
    n, d = v.shape
    if d == 3:
        h1, h2, vert = axes(survey.up)
        horizontal, vertical = np.hypot(v[:, h1], v[:, h2]), v[:, vert]
    else:
        horizontal, vertical = np.hypot(v[:, 0], v[:, 1]), None
    sigma = survey.sigma
    if sigma is not None and sigma > 0:
        w, number = point_statistics(adj, sigma, rows)
    else:
        w = number = np.full(n, np.nan)
    index = np.arange(n) if rows is None else np.asarray(rows)
    removed = np.zeros(n, dtype=bool)
    for r in survey.removed:  # a removed point keeps the w it was removed with
        for at in np.flatnonzero(index == r.index) if rows is not None else (r.index,):
            w[at], number[at] = r.w, r.redundancy
            removed[at] = True
    weakest = np.where(used, np.min(np.where(used[:, None], numbers, 1.0), axis=1), np.nan)
    mdb = np.full(n, np.nan)
    if sigma is not None and adj.information is not None:  # the weakest test: smallest P_jj r_j of the pair
        tested = np.where(used[:, None], adj.tested_weights(rows) * numbers, np.inf).min(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            mdb = np.where(used & (tested > 0), sigma * np.sqrt(noncentrality(survey.alpha0) / tested), np.nan)
    elif sigma is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            mdb = np.where(weakest > 0, sigma * np.sqrt(noncentrality(survey.alpha0) / (weights * weakest)), np.nan)
    above = np.isfinite(w) & (w > survey.critical) if survey.critical is not None else np.zeros(n, dtype=bool)
    outlier = ~removed & ~pick(np.asarray(inliers, dtype=bool))
    flags = Flags(removed, outlier, weakest < LOW_REDUNDANCY, above & ~removed)
    return {
        "residuals": v,
        "horizontal": horizontal,
        "vertical": vertical,
        "w": w,
        "redundancy": number,
        "redundancy_numbers": numbers,
        "mdb": mdb,
        "flags": flags,
        "squares": pick(adj.squares),  # |v|^2, for the order of the document's rows
    }


# The document lists at most this many points (worst first); --residuals-out always has every pair.
DOCUMENT_POINTS = 1_000  # a control network has tens to hundreds; a million pairs would cost 0.3 s to list


def worst_first(table: dict[str, Any], limit: int = DOCUMENT_POINTS) -> np.ndarray:
    """Positions in ``table`` of its ``limit`` worst pairs, ordered by |w| (then residual) descending; ties
    by position. (Every pair tied with the limit-th one's w is ranked, so ties at the cut are by residual.)"""
    w = np.where(np.isfinite(table["w"]), table["w"], -1.0)
    residual = np.sqrt(table["squares"])
    index = np.arange(w.shape[0])
    if limit < w.shape[0]:  # the pairs with a w among the top ``limit`` first (linear time), then sort those
        cut = np.partition(w, w.shape[0] - limit)[w.shape[0] - limit]
        index = np.flatnonzero(w >= cut)
    order = np.lexsort((index, -residual[index], -w[index]))
    return index[order[:limit]]


def point_rows(
    survey: Survey, ids: list[str] | None, inliers: np.ndarray, limit: int = DOCUMENT_POINTS
) -> list[dict[str, Any]]:
    """The document's per-point rows, worst first (the redundancy numbers of the candidates only, when a
    bound on them says which pairs can be among the worst: pipeline.pairs.worst_points)."""
    from .worst_points import candidates

    rows = candidates(survey, limit)
    table = point_table(survey, inliers, rows)
    positions = worst_first(table, limit).tolist()
    v = table["residuals"]
    d = v.shape[1]
    listed = []
    for at in positions:
        i = at if rows is None else int(rows[at])
        row: dict[str, Any] = {"index": i, "id": None if ids is None else ids[i]}
        for k, axis in enumerate("xyz"[:d]):
            row[f"d{axis}"] = float(v[at, k])
        row["residual"] = float(np.linalg.norm(v[at]))
        row["horizontal"] = float(table["horizontal"][at])
        row["vertical"] = None if table["vertical"] is None else float(table["vertical"][at])
        row["redundancy"] = _null(table["redundancy"][at])
        row["redundancy_numbers"] = [_null(x) for x in table["redundancy_numbers"][at]]
        row["w"] = _null(table["w"][at])
        row["mdb"] = _null(table["mdb"][at])
        row["flags"] = table["flags"][at]
        listed.append(row)
    return listed


def survey_blocks(
    transform: Transform, survey: Survey | None, ids: list[str] | None, inliers: np.ndarray, convention: str
) -> dict[str, Any]:
    """The result document's survey blocks, in its order: ``uncertainty`` (None without a survey, as for
    clouds) and, for a 3-D transform, ``helmert``."""
    blocks: dict[str, Any] = {"uncertainty": None if survey is None else uncertainty_block(survey, ids, inliers)}
    if transform.dimension == 3:
        blocks["helmert"] = helmert_block(transform, survey, convention)
    return blocks


def uncertainty_block(survey: Survey, ids: list[str] | None, inliers: np.ndarray) -> dict[str, Any]:
    from ...core.robust.snooping import familywise, noncentrality

    adj = survey.adjustment
    cov = adj.covariance
    std = adj.std
    test = survey.test
    return {
        "model": survey.model,
        "parameters": list(adj.parameters),
        "rotation": "small-angle vector (radians) about the target axes at the estimate: R' = exp([omega]x) R",
        "observations": adj.observations,
        "unknowns": adj.unknowns,
        "redundancy": adj.redundancy,
        "sigma0": adj.sigma0,
        "sigma_apriori": adj.sigma_apriori,
        "stochastic_model": survey.stochastic,
        "covariance_scaled_by": None if cov is None else ("a_priori" if adj.sigma_apriori is not None else "sigma0"),
        "covariance": None if cov is None else cov.tolist(),
        "std": None if std is None else dict(zip(adj.parameters, (float(s) for s in std), strict=True)),
        "global_test": None
        if test is None
        else {
            "statistic": test.statistic,
            "dof": test.dof,
            "alpha": test.alpha,
            "critical": test.critical,
            "variance_factor": test.variance_factor,
            "passed": test.passed,
        },
        "snooping": None
        if survey.robust != "snooping"
        else {
            "statistic": survey.statistic,
            "alpha0": survey.alpha0,
            "critical": _null(survey.critical),
            "noncentrality": noncentrality(survey.alpha0),
            "tests": survey.tests,
            "familywise_alpha": familywise(survey.alpha0, survey.tests),
            "removed": [
                {"index": r.index, "id": None if ids is None else ids[r.index], "w": r.w, "redundancy": r.redundancy}
                for r in survey.removed
            ],
        },
        "points": point_rows(survey, ids, inliers),
        "points_listed": min(DOCUMENT_POINTS, int(inliers.shape[0])),
        "warnings": list(survey.warnings),
    }


def helmert_block(transform: Transform, survey: Survey | None, convention: str) -> dict[str, Any] | None:
    """The seven parameters with their standard deviations in both conventions, and the PROJ strings."""
    if transform.dimension != 3:
        return None
    from ...io.writers.geodetic import proj_string

    block: dict[str, Any] = {"convention": convention, "units": {"x": "data units", "rx": "arc-seconds", "s": "ppm"}}
    cov = survey.adjustment.covariance if survey is not None else None
    for name in CONVENTIONS:
        entry: dict[str, Any] = {"parameters": parameters(transform, name)}
        entry["std"] = None if cov is None else parameter_std(transform, name, cov, survey.adjustment.parameters)  # type: ignore[union-attr]
        entry["proj"] = proj_string(transform, name)
        block[name] = entry
    return block


def global_test_gate(survey: Survey) -> Gate:
    """``--require-global-test``: the chi-square statistic against its critical value."""
    test = survey.test
    if test is None:
        return Gate("global_test", None, None, False, "no redundancy: the global test is undefined")  # type: ignore[arg-type]
    return Gate("global_test", test.critical, test.statistic, test.passed)


def moved_point_sigmas(document_path: str, moved: np.ndarray, points: np.ndarray) -> dict[str, np.ndarray]:
    """Per-point standard deviations of ``T(points)`` from the covariance in a result document."""
    import json

    from ...core.estimators.uncertainty import point_covariance
    from ...io.files import read_bytes

    data, _ = read_bytes(document_path)
    try:
        document = json.loads(data)
        block = document.get("uncertainty") if isinstance(document, dict) else None
        covariance = None if not isinstance(block, dict) else block.get("covariance")
        model = document["model"]
    except (ValueError, KeyError, TypeError, AttributeError):
        covariance = None
    if covariance is None:
        raise InputError(
            f"{document_path}: --covariance needs a result document (.json) of a correspondence fit with an "
            "uncertainty block (covariance); this transform has none"
        )
    transform = Transform.from_matrix(np.asarray(document["transform"]["matrix"], dtype=np.float64))
    cov = np.asarray(covariance, dtype=np.float64)
    per_point = point_covariance(cov, transform, points, model, document.get("up") or "z")
    std = np.sqrt(np.clip(np.einsum("nii->ni", per_point), 0.0, None))
    out = {f"sigma_{a}": std[:, k].copy() for k, a in enumerate("xyz"[: points.shape[1]])}
    out["sigma"] = np.sqrt(np.sum(std * std, axis=1))
    del moved
    return out
