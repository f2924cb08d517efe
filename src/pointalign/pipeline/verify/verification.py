"""Is a registered pose supported by the data? Independent signals on the final pose, each held to a
threshold, and a verdict: ``confident``, ``ambiguous`` (the data admit other poses) or ``unsupported``.

Every threshold is a unitless ratio (of point counts, or of distances to the inlier distance, which
is itself a multiple of the point spacing), so the same rule holds for a 15 cm bunny and a 70 m
street; docs/verification.md says how each was set.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...core.geometry.transform import Transform
from ...core.registration.features import estimate_normals
from ...core.registration.shared_side import side_agreement
from ...core.registration.verification_signals import (
    CORE_RESIDUAL,
    basin_curvature,
    beyond_planes,
    core_stability,
    free_space_violations,
    log10_false_alarms,
    normal_agreement,
    normal_offset,
    overlap,
    residual_sharpness,
    residual_spread,
    surface_roughness,
)
from ...core.robust.ransac import chance_inlier_probability

CONFIDENT, AMBIGUOUS, UNSUPPORTED = "confident", "ambiguous", "unsupported"
# The signals that say the shape does not fix the pose. Core stability alone is "unsupported" (surfaces that
# cross), unless a half-turned rival ties (a corridor at half overlap: its slide): then "ambiguous".
NOT_FIXED = frozenset({"unique_optimum", "basin_curvature", "core_stability"})


def pose_not_fixed(checked: Verification) -> bool:
    """Whether every signal ``checked`` fails says only that the shape may not fix the pose."""
    failed = {name for name, s in checked.signals.items() if s.passed is False}
    return bool(failed) and failed <= NOT_FIXED

# The thresholds (docs/verification.md: why these values).
MIN_OVERLAP = 0.10  # each cloud: share of its points within the inlier distance of the other
MAX_SHARPNESS = 0.38  # median inlier residual / inlier distance (0.5 for residuals spread evenly)
MAX_SPREAD = 0.52  # upper quartile of the inlier residuals / inlier distance (right at worst 0.475, uniform 0.75)
# median offset of the pairs along the target's normal / inlier distance: right poses 0.036-0.107 (PCL's sparse
# office keypoints the highest), wrong low-overlap poses that pass the rest 0.147 up; spread evenly 0.5
MAX_NORMAL_OFFSET = 0.125
# ... or this many times the target's own roughness across its surface (its points' nearest neighbours' median
# offset along the normal, same unit), whichever is larger: a noisy scanner's right pose stands off by its noise
ROUGHNESS_FACTOR = 1.5
MIN_NORMAL_AGREEMENT = 0.30  # share of pairs with normals within 30 degrees; chance (unrelated) gives 0.134
MIN_BASIN_CURVATURE = 2e-3  # flattest / steepest curvature of the point-to-plane cost
MIN_CORE_STABILITY = 0.72  # close pairs with agreeing normals: their basin curvature over every close pair's
MIN_SHARED_SIDE = 0.5  # 1 - |difference of the shares above the shared ground|: one scene 1, a mirror in height 0
MIN_BEYOND_PLANES = 0.125  # close pairs off the overlap's 3 dominant planes, over each cloud's share off them
MAX_RIVAL = 0.95  # fitness of the best distinct rival pose over the best pose's
MAX_FREE_SPACE = 0.10  # share of moved points in space the other scanner saw through
MAX_LOG10_FALSE_ALARMS = 0.0  # the consensus beats what chance gives (a-contrario, log10 NFA < 0)

_SAMPLE = 6000  # points of each cloud the signals are measured on (strided: deterministic)


@dataclass(frozen=True)
class Signal:
    value: float | None  # None: not measured (no viewpoint, no consensus step)
    threshold: float
    passed: bool | None
    reason: str = ""  # in words, when it failed

    def to_dict(self) -> dict[str, Any]:
        return {"value": self.value, "threshold": self.threshold, "passed": self.passed}


@dataclass(frozen=True)
class Verification:
    verdict: str
    signals: dict[str, Signal]
    reasons: tuple[str, ...]
    seconds: float = 0.0
    detail: dict[str, Any] = field(default_factory=dict)

    @property
    def confident(self) -> bool:
        return self.verdict == CONFIDENT

    def summary(self) -> str:
        return "; ".join(self.reasons) if self.reasons else "every signal passed"

    def to_dict(self) -> dict[str, Any]:
        block = {
            "verdict": self.verdict,
            "signals": {name: s.to_dict() for name, s in self.signals.items()},
            "reasons": list(self.reasons),
        }
        if "symmetric_rival" in self.detail:  # the closest half-turned rival: which axis, how far, how close
            block["symmetric_rival"] = self.detail["symmetric_rival"]
        return block


@dataclass(frozen=True)
class Evidence:
    """What the registration knows beyond the two clouds and the pose (all optional)."""

    rival_ratio: float | None = None  # best distinct rival's fitness / best fitness
    rival_degrees: float | None = None
    consensus: tuple[int, int, int, int, float] | None = None  # (inliers, pairs, sample size, hypotheses, p_chance)
    source_viewpoint: np.ndarray | None = None  # in the source's (local) frame
    target_viewpoint: np.ndarray | None = None  # in the target's (local) frame


def _strided(points: np.ndarray, count: int = _SAMPLE) -> np.ndarray:
    return points[:: max(1, -(-points.shape[0] // count))]


def _strided_index(n: int, count: int = _SAMPLE) -> np.ndarray:
    """The rows ``_strided`` takes of ``n``."""
    return np.arange(0, n, max(1, -(-n // count)))


def _backward_distances(
    moved_all: np.ndarray | None, moving: Any, transform: Transform, queries: np.ndarray, distance: float
) -> np.ndarray:
    """For the overlap of the target: 0 for each query with a moved source point within ``distance``, inf for
    the others, as a k-d tree of the moved source answers it (pipeline/verify/backward_overlap.py: without building
    one for a big source; its points are in Z-order there)."""
    from .backward_overlap import within

    if moved_all is not None:
        found = within(moved_all, queries, distance)
    else:
        found = within(moving.moved(transform), queries, distance, coherent=True)
    return np.where(found, 0.0, np.inf)


def _threshold_signal(value: float | None, threshold: float, larger_is_better: bool, reason: str) -> Signal:
    if value is None:  # nothing to measure it on: no overlap, which the overlap signals already report
        return Signal(None, threshold, None)
    passed = value >= threshold if larger_is_better else value <= threshold
    return Signal(value, threshold, bool(passed), "" if passed else reason)


def verify(
    source: np.ndarray,
    target: np.ndarray,
    transform: Transform,
    target_tree: Any,
    distance: float,
    voxel: float,
    evidence: Evidence | None = None,
    source_distances: np.ndarray | None = None,
    moving: Any = None,
    record_raw: bool = False,
    spacing: float | None = None,
    at_optimum: bool = True,
) -> Verification:
    """Signals on ``transform`` (source into target frame) between ``source`` and ``target``.

    ``target_tree`` is the core.registration.nearest.NearestTree of ``target``; ``distance``
    the inlier distance; ``voxel`` the registration's voxel (the normals' scale); ``source_distances``
    each source point's nearest-target distance when the caller has them; ``moving`` the source's
    ``residual_pass.MovedSource`` when the caller has one (its moved points, made once, are released here
    once the signals have the rows they need); ``record_raw``: keep the overlap's residuals and normal cosines
    in ``detail["raw"]`` (calibration: pipeline/verify/recording.py); ``spacing`` the spacing a right pose's
    residuals see on the target (core.geometry.spacing.residual_spacing) when the caller has it (else measured here,
    for every pose verified); ``at_optimum``: the pose is where the registration's ICP converged (``check``'s given
    pose is not: its ``normal_offset`` is measured, not judged).
    """
    import time

    started = time.perf_counter()
    evidence = evidence or Evidence()
    signals: dict[str, Signal] = {}
    moved_all = transform.apply(source) if moving is None else None

    def moved_rows(index: np.ndarray) -> np.ndarray:
        return moved_all[index] if moved_all is not None else moving.rows(transform, index)

    # 1. Overlap both ways.
    if source_distances is None:
        sample = moved_rows(_strided_index(source.shape[0]))
        source_distances = target_tree.nearest(sample, distance)[0]
    forward = overlap(source_distances, distance) or 0.0  # no points measured: no overlap shown
    target_sample = _strided(target)
    backward_distances = _backward_distances(moved_all, moving, transform, target_sample, distance)
    backward = overlap(backward_distances, distance) or 0.0
    signals["overlap_source"] = _threshold_signal(
        forward,
        MIN_OVERLAP,
        True,
        f"overlap: only {_percent(forward)} of the source lies within {distance:.3g} of the target "
        f"(needs {MIN_OVERLAP:.0%})",
    )
    signals["overlap_target"] = _threshold_signal(
        backward,
        MIN_OVERLAP,
        True,
        f"overlap: only {_percent(backward)} of the target lies within {distance:.3g} of the moved source "
        f"(needs {MIN_OVERLAP:.0%})",
    )
    # The rows of the moved source the rest measures, taken now: then the moved points can go (10M: 229 MB,
    # before the residual sharpness's copy of the residuals).
    probe_index = _strided_index(source.shape[0])
    probe = moved_rows(probe_index)
    n = source.shape[0]  # the free-space signal's samples of the moved source (a scanner's position known)
    seen_from_target = moved_rows(_strided_index(n)) if evidence.target_viewpoint is not None else None
    seen_as_scan = moved_rows(_strided_index(n, 4 * _SAMPLE)) if evidence.source_viewpoint is not None else None
    if moving is not None:
        moving.release()  # the caller's next pose moves the source again
    # 2. Residual sharpness, on the overlap.
    sharp = residual_sharpness(source_distances, distance)
    signals["residual_sharpness"] = _threshold_signal(
        sharp,
        MAX_SHARPNESS,
        False,
        "residual sharpness: the median residual in the overlap is "
        + (f"{sharp:.2f}" if sharp is not None else "undefined (no overlap)")
        + f" of the inlier distance (at most {MAX_SHARPNESS}): the surfaces cross rather than coincide",
    )
    # 3. Normals of the overlapping pairs, and 4. the basin's curvature along its flattest direction.
    found, index = target_tree.nearest(probe, distance)
    pair = np.isfinite(found)
    # 2b. The residuals' upper quartile, on the same probes (docs/verification.md: the calibration).
    spread = residual_spread(found[pair], distance) if pair.any() else None
    spread_bound = _spread_bound(target, target_tree, distance, spacing) if spread is not None else MAX_SPREAD
    signals["residual_spread"] = _threshold_signal(
        spread,
        spread_bound,
        False,
        "residual spread: a quarter of the overlap's residuals exceed "
        + (f"{spread:.2f}" if spread is not None else "undefined (no overlap)")
        + f" of the inlier distance (at most {spread_bound:.2f}): part of the surfaces crosses rather than coincides",
    )
    agreement = curvature = stability = side = beyond = offset = None
    offset_bound = MAX_NORMAL_OFFSET
    cosines = np.zeros(0)
    raw: dict[str, Any] = {}
    planar = source.shape[1] != 3  # normals and the point-to-plane basin are 3-D measurements
    if pair.sum() >= 6 and not planar:
        radius = 2.0 * voxel
        source_normals = estimate_normals(source[probe_index[pair]], radius, 30) @ transform.rotation.T
        target_points = target[index[pair]]
        target_normals = estimate_normals(target_points, radius, 30)
        agreement = normal_agreement(source_normals, target_normals)
        offset = normal_offset(probe[pair], target_points, target_normals, distance)
        neighbours = target[target_tree.neighbourhoods(target_points, 2, None)[1][:, -1]]  # [:, 0]: itself
        roughness = surface_roughness(target_points, neighbours, target_normals, distance)
        offset_bound = max(MAX_NORMAL_OFFSET, ROUGHNESS_FACTOR * (roughness or 0.0))
        cosines = np.abs(np.einsum("ij,ij->i", source_normals, target_normals))
        pair_residuals = found[pair] / distance
        if record_raw:  # the coinciding part's stability at other cuts
            agree = cosines >= np.cos(np.radians(30.0))
            for cut in (0.25, 0.5):
                core = agree & (pair_residuals <= cut)
                raw[f"core_curvature_{cut}"] = basin_curvature(target_points[core], target_normals[core])[0]
                raw[f"core_share_{cut}"] = float(core.mean())
            raw["pair_residuals"] = pair_residuals
            raw["pair_points"], raw["pair_normals"] = target_points, target_normals
        curvature, _ = basin_curvature(target_points, target_normals)
        stability = core_stability(target_points, target_normals, pair_residuals, cosines)
        source_up = transform.rotation[:, -1]  # the source's z axis in the target's frame
        side = side_agreement(target_points, target_normals, distance, probe, target_sample, source_up)[0]
        close = pair_residuals <= CORE_RESIDUAL  # a corner's planes explain the coincidence alone?
        beyond = beyond_planes(target_points[close], target_normals[close], (probe, target_sample), distance)
    if planar:
        signals["normal_agreement"] = Signal(None, MIN_NORMAL_AGREEMENT, None)
        signals["normal_offset"] = Signal(None, MAX_NORMAL_OFFSET, None)
        signals["basin_curvature"] = Signal(None, MIN_BASIN_CURVATURE, None)
        signals["core_stability"] = Signal(None, MIN_CORE_STABILITY, None)
        signals["shared_side"] = Signal(None, MIN_SHARED_SIDE, None)
        signals["beyond_planes"] = Signal(None, MIN_BEYOND_PLANES, None)
    else:
        signals["normal_agreement"] = _threshold_signal(
            agreement,
            MIN_NORMAL_AGREEMENT,
            True,
            "normal agreement: "
            + (f"only {_percent(agreement)}" if agreement is not None else "none (no overlap)")
            + f" of the overlapping pairs have normals within 30 degrees (needs {MIN_NORMAL_AGREEMENT:.0%})",
        )
        # Judged at an optimum of the fit only: there a right pose's offsets are the noise, while a pose given from
        # outside carries its own error across the surface (the dragon 72 -> 0 pair's published pose, 0.5 degrees
        # from the optimum: 0.165); docs/verification.md, "Normal offset".
        signals["normal_offset"] = (
            _threshold_signal(
                offset,
                offset_bound,
                False,
                "normal offset: the overlapping pairs stand off each other's surface by a median "
                + (f"{offset:.3f}" if offset is not None else "undefined")
                + f" of the inlier distance (at most {offset_bound:.3g}): the surfaces touch rather than coincide",
            )
            if at_optimum
            else Signal(offset, offset_bound, None)
        )
        signals["basin_curvature"] = _threshold_signal(
            curvature,
            MIN_BASIN_CURVATURE,
            True,
            "flat basin: the fit barely changes when the pose slides along its flattest direction (curvature "
            + (f"{curvature:.2g}" if curvature is not None else "undefined")
            + f", needs {MIN_BASIN_CURVATURE:g}): the shape in the overlap (a plane, a corridor) does not fix "
            "the pose",
        )
        signals["core_stability"] = _threshold_signal(
            stability,
            MIN_CORE_STABILITY,
            True,
            "core stability: of the pairs that lie on each other (within half the inlier distance), those whose "
            "normals agree fix the pose "
            + (f"{stability:.2f}" if stability is not None else "undefined")
            + f" as well as all of them (needs {MIN_CORE_STABILITY:g}): the surfaces cross or slide where the rest "
            "coincides",
        )
        signals["shared_side"] = _threshold_signal(
            side,
            MIN_SHARED_SIDE,
            True,
            "shared side: the two scans stand on opposite sides of the ground they share (agreement "
            + (f"{side:.2f}" if side is not None else "undefined")
            + f", needs {MIN_SHARED_SIDE:g}): one of them lies upside down on it (a mirror image matched upside "
            "down)",
        )
        signals["beyond_planes"] = _threshold_signal(
            beyond,
            MIN_BEYOND_PLANES,
            True,
            "beyond planes: three planes (a floor and two walls, any corner) explain the coincidence; of the pairs "
            "that lie on each other, the share off them is "
            + (f"{beyond:.2f}" if beyond is not None else "undefined")
            + f" of each cloud's share off them (needs {MIN_BEYOND_PLANES:g}): the rest of the scenes does not "
            "coincide",
        )
    # 5. The best pose against its best distinct rival.
    if evidence.rival_ratio is not None:
        apart = f"{evidence.rival_degrees:.0f} degrees apart " if evidence.rival_degrees is not None else ""
        signals["unique_optimum"] = _threshold_signal(
            evidence.rival_ratio,
            MAX_RIVAL,
            False,
            f"ambiguous registration: two poses {apart}fit about equally well (the rival reaches "
            f"{evidence.rival_ratio:.0%} of the best fitness, at most {MAX_RIVAL:.0%}); the clouds' shape does "
            "not fix the pose: give matched points or --pairing nearest --init",
        )
    else:
        signals["unique_optimum"] = Signal(None, MAX_RIVAL, None)
    # 6. Free space, where the scanners' positions are known.
    signals["free_space"] = _free_space(seen_from_target, seen_as_scan, target, transform, evidence, distance)
    # 7. Significance of the feature consensus against chance.
    if evidence.consensus is not None:
        value = log10_false_alarms(*evidence.consensus)
        inliers, pairs = evidence.consensus[0], evidence.consensus[1]
        signals["significance"] = _threshold_signal(
            value,
            MAX_LOG10_FALSE_ALARMS,
            False,
            f"significance: {inliers} of {pairs} feature matches agree, which chance explains "
            f"(log10 of the expected false alarms {value:.1f}, needs below {MAX_LOG10_FALSE_ALARMS:g})",
        )
    else:
        signals["significance"] = Signal(None, MAX_LOG10_FALSE_ALARMS, None)
    failed = [name for name, s in signals.items() if s.passed is False]
    if not failed:
        verdict = CONFIDENT
    elif set(failed) <= NOT_FIXED and set(failed) - {"core_stability"}:
        verdict = AMBIGUOUS  # a shape that does not fix the pose (a plane, a corridor) slides: its core does too
    else:
        verdict = UNSUPPORTED
    reasons = tuple(signals[name].reason for name in failed)
    detail: dict[str, Any] = {}
    if record_raw:  # calibration only (pipeline/verify/recording.py): what a new rule could be computed from
        strided = _strided(source_distances)
        inside = strided[np.isfinite(strided) & (strided <= distance)]
        self_found = target_tree.neighbourhoods(target_sample[:: max(1, target_sample.shape[0] // 2000)], 2, None)[0]
        detail["raw"] = raw | {
            "residuals": inside / distance,
            "cosines": cosines,
            "target_spacing": float(np.median(self_found[:, 1])) / distance if self_found.shape[1] > 1 else None,
        }
    return Verification(verdict, signals, reasons, time.perf_counter() - started, detail)


def _spread_bound(target: np.ndarray, target_tree: Any, distance: float, spacing: float | None) -> float:
    """MAX_SPREAD at an inlier distance of 3 point spacings or more (registration's last ICP distance is at least
    that unless a small --voxel caps it at 2 voxels). The right pose's worst law, the Rayleigh of two Poisson
    samplings, is in spacings: below 3 spacings the bound follows it (x 3 s / d), the uniform law's 0.75 stays
    far above (PCL's office keypoints at --voxel 0.45: d = 2.8 spacings, spread 0.525 at the right pose). The
    spacing is the one a right pose's residuals see (core.geometry.spacing.residual_spacing: across a ring
    LiDAR's rings)."""
    if spacing is None:
        from ...core.geometry.spacing import residual_spacing

        spacing = residual_spacing(target, tree=target_tree)
    return MAX_SPREAD * max(1.0, 3.0 * spacing / distance) if distance > 0 else MAX_SPREAD


def _free_space(
    seen_from_target: np.ndarray | None,
    seen_as_scan: np.ndarray | None,
    target: np.ndarray,
    transform: Transform,
    evidence: Evidence,
    distance: float,
) -> Signal:
    """Each scan, seen from the other's scanner: the share of its points in front of that scanner's surface.
    The moved source's strided samples are needed only when a scanner's position is known:
    ``seen_from_target`` (``_strided``) for the target's scanner, ``seen_as_scan`` (``_strided`` of
    ``4 * _SAMPLE``: the rays) for the source's."""
    shares = []
    if evidence.target_viewpoint is not None:
        assert seen_from_target is not None
        shares.append(_in_front(seen_from_target, target, evidence.target_viewpoint, distance))
    if evidence.source_viewpoint is not None:
        assert seen_as_scan is not None
        viewpoint = transform.apply(evidence.source_viewpoint[None, :])[0]
        shares.append(_in_front(_strided(target), seen_as_scan, viewpoint, distance, sampled=True))
    measured = [s for s in shares if s is not None]
    if not measured:
        return Signal(None, MAX_FREE_SPACE, None)
    value = max(measured)
    return _threshold_signal(
        value,
        MAX_FREE_SPACE,
        False,
        f"free space: {value:.0%} of the moved points lie in space the other scanner saw through "
        f"(at most {MAX_FREE_SPACE:.0%})",
    )


def _in_front(
    points: np.ndarray, scan: np.ndarray, viewpoint: np.ndarray, margin: float, sampled: bool = False
) -> float | None:
    """Share of ``points`` nearer to ``viewpoint`` than the surface ``scan`` saw in their direction
    (``sampled``: ``scan`` is already the scan's ``_strided(scan, 4 * _SAMPLE)``, the rays)."""
    from ...core.registration.nearest import NearestTree

    rays = (_strided(scan, 4 * _SAMPLE) if not sampled else scan) - viewpoint
    ranges = np.linalg.norm(rays, axis=1)
    keep = ranges > 0
    rays, ranges = rays[keep], ranges[keep]
    if ranges.size < 2:
        return None
    directions = rays / ranges[:, None]
    tree = NearestTree(directions)
    # The scan's angular sampling: the median angle to the nearest other direction; a point is on a ray
    # the scanner sampled when a direction lies within two of those.
    step = float(np.median(tree.neighbourhoods(directions[:: max(1, directions.shape[0] // 2000)], 2, None)[0][:, 1]))
    offsets = points - viewpoint
    point_ranges = np.linalg.norm(offsets, axis=1)
    ok = point_ranges > 0
    found, index = tree.nearest(offsets[ok] / point_ranges[ok, None], max(2.0 * step, 1e-9))
    seen = np.full(int(ok.sum()), np.nan)
    hit = np.isfinite(found)
    seen[hit] = ranges[index[hit]]
    return free_space_violations(point_ranges[ok], seen, 3.0 * margin)


def _percent(value: float | None) -> str:
    return "none" if value is None else f"{value:.1%}"


def ransac_consensus(ransac: Any, target_down: np.ndarray, model: str) -> tuple[int, int, int, int, float]:
    """The evidence tuple of a RansacResult over matches into ``target_down``."""
    from ...core.estimators.conditioning import minimal_pairs

    m = minimal_pairs(model, target_down.shape[1])
    p_chance = chance_inlier_probability(target_down, ransac.threshold)
    return int(np.count_nonzero(ransac.inliers)), int(ransac.inliers.shape[0]), m, int(ransac.hypotheses), p_chance


def with_symmetry(checked: Verification, rival: Any) -> Verification:
    """``checked`` with the ``symmetric_rival`` signal of ``symmetry.closest_rival`` (None: no rival made):
    a turned rival that ties makes the verdict ``ambiguous``, its angle in the reason."""
    from .symmetry import MAX_RESIDUAL_GAP_BETTER, MAX_SHARPNESS_GAP, MIN_RIVAL_FITNESS

    if rival is None:
        signal = Signal(None, MIN_RIVAL_FITNESS, None)
    else:
        close = (
            f"fits about as well ({rival.fitness_ratio:.0%} of the best fitness, at least {MIN_RIVAL_FITNESS:.0%}; "
            f"residual sharpness {rival.sharpness_gap:+.2f}, at most +{MAX_SHARPNESS_GAP})"
        )
        if not rival.close:  # it ties by fitting more, its points about as close
            close = (
                f"fits more of the source ({rival.fitness_ratio:.0%} of the best fitness) and its points lie about "
                f"as close (mean residual {rival.residual_gap:+.3f} of the inlier distance, at most "
                f"+{MAX_RESIDUAL_GAP_BETTER} where it fits more; or the clouds are mirror images, which no rigid pose "
                "maps)"
            )
        reason = (
            f"ambiguous registration: the pose turned {rival.degrees:.0f} degrees (a half turn about the overlap's "
            f"{rival.axis} axis, refined by ICP) {close}: the scene's symmetry does not fix the pose; give matched "
            "points or --pairing nearest --init"
        )
        signal = Signal(rival.fitness_ratio, MIN_RIVAL_FITNESS, not rival.ties, "" if not rival.ties else reason)
    signals = {**checked.signals, "symmetric_rival": signal}
    detail = dict(checked.detail)
    if rival is not None:
        detail["symmetric_rival"] = {
            "fitness_ratio": rival.fitness_ratio,
            "sharpness_gap": rival.sharpness_gap if np.isfinite(rival.sharpness_gap) else None,  # None: stopped coarse
            "degrees": rival.degrees,
            "axis": rival.axis,
            "residual_gap": rival.residual_gap if np.isfinite(rival.residual_gap) else None,
        }
    if signal.passed is not False:
        return Verification(checked.verdict, signals, checked.reasons, checked.seconds, detail)
    verdict = AMBIGUOUS if checked.verdict in (CONFIDENT, AMBIGUOUS) or pose_not_fixed(checked) else checked.verdict
    return Verification(verdict, signals, (*checked.reasons, signal.reason), checked.seconds, detail)
