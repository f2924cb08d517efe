"""Two clouds without correspondences: global registration on FPFH matches, then ICP; or ICP alone."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ...core.geometry.moments import rowwise
from ...core.geometry.sampling import bounding_diagonal, extent
from ...core.geometry.spacing import residual_spacing
from ...core.geometry.transform import Transform
from ...core.registration.icp import IcpResult
from ...core.registration.nearest import NearestTree
from ...core.robust.ransac import RansacResult
from ...errors import DegenerateError, InputError, NotConvergedError, UnverifiedError
from ...progress import report
from ..options import DISTANCE_RANGE, AlignOptions, parse_viewpoint
from ..verify import recording
from ..verify.verification import AMBIGUOUS, CONFIDENT, Evidence, Verification, pose_not_fixed, ransac_consensus, verify
from .early_refusal import SCREEN_POINTS, fixed_failure, screen_refutes, screens_best
from .global_registration import MIN_FEATURE_POINTS, global_registration, graph_fallback, same_pose
from .low_overlap import Verified, choose_among, needs_rivals, rival_candidates
from .refine import FINE_POINTS, coarse_icp, fine_icp, icp_plan
from .residual_pass import MovedSource
from .voxels import Grids, automatic_voxel


class SpanError(InputError):
    """The clouds reach further than a voxel grid can index: a stray point, usually a damaged file."""


@dataclass(frozen=True)
class Registration:
    """``transform`` maps the source into the target frame; ``ransac`` and ``icp`` are the steps' own
    results, whose transforms are between the centred (local) frames the steps ran in."""

    transform: Transform
    residuals: np.ndarray  # per source point: distance to the nearest target point (inf beyond the inlier
    # distance unless options.verification.exact_residuals)
    inliers: np.ndarray  # per source point: within the inlier distance
    inlier_distance: float
    ransac: RansacResult | None
    icp: IcpResult | None
    detail: dict[str, Any] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    verification: Verification | None = None


def register(
    source: np.ndarray,
    target: np.ndarray,
    pairing: str,
    options: AlignOptions,
    *,
    init: Transform | None = None,
    threshold: float | None = None,
    prepared: Any = None,
) -> Registration:
    """``pairing`` 'features' (global registration, then ICP), 'phase' (phase correlation, then ICP) or
    'nearest' (ICP from ``init``, else identity).

    ``options`` supplies the model, the RANSAC budget and the ICP settings; ``threshold`` (absolute) is
    the feature-match inlier distance, by default 1.5 voxels. ``prepared`` (pipeline/many_scans/edges/scan_features.py's
    PreparedPair, from ``register``): each cloud's local frame, spacing and grids, computed once per scan.
    """
    if pairing == "features" and min(source.shape[0], target.shape[0]) < MIN_FEATURE_POINTS:
        raise DegenerateError(
            f"too few points for registration without correspondences ({source.shape[0]} and {target.shape[0]}; "
            f"it needs at least {MIN_FEATURE_POINTS} in each cloud): give matched points (an id column or "
            "equal counts with --pairing index) or a starting transform with --pairing nearest --init"
        )
    # Work in local frames, each cloud shifted by a point near its centroid: UTM or ECEF coordinates
    # (1e6-1e7) would otherwise make the point-to-plane step (rotations about the origin) meaningless.
    report("preparing", "k-d tree, point spacing, voxel grids")
    if prepared is None:
        source_origin, target_origin = _reference(source), _reference(target)
        source, target = rowwise(np.subtract, source, source_origin), rowwise(np.subtract, target, target_origin)
    else:
        (source_origin, target_origin), (source, target) = prepared.origins, prepared.local
    to_local = Transform(np.eye(source.shape[1]), -target_origin)
    from_local = Transform(np.eye(source.shape[1]), source_origin)
    if init is not None:
        init = to_local.compose(init.compose(from_local))
    # the source's Z-order for the residual pass, sorted on a second thread while the target's tree is built
    moving = MovedSource(source, early=True)
    # one tree of the full target: spacing, fine ICP, final residuals
    target_tree = NearestTree(target) if prepared is None else prepared.target_tree()
    voxel, spacing = automatic_voxel(target, target_tree) if prepared is None else prepared.target_geometry
    auto_voxel = voxel
    diagonal = bounding_diagonal(target)
    if options.features.voxel is not None:
        voxel = options.features.voxel.resolve_within(diagonal, "--voxel")
    span = float(max((high - low).max() for low, high in (extent(source), extent(target))))
    if span > DISTANCE_RANGE[1] * min(voxel, spacing):
        raise SpanError(
            f"the clouds span {span:.6g}, more than {DISTANCE_RANGE[1]:g} voxels of {min(voxel, spacing):.6g}: "
            "a stray point far from the others (a damaged file?)"
        )
    detail: dict[str, Any] = {"voxel": voxel, "spacing": spacing}
    grids = Grids(source, target, spacing, features=pairing == "features" and options.features.fpfh == "numpy")
    if prepared is not None:
        grids = prepared.grids()
    # The last ICP distance and the spread's bound follow the spacing a right pose's residuals see: across the
    # rings of a ring LiDAR, not along them (core.geometry.spacing.residual_spacing).
    grids.residual_spacing = residual_spacing(target, target_tree, spacing)
    # The features' verification runs coarse ICP even under --no-icp: the plan serves both.
    plan = (
        icp_plan(options, grids, voxel, diagonal, auto_voxel)
        if options.refinement.icp or pairing in ("features", "phase")
        else None
    )
    robust = coarse = None
    found = None
    if pairing == "features" and plan is not None:
        found = global_registration(source, grids, voxel, options, plan, threshold, auto_voxel)
        robust, coarse = found.ransac, found.coarse
        detail.update(found.detail)
        start = robust.transform
    elif pairing == "phase" and plan is not None:
        cell = options.phase.phase_cell.resolve(diagonal) if options.phase.phase_cell is not None else None
        from ..phase.registration import phase_registration

        phased = phase_registration(grids, options, plan, cell, options.estimation.up, target_tree)
        coarse, start = phased.coarse, phased.start
        detail.update(phased.detail)
    else:
        start = init if init is not None else Transform.identity(source.shape[1])
    refined = None
    warnings: list[str] = []
    transform = start
    # A rival as good as the best pose fails the verification whatever the fine ICP does, and leaves no fallback:
    # a refusal is decided here (pipeline/clouds/early_refusal.py), judged at the coarse pose, unless the pose is
    # wanted anyway (--accept-unverified).
    tied = (
        found is not None
        and options.refinement.icp
        and not options.verification.accept_unverified
        and fixed_failure(found.detail.get("rival_ratio"), None) == "unique_optimum"
    )
    origins = (source_origin, target_origin)
    tries = _Tries(source, target, grids, plan, options, target_tree, voxel, found, origins, moving)
    screened = None  # (the screened pose's ICP, distances, verification) when the screen refuted the best pose
    if tied and coarse is not None:
        transform = coarse.transform
    elif options.refinement.icp and plan is not None:
        if coarse is None:
            report("ICP level 1/2", "coarse, on the voxel grids")
            coarse = coarse_icp(grids, start, plan, options)
        if found is not None and screens_best(coarse.fitness, options, tries.screening):
            screened = tries.screen_best(coarse)
        if screened is None:
            report("ICP level 2/2", "fine, on the full clouds")
            refined = fine_icp(grids, coarse, plan, options, target_tree)
        else:
            refined = screened[0]
        transform = refined.transform
        if not refined.converged and screened is None:
            message = f"ICP did not converge in {refined.iterations} iterations (raise --icp-iterations?)"
            if options.refinement.require_converged:
                raise NotConvergedError(message)
            warnings.append(message)
    inlier_distance = refined.max_distance if refined is not None else (threshold or 1.5 * voxel)
    if tied and plan is not None:
        inlier_distance = plan.final_distance
    in_global_frames = to_local.inverse().compose(transform.compose(from_local.inverse()))
    if screened is None:
        report("residuals", "each source point to its nearest target point")
        distances = moving.distances(target_tree, transform, inlier_distance, options.verification.exact_residuals)
        verification = _verify(
            source, target, transform, target_tree, distances, inlier_distance, voxel, options, found, origins,
            moving, grids.residual_spacing,
        )
    else:  # refuted on the sample: its verdict is the refusal's unless a fallback is confident
        distances, verification = screened[1], screened[2]
    tie = verification.signals["unique_optimum"].passed is False  # a rival as good: the others are no answer
    searched = found is not None and options.refinement.icp and plan is not None
    refuted: list[Transform] = []
    if not verification.confident and not tie and searched:
        # The best-fitting pose is refuted by the data: the next distinct ones, then the correspondence
        # graph's, go through the same ICP and verification (a wrong pose of a low-overlap pair can fit
        # better than the right one; the signals tell them apart).
        refuted.append(found.coarse.transform)
        chosen = tries.first_confident(found.alternatives, refuted)
        if chosen is None:
            chosen = tries.first_confident(graph_fallback(found, grids, plan, options, refuted), refuted)
        if chosen is not None:
            robust, refined, distances, verification, rank = chosen
            transform, inlier_distance = refined.transform, refined.max_distance
            in_global_frames = to_local.inverse().compose(transform.compose(from_local.inverse()))
            detail.update(chosen_pose=rank, match_inliers=int(robust.inliers.sum()))
    if searched and verification.confident and needs_rivals(verification):
        # Less than half the source explained: the other poses verified too (pipeline/clouds/low_overlap.py).
        current = Verified(transform, verification, (robust, refined, distances, verification, None))
        picked = choose_among(
            current,
            rival_candidates(found, grids, plan, options, refuted),
            lambda hypothesis, _: tries.screened(*hypothesis),
            lambda a, b: same_pose(a, b, plan.voxel),
            found.coarse.fitness,
        )
        verification = picked.verification
        if picked.payload is not current.payload:
            robust, refined, distances, verification, rank = picked.payload
            transform, inlier_distance = refined.transform, refined.max_distance
            in_global_frames = to_local.inverse().compose(transform.compose(from_local.inverse()))
            detail.update(chosen_pose=rank, match_inliers=int(robust.inliers.sum()), low_overlap_rivals=True)
    # The symmetry's rivals: on a confident pose, and on one only a flat basin, a rival or its core's stability
    # refuses (so the reason names the turned pose that ties, which holds where a noisy plane's curvature passes).
    turnable = plan is not None and options.refinement.icp and source.shape[1] == 3 and not tied
    # register's predicted pairs: the verified edges around the pair already chose among the turned poses
    turnable = turnable and getattr(prepared, "turned_rivals", True)
    half_turns: list[tuple[str, Transform]] | None = [] if recording.active() else None
    if turnable and (verification.verdict in (CONFIDENT, AMBIGUOUS) or pose_not_fixed(verification)):
        verification = _symmetry(
            source, transform, target_tree, inlier_distance, grids, plan, options, verification, half_turns
        )
    if recording.active():  # calibration (benchmarks/bench_verification.py): every pose visited, verified
        from .recorded_poses import record_visits

        tries = None
        if found is not None and plan is not None and options.refinement.icp:
            tries = _Tries(source, target, grids, plan, options, target_tree, voxel, found, origins, moving)
        visits = (found, transform, inlier_distance, verification, half_turns or [])
        record_visits(
            tries,
            visits,
            lambda pose: to_local.inverse().compose(pose.compose(from_local.inverse())),
            lambda pose, distance: _rival_of(source, pose, target_tree, distance, grids, plan, options),
        )
    if not verification.confident and not options.verification.accept_unverified:
        raise UnverifiedError(f"unverified registration: {verification.summary()}")
    if not verification.confident:
        warnings.append(f"unverified registration ({verification.verdict}): {verification.summary()}")
    return Registration(
        in_global_frames,
        distances,
        distances <= inlier_distance,
        inlier_distance,
        robust,
        refined,
        detail,
        tuple(warnings),
        verification,
    )


def _symmetry(source, transform, tree, distance, grids, plan, options, checked, visited=None):  # type: ignore[no-untyped-def]
    """The verdict with the scene's symmetry tried: turned rivals of the final pose, each refined by the
    same two ICP levels (pipeline/verify/symmetry.py); ``visited`` (recording) collects every refined rival."""
    import time

    from ..verify.symmetry import closest_rival
    from ..verify.verification import with_symmetry

    started = time.perf_counter()
    report("verification", "the poses the scene's symmetry allows")

    rival = closest_rival(
        source, transform, tree, distance, _RivalIcp(grids, plan, options, tree), options.estimation.up, visited
    )
    made = with_symmetry(checked, rival)
    return replace(made, seconds=made.seconds + time.perf_counter() - started)


def _rival_of(source, pose, tree, distance, grids, plan, options):  # type: ignore[no-untyped-def]
    """The closest half-turned rival of ``pose`` (recording: as if it were the final pose)."""
    from ..verify.symmetry import closest_rival

    return closest_rival(source, pose, tree, distance, _RivalIcp(grids, plan, options, tree), options.estimation.up)


class _RivalIcp:
    """The two ICP levels for the symmetry's rivals, and the fitness on the voxel grids that stops a hopeless
    rival before the fine level (pipeline/verify/symmetry.py)."""

    def __init__(self, grids: Grids, plan: Any, options: AlignOptions, tree: NearestTree) -> None:
        self.grids, self.plan, self.options, self.tree = grids, plan, options, tree
        self.source_grid = grids.get("source", plan.voxel)[0]
        self.target_grid = NearestTree(grids.get("target", plan.voxel)[0])
        self.reach = max(plan.voxel, plan.final_distance)  # where the coarse level settles

    def grid_fitness(self, pose: Transform) -> float:
        found = self.target_grid.nearest(pose.apply(self.source_grid), self.reach)[0]
        return float(np.mean(np.isfinite(found))) if found.size else 0.0

    def coarse(self, start: Transform) -> tuple[Transform, IcpResult]:
        result = coarse_icp(self.grids, start, self.plan, self.options)
        return result.transform, result

    def fine(self, coarse: IcpResult) -> Transform:
        return fine_icp(self.grids, coarse, self.plan, self.options, self.tree).transform


class _Tries:
    """Fine ICP and verification of the fallback poses, in order, until one is confident."""

    def __init__(self, source, target, grids, plan, options, tree, voxel, found, origins, moving) -> None:  # type: ignore[no-untyped-def]
        self.source, self.target, self.grids, self.plan, self.options = source, target, grids, plan, options
        self.tree, self.voxel, self.found, self.origins = tree, voxel, found, origins
        self.moving = moving
        self.rank = 1
        # the screen pays only where the fine level's sample is several times the screen's
        self.screening = min(source.shape[0], FINE_POINTS) >= 3 * SCREEN_POINTS

    def first_confident(self, poses: Any, refuted: list[Transform]) -> tuple[Any, ...] | None:
        for alternative, coarse, rival, apart in poses:
            consensus = self.consensus(alternative)
            if fixed_failure(rival, consensus) is not None:  # no fine ICP can make it confident: refuted as it is
                self.rank += 1
                refuted.append(coarse.transform)
                continue
            made = self.verified(alternative, coarse, rival, apart, consensus)
            if made.verification.confident:
                return made.payload
            refuted.append(coarse.transform)
        return None

    def screened(self, alternative: Any, coarse: Any, rival: float, apart: float | None) -> Verified | None:
        """``verified``, unless a signal no ICP changes already refutes the pose: then None, without its fine ICP
        (the low-overlap candidates; the rank counts it, as ``first_confident`` does)."""
        consensus = self.consensus(alternative)
        if fixed_failure(rival, consensus) is not None:
            self.rank += 1
            return None
        return self.verified(alternative, coarse, rival, apart, consensus)

    def screen_best(self, coarse: IcpResult) -> tuple[IcpResult, np.ndarray, Verification] | None:
        """The search's best pose screened as a fallback is (``verified``): (its ICP on the sample, distances,
        verification) when the screen refutes it, else None (it gets the full fine ICP)."""
        rival, apart = self.found.detail.get("rival_ratio"), self.found.detail.get("rival_degrees")
        screened = fine_icp(self.grids, coarse, self.plan, self.options, self.tree, points=SCREEN_POINTS)
        near, checked = self.verify_pose(
            screened.transform, screened.max_distance, None, rival, apart, self.found.consensus
        )
        return (screened, near, checked) if screen_refutes(checked) else None

    def consensus(self, alternative: Any) -> Any:
        """The pose's feature consensus on the target grid (the significance signal's counts), or None."""
        if alternative is None:
            return None
        return ransac_consensus(alternative, self.grids.get("target", self.voxel)[0], self.options.estimation.model)

    def verified(
        self, alternative: Any, coarse: Any, rival: float, apart: float | None, consensus: Any = None
    ) -> Verified:
        """Fine ICP and the verification of one pose; the payload is what ``register`` returns of it. The pose is
        first screened: refined on a sample of the source and verified there (pipeline/clouds/early_refusal.py);
        one the screen clearly refutes is returned so, without the full fine ICP."""
        self.rank += 1
        if consensus is None:
            consensus = self.consensus(alternative)
        if self.screening:
            screened = fine_icp(self.grids, coarse, self.plan, self.options, self.tree, points=SCREEN_POINTS)
            distance = screened.max_distance
            near, checked = self.verify_pose(screened.transform, distance, alternative, rival, apart, consensus)
            if screen_refutes(checked):
                return Verified(screened.transform, checked, (alternative, screened, near, checked, self.rank))
        candidate, near, checked = self.check(alternative, coarse, rival, apart, consensus)
        return Verified(candidate.transform, checked, (alternative, candidate, near, checked, self.rank))

    def check(
        self, alternative: Any, coarse: IcpResult, rival: Any, apart: Any, consensus: Any = None
    ) -> tuple[IcpResult, Any, Any]:
        """Fine ICP from ``coarse`` and the verification of its pose (``alternative``: its RANSAC consensus, or
        None; ``rival``, ``apart``: its best distinct rival's fitness ratio and angle)."""
        candidate = fine_icp(self.grids, coarse, self.plan, self.options, self.tree)
        distance = candidate.max_distance
        near, checked = self.verify_pose(candidate.transform, distance, alternative, rival, apart, consensus)
        return candidate, near, checked

    def verify_pose(
        self, pose: Transform, distance: float, alternative: Any, rival: Any, apart: Any, consensus: Any = None
    ) -> Any:
        """(each source point's distance to the target within ``distance``, the verification) of ``pose``."""
        near = self.moving.distances(self.tree, pose, distance)
        if consensus is None:
            consensus = self.consensus(alternative)
        evidence_of = replace(self.found, detail={"rival_ratio": rival, "rival_degrees": apart}, consensus=consensus)
        checked = _verify(
            self.source,
            self.target,
            pose,
            self.tree,
            near,
            distance,
            self.voxel,
            self.options,
            evidence_of,
            self.origins,
            self.moving,
            self.grids.residual_spacing,
        )
        return near, checked


def _verify(
    source: np.ndarray,
    target: np.ndarray,
    transform: Transform,
    target_tree: Any,
    distances: np.ndarray,
    inlier_distance: float,
    voxel: float,
    options: AlignOptions,
    found: Any,
    origins: tuple[np.ndarray, np.ndarray],
    moving: MovedSource | None = None,
    spacing: float | None = None,
) -> Verification:
    """The verification of a pose (local frames), with the evidence of the feature search ``found``;
    ``spacing`` the target's median point spacing, measured once by the registration."""
    rival = consensus = None
    if found is not None:
        rival = (found.detail.get("rival_ratio"), found.detail.get("rival_degrees"))
        consensus = found.consensus
    views = [
        parse_viewpoint(options.verification.source_viewpoint, "--source-viewpoint"),
        parse_viewpoint(options.verification.target_viewpoint, "--target-viewpoint"),
    ]
    evidence = Evidence(
        rival_ratio=None if rival is None else rival[0],
        rival_degrees=None if rival is None else rival[1],
        consensus=consensus,
        source_viewpoint=None if views[0] is None or views[0].shape[0] != source.shape[1] else views[0] - origins[0],
        target_viewpoint=None if views[1] is None or views[1].shape[0] != target.shape[1] else views[1] - origins[1],
    )
    raw = recording.active()  # calibration: the overlap's residuals and normals kept (pipeline/verify/recording.py)
    checked = verify(
        source, target, transform, target_tree, inlier_distance, voxel, evidence, distances, moving, raw, spacing
    )
    if moving is not None:
        moving.release()  # the moved source and its tree: 10M points take 300 MB
    return checked


def _reference(points: np.ndarray) -> np.ndarray:
    """A point near the centroid (a strided sample's mean), so that local coordinates are small."""
    return points[:: max(1, points.shape[0] // 1024)].mean(axis=0)
