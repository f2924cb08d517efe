"""The ``align`` use case, shared by the CLI and library users: read, pair, estimate, measure, gate."""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from ..core.closed_form import estimate
from ..core.conditioning import Conditioning, image_conditioning, measure, require_well_posed
from ..core.metrics import residual_stats
from ..core.moments import ones, weighted_moments
from ..core.ransac import ransac
from ..core.sampling import bounding_diagonal
from ..errors import InputError
from ..io.cloud import Cloud
from ..io.clouds import read_cloud
from ..io.files import InputInfo
from ..io.image import is_image, read_image
from ..progress import report
from .gates import GateLimits, evaluate_gates
from .held_clouds import HeldPair
from .options import AlignOptions, Distance
from .pairing import index_misfit, pair_points, pairing_rule, require_rows_correspond
from .result import AlignResult, IcpInfo, RansacInfo
from .survey import global_test_gate, pair_weights, survey_fit


def _is_path(value: Any) -> bool:
    return isinstance(value, (str, bytes)) or hasattr(value, "__fspath__")


def _as_cloud(value: Any, name: str, nan: str) -> Cloud:
    if isinstance(value, Cloud):
        return value
    if _is_path(value):
        return read_cloud(str(value), nan)
    points = np.asarray(value, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] not in (2, 3):
        raise InputError(f"{name} points must be an (N, 2) or (N, 3) array, got shape {points.shape}")
    return Cloud(points, info=InputInfo(f"<{name} array>", "array", int(points.shape[0]), ""))


def _pairs_from_file_or_array(source: Any, options: AlignOptions) -> dict[str, Any]:
    if _is_path(source):
        from ..io.correspondences import read_pairs

        pairs = read_pairs(str(source), options.columns, options.weights_column, options.nan)
        return {
            "source": pairs.source,
            "target": pairs.target,
            "weights": pairs.weights,
            "ids": pairs.ids,
            "inputs": (pairs.info,),
            "dropped": pairs.dropped,
            "sigmas": pairs.sigmas,
        }
    array = np.asarray(source, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] % 2:
        raise InputError(f"a single array of pairs must have shape (N, 2d), got {array.shape}")
    d = array.shape[1] // 2
    info = InputInfo("<pairs array>", "array", int(array.shape[0]), "")
    return {
        "source": array[:, :d],
        "target": array[:, d:],
        "weights": None,
        "ids": None,
        "inputs": (info,),
        "dropped": 0,
    }


def _estimate_pairs(x: np.ndarray, y: np.ndarray, w: np.ndarray | None, opts: AlignOptions, diagonal: float):  # type: ignore[no-untyped-def]
    """(transform, inlier mask, conditioning, threshold, ransac info) for matched pairs."""
    if not opts.ransac:
        fitted = estimate(x, y, model=opts.model, weights=w, method=opts.method, up=opts.up)
        return fitted.transform, np.ones(x.shape[0], dtype=bool), fitted.conditioning, None, None
    if opts.threshold is None:
        raise InputError("--ransac needs --threshold (a distance such as 0.05, or 1% of the target's size)")
    scale = diagonal if np.isfinite(diagonal) else bounding_diagonal(y)
    threshold = opts.threshold.resolve_within(scale, "--threshold")
    robust = ransac(
        x,
        y,
        threshold,
        model=opts.model,
        confidence=opts.confidence,
        max_iterations=opts.max_iterations,
        seed=opts.seed,
        weights=w,
        method=opts.method,
        up=opts.up,
    )
    info = RansacInfo.from_result(robust, opts.max_iterations)
    return robust.transform, robust.inliers, robust.conditioning, threshold, info


def _cloud_conditioning(source: np.ndarray, target: np.ndarray, model: str) -> Conditioning:
    """Conditioning of the clouds themselves (there are no pairs): equal-size strided samples. A cloud on
    a line, or one point repeated, is refused: no registration can fix the rotation about that line."""
    n = min(source.shape[0], target.shape[0])
    a = source[np.linspace(0, source.shape[0] - 1, n).astype(int)] if source.shape[0] > n else source
    b = target[np.linspace(0, target.shape[0] - 1, n).astype(int)] if target.shape[0] > n else target
    moments = weighted_moments(a, b, None)
    conditioning = measure(moments)
    require_well_posed(model, moments, conditioning)
    return conditioning


def _register_clouds(
    x: np.ndarray | None,
    y: np.ndarray | None,
    pairing: str,
    opts: AlignOptions,
    diagonal: float,
    init: Any,
    held: HeldPair | None = None,
) -> tuple[Any, ...]:
    """Registration without correspondences, and what the result needs from it. With ``held`` (x and y None)
    the points are the held clouds', handed to the registration as its only reference to them."""
    from .register import register  # scipy.spatial: 0.2 s that pairs never pay

    if held is not None:
        x, y = held.source.points, held.target.points
    assert x is not None and y is not None
    if x.shape[1] != y.shape[1]:
        raise InputError(f"the clouds' dimensions differ: {x.shape[1]}-D source, {y.shape[1]}-D target")
    if init is not None and init.dimension != x.shape[1]:
        raise InputError(f"--init {opts.init} is a {init.dimension}-D transform and the clouds are {x.shape[1]}-D")
    if pairing == "features" and x.shape[1] != 3:
        raise InputError(
            f"registration without correspondences (--pairing features) needs 3-D clouds; for {x.shape[1]}-D "
            "scans use --pairing phase (phase correlation), --pairing nearest (point-to-point ICP) from --init, "
            "or matched points"
        )
    conditioning = _cloud_conditioning(x, y, opts.model)
    threshold = opts.threshold.resolve_within(diagonal, "--threshold") if opts.threshold is not None else None
    dimension = x.shape[1]
    if held is None:
        reg = register(x, y, pairing, opts, init=init, threshold=threshold)
    else:  # the arguments are register's only references: the points go once it has its local copies
        del x, y
        reg = register(held.source.take(), held.target.take(), pairing, opts, init=init, threshold=threshold)
    ransac_info = RansacInfo.from_result(reg.ransac, opts.max_iterations) if reg.ransac is not None else None
    method = opts.icp_method_for(dimension)
    icp_info = IcpInfo.from_result(reg.icp, method) if reg.icp is not None else None
    return (
        reg.transform,
        reg.residuals,
        reg.inliers,
        reg.inlier_distance,
        conditioning,
        ransac_info,
        icp_info,
        reg.detail,
        reg.warnings,
        reg.verification,
    )


def align(source: Any, target: Any = None, options: AlignOptions | None = None, **kwargs: Any) -> AlignResult:
    """Estimate the transform that maps ``source`` onto ``target``.

    ``source`` alone is a correspondence file (or an (N, 2d) array); with ``target`` both are point
    or cloud files (or (N, d) arrays or Clouds), paired by id or index, or registered without
    correspondences (features, nearest). Options are an AlignOptions or its fields as keywords.
    BLAS runs on one thread here so that results are the same bytes whatever the thread count.
    """
    opts = options if options is not None else AlignOptions(**_coerce(kwargs))
    started = time.perf_counter()
    # Transforms named by options are read first: a wrong path fails before any work is done.
    if opts.init or opts.expect:
        from ..io.transforms import read_transform_noted
    init, init_note = read_transform_noted(opts.init) if opts.init else (None, None)
    expected, expect_note = read_transform_noted(opts.expect) if opts.expect else (None, None)
    notes = tuple(note for note in (init_note, expect_note) if note)
    if target is not None and is_image(source) and is_image(target):
        return _align_images(str(source), str(target), opts, started)
    if target is not None:
        from .outofcore import align_out_of_core, out_of_core_streams

        streams = out_of_core_streams(source, target, opts)
        if streams is not None:
            with threadpool_limits(limits=1, user_api="blas"):
                return align_out_of_core(*streams, opts)
    held = None  # the clouds during their registration (below)
    with threadpool_limits(limits=1, user_api="blas"):
        if target is None:
            report("reading", str(source) if _is_path(source) else "pairs")
            data = _pairs_from_file_or_array(source, opts)
            data.update(pairing="pairs", detail={}, cloud=None, rule="pairs_file")
        else:
            report("reading", str(source) if _is_path(source) else "source")
            src = _as_cloud(source, "source", opts.nan)
            report("reading", str(target) if _is_path(target) else "target")
            dst = _as_cloud(target, "target", opts.nan)
            choice = pairing_rule(opts.pairing, src, dst, opts.model)
            pairing = choice.pairing
            data = {
                "inputs": (src.info, dst.info),
                "dropped": src.dropped + dst.dropped,
                "cloud": src,
                "pairing": pairing,
                "rule": choice.rule,
                "weights": None,
            }
            if pairing in ("index", "id"):
                paired = pair_points(pairing, src, dst)
                data.update(source=paired.source, target=paired.target, ids=paired.ids, detail=paired.detail)
            else:
                data.update(source=src.points, target=dst.points, ids=None, detail={})
        read_done = time.perf_counter()
        report("estimating", data["pairing"])
        x, y, w = data["source"], data["target"], data["weights"]
        survey = None
        if data["pairing"] in _REGISTRATIONS and (opts.sigma is not None or opts.require_global_test):
            raise InputError(
                f"--sigma and --require-global-test test matched pairs; --pairing {data['pairing']} registers clouds "
                "without pairs (give matched points: an id column, or --pairing index)"
            )
        if opts.robust is not None and data["pairing"] in _REGISTRATIONS:
            raise InputError("--robust snooping tests matched pairs; clouds registered without pairs have none")
        if data["pairing"] not in _REGISTRATIONS:
            w, sigma_unit = pair_weights(w, data.get("sigmas"), opts.sigma, data["inputs"][0].path)
            if opts.require_global_test and sigma_unit is None:
                raise InputError("--require-global-test needs the a-priori sigma: --sigma S or a sigma column")
        diagonal = bounding_diagonal(y) if _uses_percent(opts) or data["pairing"] in _REGISTRATIONS else np.nan
        icp_info = None
        verification = None
        warnings: tuple[str, ...] = ()
        if data["pairing"] in _REGISTRATIONS:
            if x.shape[1] != y.shape[1]:  # name the files: which one is not what the user thinks
                a, b = data["inputs"]
                raise InputError(f"the clouds' dimensions differ: {a.path} is {x.shape[1]}-D, {b.path} {y.shape[1]}-D")
            from .register import SpanError

            viewed = _with_viewpoints(opts, data["inputs"])
            if _is_path(source) and _is_path(target):  # read here: nobody else holds the points
                held = HeldPair(src, dst)  # big float32 clouds held narrow (pipeline/held_clouds.py)
                x = y = data["source"] = data["target"] = data["cloud"] = None
                del src, dst
            try:
                registered = _register_clouds(x, y, data["pairing"], viewed, diagonal, init, held)
            except SpanError as exc:
                a, b = data["inputs"]
                raise InputError(f"{a.path}, {b.path}: {exc}") from None
            transform, residuals, inliers, threshold, conditioning, ransac_info, icp_info, detail, warnings = (
                registered[:9]
            )
            verification = registered[9]
            data["detail"] = detail
        else:
            unit = ones(x.shape[0]) if w is None else None  # held: the fit and the adjustment share it
            transform, inliers, conditioning, threshold, ransac_info = _estimate_pairs(x, y, w, opts, diagonal)
            transform, inliers, survey = survey_fit(transform, x, y, w, inliers, opts, sigma_unit)
            del unit
            warnings = survey.warnings
            residuals = np.sqrt(survey.adjustment.squares)  # |target - T(source)|: the same bits as pair_residuals
        stats = residual_stats(residuals if inliers.all() else residuals[inliers])
        if data["pairing"] == "index" and not opts.ransac:
            if data["rule"] == "tables_equal_counts":
                require_rows_correspond(stats.rmse, src, dst)
            else:
                warnings = warnings + _index_pairing_warning(stats.rmse, y)
    estimated = time.perf_counter()
    limits = GateLimits(
        opts.max_rmse,
        opts.max_p95,
        opts.min_inlier_ratio,
        expected,
        opts.max_rotation_error,
        opts.max_translation_error,
    )
    if limits.expect is not None and limits.expect.dimension != transform.dimension:
        raise InputError(
            f"{opts.expect}: a {limits.expect.dimension}-D transform, the data are {transform.dimension}-D"
        )
    gates = evaluate_gates(limits, stats, inliers, diagonal, transform)
    if opts.require_global_test and survey is not None:
        gates = (*gates, global_test_gate(survey))
    timing = {"read": read_done - started, "estimate": estimated - read_done, "total": time.perf_counter() - started}
    if verification is not None:
        timing["verification"] = verification.seconds  # part of "estimate"
    if held is not None:  # given back last: the residual statistics' copies came and went without them
        src, dst = held.clouds()
        x, y, data["cloud"] = src.points, dst.points, src
        del held
    return AlignResult(
        transform=transform,
        model=opts.model,
        method=opts.method,
        pairing=data["pairing"],
        residuals=residuals,
        inlier_mask=inliers,
        stats=stats,
        inlier_threshold=threshold,
        conditioning=conditioning,
        inputs=data["inputs"],
        timing=timing,
        ransac=ransac_info,
        gates=gates,
        pairing_detail=data["detail"],
        dropped_rows=data["dropped"],
        ids=data["ids"],
        icp=icp_info,
        source_cloud=data["cloud"],
        source_points=x,
        target_points=y,
        warnings=(*notes, *warnings),
        up=opts.up if opts.model in ("yaw", "yaw-similarity", "planar") else None,
        pairing_rule=data["rule"],
        survey=survey,
        helmert_convention=opts.helmert_convention,
        verification=verification,
    )


def _align_images(source: str, target: str, opts: AlignOptions, started: float) -> AlignResult:
    """Two grey images: phase correlation of the pixels themselves; no points, so no residuals."""
    from .phase_image import register_images

    if opts.pairing not in ("auto", "phase"):
        raise InputError(f"two images are registered by phase correlation: --pairing phase, not {opts.pairing}")
    if opts.model != "rigid":
        raise InputError(f"two images are registered by a rotation and a translation: --model rigid, not {opts.model}")
    a, b = read_image(source), read_image(target)
    read_done = time.perf_counter()
    with threadpool_limits(limits=1, user_api="blas"):
        transform, detail = register_images(a, b)
    estimated = time.perf_counter()
    empty = np.zeros(0)
    timing = {"read": read_done - started, "estimate": estimated - read_done, "total": time.perf_counter() - started}
    return AlignResult(
        transform=transform,
        model=opts.model,
        method="phase",
        pairing="phase",
        residuals=empty,
        inlier_mask=np.zeros(0, dtype=bool),
        stats=residual_stats(empty),
        inlier_threshold=None,
        conditioning=image_conditioning(a.pixels, b.pixels),
        inputs=(a.info, b.info),
        timing=timing,
        pairing_detail=detail,
    )


def _with_viewpoints(options: AlignOptions, inputs: tuple[InputInfo, ...]) -> AlignOptions:
    """The scanners' positions for the verification: the options', else the files' (PCD VIEWPOINT)."""
    from dataclasses import replace

    from ..io.viewpoints import pcd_viewpoint

    source = options.source_viewpoint or pcd_viewpoint(inputs[0].path)
    target = options.target_viewpoint or pcd_viewpoint(inputs[1].path)
    return replace(options, source_viewpoint=source, target_viewpoint=target)


def _index_pairing_warning(rmse: float | None, target: np.ndarray) -> tuple[str, ...]:
    """``--pairing index`` was asked for and stays allowed; when the fit says the rows do not match, say so."""
    ratio = index_misfit(rmse, target)
    if ratio is not None:
        return (
            f"rows were paired by index (--pairing index) and the rmse is {ratio:.0%} of the target's spread: "
            "if the rows do not correspond, use --pairing features or an id column",
        )
    return ()


_REGISTRATIONS = ("features", "nearest", "phase")  # pairings of two clouds without correspondences


def _uses_percent(options: AlignOptions) -> bool:
    distances = (
        options.threshold,
        options.max_rmse,
        options.max_p95,
        options.voxel,
        options.icp_max_distance,
        options.max_translation_error,
        options.phase_cell,
    )
    return any(d is not None and d.percent for d in distances)


def _coerce(kwargs: dict[str, Any]) -> dict[str, Any]:
    """Accept plain values for the distance options in the library API (``threshold="1%"``)."""
    out = dict(kwargs)
    for key in ("threshold", "max_rmse", "max_p95", "voxel", "icp_max_distance", "max_translation_error", "phase_cell"):
        if out.get(key) is not None:
            out[key] = Distance.parse(out[key], key)
    if isinstance(out.get("columns"), str):
        out["columns"] = tuple(c for c in out["columns"].split(",") if c)
    elif isinstance(out.get("columns"), Sequence):
        out["columns"] = tuple(out["columns"])
    if "threshold" in out and "ransac" not in out and out.get("pairing") not in _REGISTRATIONS:
        out["ransac"] = True
    return out
