"""``align`` of matched pairs: one file (or array) of pairs, or two point files paired by id or index.
The closed form or RANSAC, the surveyor's adjustment, the residuals, the gates."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ...core.estimators.closed_form import estimate
from ...core.geometry.moments import ones
from ...core.geometry.sampling import bounding_diagonal
from ...core.robust.ransac import ransac
from ...core.statistics.metrics import residual_stats
from ...core.statistics.passes import recycling
from ...errors import InputError
from ...io.clouds.cloud import Cloud
from ...io.files import InputInfo
from ...progress import report
from ..alignment import Start, gates_of, points_result, timing_of
from ..options import AlignOptions, uses_percent
from ..result import AlignResult, RansacInfo
from .pairing import Paired, index_misfit
from .stochastic import stochastic_model
from .survey import global_test_gate, survey_fit

if TYPE_CHECKING:
    from ...io.pairs.precision import PairPrecision


@dataclass(frozen=True)
class MatchedPairs:
    """Row i of ``source`` matches row i of ``target``, and where the rows came from."""

    source: np.ndarray
    target: np.ndarray
    inputs: tuple[InputInfo, ...]
    pairing: str = "pairs"  # "pairs" (one file of pairs), "index" or "id" (two point files)
    rule: str = "pairs_file"  # a key of pairing.PAIRING_RULES
    weights: np.ndarray | None = None
    ids: list[str] | None = None
    sigmas: np.ndarray | None = None
    precision: PairPrecision | None = None  # per-axis sigmas or covariances of the target coordinates
    dropped: int = 0
    detail: dict[str, Any] | None = None
    clouds: tuple[Cloud, Cloud] | None = None  # the two point files, when the rows were paired from them


def read_pairs_input(source: Any, options: AlignOptions) -> MatchedPairs:
    """The pairs of a correspondence file, or of an (N, 2d) array (source columns, then target columns)."""
    if isinstance(source, (str, bytes)) or hasattr(source, "__fspath__"):
        from ...io.pairs.correspondences import read_pairs

        pairs = read_pairs(
            str(source), options.estimation.columns, options.estimation.weights_column, options.estimation.nan
        )
        return MatchedPairs(
            pairs.source,
            pairs.target,
            (pairs.info,),
            weights=pairs.weights,
            ids=pairs.ids,
            sigmas=pairs.sigmas,
            precision=pairs.precision,
            dropped=pairs.dropped,
        )
    array = np.asarray(source, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] % 2:
        raise InputError(f"a single array of pairs must have shape (N, 2d), got {array.shape}")
    d = array.shape[1] // 2
    info = InputInfo("<pairs array>", "array", int(array.shape[0]), "")
    return MatchedPairs(array[:, :d], array[:, d:], (info,))


def paired_clouds(paired: Paired, src: Cloud, dst: Cloud, rule: str) -> MatchedPairs:
    """Two point files whose rows were matched by id or by index."""
    return MatchedPairs(
        paired.source,
        paired.target,
        (src.info, dst.info),
        pairing=paired.pairing,
        rule=rule,
        ids=paired.ids,
        dropped=src.dropped + dst.dropped,
        detail=paired.detail,
        clouds=(src, dst),
    )


def align_pairs(pairs: MatchedPairs, opts: AlignOptions, start: Start) -> AlignResult:
    """Estimate, adjust and gate the transform of matched pairs."""
    with recycling():  # the fit's C-ordered copy of a side, when the sides are views, becomes the residuals
        return _align_pairs(pairs, opts, start)


def _align_pairs(pairs: MatchedPairs, opts: AlignOptions, start: Start) -> AlignResult:
    read_done = time.perf_counter()
    report("estimating", pairs.pairing)
    x, y = pairs.source, pairs.target
    if (opts.consensus.ransac or opts.survey.robust == "snooping") and not (
        x.flags.c_contiguous and y.flags.c_contiguous
    ):  # views of one table (a mapped .npy) are for the closed form and its adjustment, which take them in
        # the C-ordered bits; RANSAC and snooping get the C-ordered sides they were checked with
        x, y = np.ascontiguousarray(x), np.ascontiguousarray(y)
    model = stochastic_model(
        pairs.weights, pairs.sigmas, pairs.precision, opts.survey.sigma, opts.estimation.up, pairs.inputs[0].path
    )
    w, sigma_unit, blocks = model.weights, model.unit, model.blocks
    if opts.survey.require_global_test and sigma_unit is None:
        raise InputError("--require-global-test needs the a-priori sigma: --sigma S or a sigma column")
    diagonal = bounding_diagonal(y) if uses_percent(opts) else np.nan
    unit = ones(x.shape[0]) if w is None else None  # held: the fit and the adjustment share it
    transform, inliers, conditioning, threshold, ransac_info = _estimate(x, y, w, opts, diagonal)
    if blocks is not None:  # the closed form (one weight per pair) starts the fit with a weight matrix per pair
        from ...core.estimators.whitened import fit_generalised

        est = opts.estimation
        transform = fit_generalised(x, y, est.model, blocks, est.up, inliers, transform, est.method)
    transform, inliers, survey = survey_fit(transform, x, y, w, inliers, opts, sigma_unit, blocks, model.kind)
    del unit
    warnings = survey.warnings
    residuals = np.sqrt(survey.adjustment.squares)  # |target - T(source)|: the same bits as pair_residuals
    stats = residual_stats(residuals if inliers.all() else residuals[inliers])
    if pairs.pairing == "index" and not opts.consensus.ransac:
        assert pairs.clouds is not None
        warnings = warnings + _index_pairing_warning(stats.rmse, y)
    estimated = time.perf_counter()
    gates = gates_of(opts, start, stats, inliers, diagonal, transform)
    if opts.survey.require_global_test:
        gates = (*gates, global_test_gate(survey))
    return points_result(
        opts,
        start,
        warnings,
        transform=transform,
        pairing=pairs.pairing,
        residuals=residuals,
        inlier_mask=inliers,
        stats=stats,
        inlier_threshold=threshold,
        conditioning=conditioning,
        inputs=pairs.inputs,
        timing=timing_of(start, read_done, estimated),
        ransac=ransac_info,
        gates=gates,
        pairing_detail=pairs.detail or {},
        dropped_rows=pairs.dropped,
        ids=pairs.ids,
        source_cloud=pairs.clouds[0] if pairs.clouds is not None else None,
        source_points=x,
        target_points=y,
        pairing_rule=pairs.rule,
        survey=survey,
    )


def _estimate(x: np.ndarray, y: np.ndarray, w: np.ndarray | None, opts: AlignOptions, diagonal: float):  # type: ignore[no-untyped-def]
    """(transform, inlier mask, conditioning, threshold, ransac info) for matched pairs."""
    if not opts.consensus.ransac:
        fitted = estimate(
            x, y, model=opts.estimation.model, weights=w, method=opts.estimation.method, up=opts.estimation.up
        )
        return fitted.transform, np.ones(x.shape[0], dtype=bool), fitted.conditioning, None, None
    if opts.consensus.threshold is None:
        raise InputError("--ransac needs --threshold (a distance such as 0.05, or 1% of the target's size)")
    scale = diagonal if np.isfinite(diagonal) else bounding_diagonal(y)
    threshold = opts.consensus.threshold.resolve_within(scale, "--threshold")
    robust = ransac(
        x,
        y,
        threshold,
        model=opts.estimation.model,
        confidence=opts.consensus.confidence,
        max_iterations=opts.consensus.max_iterations,
        seed=opts.consensus.seed,
        weights=w,
        method=opts.estimation.method,
        up=opts.estimation.up,
    )
    info = RansacInfo.from_result(robust, opts.consensus.max_iterations)
    return robust.transform, robust.inliers, robust.conditioning, threshold, info


def _index_pairing_warning(rmse: float | None, target: np.ndarray) -> tuple[str, ...]:
    """``--pairing index`` was asked for and stays allowed; when the fit says the rows do not match, say so."""
    ratio = index_misfit(rmse, target)
    if ratio is not None:
        return (
            f"rows were paired by index (--pairing index) and the rmse is {ratio:.0%} of the target's spread: "
            "if the rows do not correspond, use --pairing features or an id column",
        )
    return ()
