"""The trajectory use case: read an estimate and its ground truth, associate, align, measure (evo's APE, RPE), gate.

Direction as everywhere in pointalign: the estimate is the source, mapped onto the ground truth (the target);
evo's ``evo_ape GROUNDTRUTH ESTIMATE -a`` aligns the estimate the same way.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from ...core.estimators.closed_form import estimate
from ...core.estimators.conditioning import measure
from ...core.geometry.moments import weighted_moments
from ...core.geometry.sampling import bounding_diagonal
from ...core.geometry.transform import Transform
from ...core.statistics.metrics import residual_stats
from ...core.trajectories.association import POLICIES, Association, associate_by_index, associate_by_time
from ...core.trajectories.trajectory_metrics import (
    APE_PARTS,
    RPE_UNITS,
    UNITS,
    ErrorStats,
    ape_errors,
    error_stats,
    rpe_pairs,
    rpe_part_errors,
)
from ...errors import DegenerateError, InputError
from ...io.trajectories.formats import (
    FORMATS,
    Trajectory,
    columns_apply,
    quaternion_multiply,
    read_trajectory,
    rotation_quaternion,
    sniff_trajectory,
)
from ...io.transforms import read_transform
from ..gates import Gate, GateLimits, evaluate_gates
from ..options import Distance
from ..result import AlignResult

TRAJECTORY_MODELS = ("rigid", "similarity", "translation", "yaw", "yaw-similarity", "planar", "none")
_MIN_POSES = {
    "rigid": 3,
    "similarity": 3,
    "translation": 1,
    "yaw": 2,
    "yaw-similarity": 2,
    "planar": 2,
    "none": 1,
    "origin": 1,
}


@dataclass(frozen=True)
class TrajectoryOptions:
    """What a user can ask of a trajectory alignment (``align ESTIMATE GROUNDTRUTH``)."""

    format: str | None = None  # tum | kitti | euroc; None: sniffed from each file
    columns: tuple[str, ...] | None = None  # header names or 1-based numbers, in the layout's order
    nan: str = "error"
    model: str = "rigid"
    up: str = "z"  # the vertical axis of yaw, yaw-similarity, planar (VIO: gravity is observable)
    t_max_diff: float = 0.01  # seconds, evo's default
    t_offset: float = 0.0  # seconds added to the estimate's stamps
    association: str = "evo"  # evo: a pose two stamps match is paired twice, as evo pairs it; or one-to-one
    align_first: int | None = None  # fit on the first N matched poses (evo's --n_to_align)
    align_origin: bool = False  # first poses made equal, no fit (evo's --align_origin)
    ape_part: str = "translation"
    rpe_delta: float = 1.0
    rpe_unit: str = "frames"
    max_rmse: Distance | None = None
    max_p95: Distance | None = None
    max_rpe: Distance | None = None  # on the RPE translation rmse
    expect: str | None = None
    max_rotation_error: float | None = None
    max_translation_error: Distance | None = None

    def __post_init__(self) -> None:
        if self.format is not None and self.format not in FORMATS:
            raise InputError(f"--format must be one of {', '.join(FORMATS)}, got {self.format!r}")
        if self.model not in TRAJECTORY_MODELS:
            raise InputError(
                f"--model {self.model} does not apply to trajectories: use one of {', '.join(TRAJECTORY_MODELS)}"
            )
        if self.up not in ("x", "y", "z"):
            raise InputError(f"--up must be x, y or z, got {self.up!r}")
        if not (self.t_max_diff >= 0 and np.isfinite(self.t_max_diff)):
            raise InputError(f"--t-max-diff must be a number >= 0 (seconds), got {self.t_max_diff}")
        if self.association not in POLICIES:
            raise InputError(f"--association must be one of {', '.join(POLICIES)}, got {self.association!r}")
        if not np.isfinite(self.t_offset):
            raise InputError(f"--t-offset must be a finite number of seconds, got {self.t_offset}")
        if self.align_first is not None and self.align_first < 1:
            raise InputError(f"--align-first must be at least 1, got {self.align_first}")
        if self.align_origin and self.model not in ("rigid", "none"):
            raise InputError(f"--align-origin makes the first poses equal (no fit): it excludes --model {self.model}")
        if self.model == "none" and self.align_first is not None and not self.align_origin:
            raise InputError("--align-first N chooses the poses a model is fitted on: --model none fits nothing")
        if self.align_origin and self.align_first is not None:
            raise InputError("--align-origin uses the first pose only: it excludes --align-first")
        if self.ape_part not in APE_PARTS:
            raise InputError(f"--ape-part must be one of {', '.join(APE_PARTS)}, got {self.ape_part!r}")
        if self.rpe_unit not in RPE_UNITS:
            raise InputError(f"--rpe-unit must be frames or m, got {self.rpe_unit!r}")
        if not (self.rpe_delta > 0 and np.isfinite(self.rpe_delta)):
            raise InputError(f"--rpe-delta must be a positive number, got {self.rpe_delta}")
        if self.rpe_unit == "frames" and not float(self.rpe_delta).is_integer():
            raise InputError(f"--rpe-delta must be a whole number of frames, got {self.rpe_delta}")
        if self.ape_part != "translation":
            for name, value in (("--max-rmse", self.max_rmse), ("--max-p95", self.max_p95)):
                if value is not None and value.percent:
                    raise InputError(f"{name} {value}: a percentage is of a length; --ape-part {self.ape_part} is not")
        if (self.max_rotation_error is not None or self.max_translation_error is not None) and self.expect is None:
            raise InputError("--max-rotation-error and --max-translation-error compare with --expect TRANSFORM: add it")
        if self.expect is not None and self.max_rotation_error is None and self.max_translation_error is None:
            raise InputError("--expect needs --max-rotation-error DEG and/or --max-translation-error D")

    @property
    def fitted_model(self) -> str:
        return "origin" if self.align_origin else self.model


@dataclass(frozen=True)
class TrajectoryResult:
    """A trajectory alignment: the common result (transform, APE translation as residuals, gates) and its parts."""

    base: AlignResult
    estimate: Trajectory
    groundtruth: Trajectory
    association: Association
    options: TrajectoryOptions
    poses_used: int
    ape: np.ndarray  # per matched pose, of options.ape_part
    ape_stats: ErrorStats
    ape_rotation_deg: np.ndarray  # per matched pose (for --residuals-out)
    rpe_pairs: np.ndarray
    rpe_translation: ErrorStats
    rpe_rotation: ErrorStats
    aligned_positions: np.ndarray  # the whole estimate, moved
    aligned_rotations: np.ndarray
    aligned_quaternions: np.ndarray | None
    gates: tuple[Gate, ...] = ()
    warnings: tuple[str, ...] = field(default_factory=tuple)

    @property
    def status(self) -> str:
        return "ok" if all(g.passed for g in self.gates) else "gate_failed"

    @property
    def transform(self) -> Transform:
        return self.base.transform

    def trajectory_block(self) -> dict[str, Any]:
        a, o = self.association, self.options
        timed = self.estimate.timestamps is not None
        block: dict[str, Any] = {
            "formats": {"estimate": self.estimate.format, "groundtruth": self.groundtruth.format},
            "association": {
                "method": "timestamp" if timed else "index",
                "policy": o.association if timed else None,
                "t_max_diff": o.t_max_diff if timed else None,
                "t_offset": o.t_offset if timed else None,
                "estimate_poses": self.estimate.count,
                "groundtruth_poses": self.groundtruth.count,
                "matched": a.count,
                # poses in no pair (a pose paired twice is one pose used)
                "dropped_estimate": self.estimate.count - int(np.unique(a.second).size),
                "dropped_groundtruth": self.groundtruth.count - int(np.unique(a.first).size),
                "duplicates": a.duplicates,
                "max_time_difference": self._max_time_difference(),
            },
            "alignment": {
                "model": o.fitted_model,
                "poses_used": self.poses_used,
                "align_first": o.align_first,
                "align_origin": o.align_origin,
            },
            "ape": {"part": o.ape_part, "unit": UNITS[o.ape_part], **self.ape_stats.to_dict()},
            "rpe": {
                "delta": o.rpe_delta if o.rpe_unit == "m" else int(o.rpe_delta),
                "unit": o.rpe_unit,
                "pairs": int(self.rpe_pairs.shape[0]),
                "translation": {"unit": "m", **self.rpe_translation.to_dict()},
                "rotation": {"unit": "deg", **self.rpe_rotation.to_dict()},
            },
        }
        return block

    def _max_time_difference(self) -> float | None:
        e, g = self.estimate.timestamps, self.groundtruth.timestamps
        if e is None or g is None or self.association.count == 0:
            return None
        shifted = e[self.association.second] + self.options.t_offset
        return float(np.max(np.abs(shifted - g[self.association.first])))

    def to_dict(self) -> dict[str, Any]:
        document = self.base.to_dict()
        document["status"] = self.status
        document["gates"] = [g.to_dict() for g in self.gates]
        if self.warnings:
            document["warnings"] = list(self.warnings)
        document["trajectory"] = self.trajectory_block()
        return document


def _read_one(path: str, opts: TrajectoryOptions, other: str | None) -> Trajectory:
    """--columns applies to each file whose header has those columns; the other file (a ground truth in
    its usual layout, say) is read as its own format. The estimate always takes them (and says what is missing)."""
    if opts.columns and other is not None and not columns_apply(path, opts.columns):
        return read_trajectory(path, sniff_trajectory(path) or opts.format, None, opts.nan)
    return read_trajectory(path, opts.format, opts.columns, opts.nan)


def _read_pair(estimate_path: str, groundtruth_path: str, opts: TrajectoryOptions) -> tuple[Trajectory, Trajectory]:
    est, ref = _read_one(estimate_path, opts, None), _read_one(groundtruth_path, opts, estimate_path)
    if (est.timestamps is None) != (ref.timestamps is None):
        kitti, other = (est, ref) if est.timestamps is None else (ref, est)
        raise InputError(
            f"{kitti.path} is a KITTI file (no timestamps) and {other.path} is {other.format.upper()} (timestamps): "
            "poses cannot be matched; give both in one kind"
        )
    return est, ref


def _associate(est: Trajectory, ref: Trajectory, opts: TrajectoryOptions) -> Association:
    if est.timestamps is None or ref.timestamps is None:
        if est.count != ref.count:
            raise InputError(
                f"KITTI files are matched by line and {est.path} has {est.count} poses, {ref.path} {ref.count}"
            )
        return associate_by_index(est.count, ref.count)
    # evo: associate_trajectories(traj_ref, traj_est, max_diff, offset_2=t_offset)
    association = associate_by_time(ref.timestamps, est.timestamps, opts.t_max_diff, opts.t_offset, opts.association)
    if association.count == 0:
        raise DegenerateError(
            f"no poses matched: no estimate stamp (+ --t-offset {opts.t_offset:g} s) is within --t-max-diff "
            f"{opts.t_max_diff:g} s of a ground-truth stamp (estimate {est.timestamps.min():.6f}–"
            f"{est.timestamps.max():.6f} s, ground truth {ref.timestamps.min():.6f}–{ref.timestamps.max():.6f} s)"
        )
    return association


# A ground truth (motion capture, a survey-grade INS) is sampled faster than the estimate it checks: an estimate
# this many times denser than its "ground truth" was most likely given second.
SWAPPED_DENSITY = 2.0


def _rate(trajectory: Trajectory) -> float | None:
    stamps = trajectory.timestamps
    if stamps is None or stamps.shape[0] < 2:
        return None
    span = float(np.max(stamps) - np.min(stamps))
    return (stamps.shape[0] - 1) / span if span > 0 else None


def _swapped_hint(est: Trajectory, ref: Trajectory, estimate_path: str, groundtruth_path: str) -> list[str]:
    """A hint when the estimate is the denser file: align takes ESTIMATE GROUNDTRUTH, as evo_ape takes the
    ground truth first (the usual slip between the two)."""
    est_rate, ref_rate = _rate(est), _rate(ref)
    if est_rate is None or ref_rate is None or est_rate < SWAPPED_DENSITY * ref_rate:
        return []
    return [
        f"the estimate {estimate_path} ({est_rate:.3g} Hz) is denser than the ground truth {groundtruth_path} "
        f"({ref_rate:.3g} Hz): align takes ESTIMATE GROUNDTRUTH (evo_ape takes the ground truth first); swapped?"
    ]


def _duplicate_warning(duplicates: int, policy: str) -> list[str]:
    """Poses paired twice (repeated stamps, or one trajectory locally denser): say what was done and the other way."""
    if not duplicates:
        return []
    if policy == "one-to-one":
        return [
            f"{duplicates} poses matched a pose that a nearer stamp had already taken; --association one-to-one "
            "leaves them out (evo, and the default --association evo, pair them twice)"
        ]
    return [
        f"{duplicates} poses share their matched pose with another (repeated or close stamps): paired twice, as "
        "evo pairs them; --association one-to-one keeps only the nearer"
    ]


def _fit(
    x: np.ndarray,
    y: np.ndarray,
    est: Trajectory,
    ref: Trajectory,
    first: np.ndarray,
    second: np.ndarray,
    opts: TrajectoryOptions,
) -> tuple[Transform, Any, int]:
    """(transform, conditioning, poses used) mapping the estimate onto the ground truth."""
    model = opts.fitted_model
    used = x.shape[0] if opts.align_first is None else min(opts.align_first, x.shape[0])
    if opts.align_origin:
        used = 1
    if used < _MIN_POSES[model]:
        raise DegenerateError(f"--model {model} needs at least {_MIN_POSES[model]} matched poses, got {used}")
    conditioning = measure(weighted_moments(x[:used], y[:used], None))
    if model == "none":
        return Transform.identity(3), conditioning, 0
    if model == "origin":
        # evo's align_origin: T = Q_0 P_0⁻¹, so that the first estimated pose becomes the first reference pose
        r_p, r_q = est.rotations[second[0]], ref.rotations[first[0]]
        rotation = r_q @ r_p.T
        return Transform(rotation, y[0] - rotation @ x[0], 1.0), conditioning, 1
    fitted = estimate(x[:used], y[:used], model=model, up=opts.up)
    return fitted.transform, fitted.conditioning, used


def _gate(name: str, limit: Distance | None, value: float | None, diagonal: float) -> Gate | None:
    if limit is None:
        return None
    resolved = limit.resolve(diagonal)
    if value is None:
        return Gate(name, resolved, None, False, "the statistic is over no poses")  # type: ignore[arg-type]
    return Gate(name, resolved, value, value <= resolved)


def align_trajectories(
    estimate_path: str, groundtruth_path: str, options: TrajectoryOptions | None = None, **kwargs: Any
) -> TrajectoryResult:
    """Align the estimated trajectory onto its ground truth and measure it as evo does (APE, RPE)."""
    opts = options if options is not None else TrajectoryOptions(**kwargs)
    started = time.perf_counter()
    expected = read_transform(opts.expect) if opts.expect else None
    with threadpool_limits(limits=1, user_api="blas"):
        est, ref = _read_pair(estimate_path, groundtruth_path, opts)
        read_done = time.perf_counter()
        association = _associate(est, ref, opts)
        first, second = association.first, association.second
        x, y = est.positions[second], ref.positions[first]
        transform, conditioning, used = _fit(x, y, est, ref, first, second, opts)
        rotation, scale, translation = transform.rotation, transform.scale, transform.translation
        moved_all = scale * est.positions @ rotation.T + translation
        rotated_all = rotation @ est.rotations  # R·R_i for every pose
        quaternions = None
        if est.quaternions is not None:
            q_align = rotation_quaternion(rotation)
            unit = est.quaternions / np.linalg.norm(est.quaternions, axis=1, keepdims=True)
            quaternions = quaternion_multiply(q_align[None, :], unit)
        p, r = moved_all[second], rotated_all[second]
        q_pos, q_rot = y, ref.rotations[first]
        distances = ape_errors(q_rot, q_pos, r, p, "translation")
        ape = distances if opts.ape_part == "translation" else ape_errors(q_rot, q_pos, r, p, opts.ape_part)
        ape_rotation = ape if opts.ape_part == "rotation" else ape_errors(q_rot, q_pos, r, p, "rotation")
        pairs = rpe_pairs(p, opts.rpe_delta, opts.rpe_unit)
        rpe = rpe_part_errors(q_rot, q_pos, r, p, pairs)
        rpe_t, rpe_r = error_stats(rpe["translation"]), error_stats(rpe["rotation"])
        ape_stats = error_stats(ape)
    estimated = time.perf_counter()
    diagonal = bounding_diagonal(y)
    gates = [
        _gate("max_rmse", opts.max_rmse, ape_stats.rmse, diagonal),
        _gate("max_p95", opts.max_p95, ape_stats.p95, diagonal),
        _gate("max_rpe", opts.max_rpe, rpe_t.rmse, diagonal),
    ]
    limits = GateLimits(None, None, None, expected, opts.max_rotation_error, opts.max_translation_error)
    stats = residual_stats(distances)
    expect_gates = evaluate_gates(limits, stats, np.ones(distances.shape[0], bool), diagonal, transform)
    all_gates = tuple(g for g in gates if g is not None) + expect_gates
    warnings: list[str] = []
    warnings.extend(_duplicate_warning(association.duplicates, opts.association))
    warnings.extend(_swapped_hint(est, ref, estimate_path, groundtruth_path))
    if pairs.shape[0] == 0:
        warnings.append(f"--rpe-delta {opts.rpe_delta:g} {opts.rpe_unit} gives no pose pairs: RPE is over nothing")
    timing = {"read": read_done - started, "estimate": estimated - read_done, "total": time.perf_counter() - started}
    base = AlignResult(
        transform=transform,
        model=opts.fitted_model,
        method="svd",
        pairing="timestamp" if est.timestamps is not None else "index",
        residuals=distances,
        inlier_mask=np.ones(distances.shape[0], dtype=bool),
        stats=stats,
        inlier_threshold=None,
        conditioning=conditioning,
        inputs=(est.info, ref.info),
        timing=timing,
        gates=all_gates,
        dropped_rows=est.dropped + ref.dropped,
        source_points=x,
        target_points=y,
    )
    return TrajectoryResult(
        base=base,
        estimate=est,
        groundtruth=ref,
        association=association,
        options=opts,
        poses_used=used,
        ape=ape,
        ape_stats=ape_stats,
        ape_rotation_deg=ape_rotation,
        rpe_pairs=pairs,
        rpe_translation=rpe_t,
        rpe_rotation=rpe_r,
        aligned_positions=moved_all,
        aligned_rotations=rotated_all,
        aligned_quaternions=quaternions,
        gates=all_gates,
        warnings=tuple(warnings),
    )


def residuals_csv(result: TrajectoryResult) -> bytes:
    """Per matched pose: index, timestamps (as written), APE translation (m) and rotation (deg), and the
    selected part when it is another."""
    a = result.association
    est, ref = result.estimate, result.groundtruth
    part = result.options.ape_part
    header = ["index", "estimate_line", "groundtruth_line"]
    if est.stamp_text is not None:
        header += ["timestamp", "groundtruth_timestamp"]
    header += ["ape_translation", "ape_rotation_deg"]
    extra = part not in ("translation", "rotation")
    if extra:
        header.append(f"ape_{part.replace('-', '_')}")
    lines = [",".join(header)]
    translation = result.base.residuals.tolist()
    rotation = result.ape_rotation_deg.tolist()
    selected = result.ape.tolist()
    est_lines, ref_lines = est.lines[a.second].tolist(), ref.lines[a.first].tolist()
    for k in range(a.count):
        cells = [str(k), str(est_lines[k]), str(ref_lines[k])]
        if est.stamp_text is not None and ref.stamp_text is not None:
            cells += [est.stamp_text[int(a.second[k])], ref.stamp_text[int(a.first[k])]]
        cells += [repr(translation[k]), repr(rotation[k])]
        if extra:
            cells.append(repr(selected[k]))
        lines.append(",".join(cells))
    return ("\n".join(lines) + "\n").encode()


def aligned_estimate_bytes(result: TrajectoryResult) -> bytes:
    """The whole estimate (matched or not) moved onto the ground truth, in its own format."""
    from ...io.trajectories.formats import write_trajectory_bytes

    t = result.transform
    return write_trajectory_bytes(
        result.estimate,
        result.aligned_positions,
        result.aligned_rotations,
        result.aligned_quaternions,
        velocity_map=t.scale * t.rotation,
    )
