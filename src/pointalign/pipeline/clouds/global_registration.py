"""Global registration without correspondences: FPFH matches between the voxel grids (Rusu et al. 2009),
RANSAC on them from several starts, and the pose that ICP fits best."""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...core.geometry.transform import Transform, rotation_difference_deg
from ...core.registration.features import descriptor_matches, fpfh, ratio_matches
from ...core.registration.icp import IcpResult
from ...core.robust.ransac import RansacResult
from ...errors import DegenerateError, InputError, NoConsensusError
from ...progress import report
from ..options import AlignOptions
from ..verify.verification import ransac_consensus
from .challenger import challenger, fits_more_at_start, ransac_on_matches
from .refine import IcpPlan, coarse_icp
from .voxels import Grids, automatic_voxel

MIN_FEATURE_POINTS = 100  # fewer points than this carry no usable local geometry
_MIN_MATCHES = 30
_SAME_POSE_DEG = 5.0  # two poses closer than this (and _SAME_POSE_VOXELS) are one
_SAME_POSE_VOXELS = 2.0
_EXTRA_SAMPLES = 1_000_000  # RANSAC samples of each search after the first


@dataclass(frozen=True)
class GlobalResult:
    ransac: RansacResult  # the chosen start, between the centred frames
    coarse: IcpResult  # coarse ICP from it: the pose the verification judged
    detail: dict[str, Any]
    consensus: tuple[int, int, int, int, float] | None = None  # the chosen consensus against chance (verification)
    # The next distinct poses by fitness, for when the best one fails the verification: (the hypothesis,
    # its coarse ICP, its best distinct rival below it: fitness ratio and degrees apart).
    alternatives: tuple[tuple[RansacResult, IcpResult, float, float | None], ...] = ()
    poses: tuple[IcpResult, ...] = ()  # every distinct pose's coarse ICP, best fitness first
    features: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float] | None = None  # downs, FPFHs, tau


def _features(grids: Grids, cloud: str, voxel: float, engine: str) -> tuple[np.ndarray, np.ndarray]:
    known = grids.known_features(cloud, voxel, engine) if hasattr(grids, "known_features") else None
    if known is not None:  # register: each scan's features computed once (pipeline/many_scans/edges/scan_features.py)
        return known
    down = grids.get(cloud, voxel)[0]
    normals = grids.normals(cloud, voxel)  # the target's: the ICP plan's, computed once
    if engine == "open3d":
        from .open3d_fpfh import open3d_fpfh

        return down, open3d_fpfh(down, normals, 5.0 * voxel, 100)
    return down, fpfh(down, normals, 5.0 * voxel, 100, found=grids.neighbourhood(cloud, voxel))


def same_pose(a: Transform, b: Transform, voxel: float) -> bool:
    """In the centred frames a translation difference is how far the cloud's middle moves."""
    close = np.linalg.norm(a.translation - b.translation) < _SAME_POSE_VOXELS * voxel
    return bool(close and rotation_difference_deg(a, b) < _SAME_POSE_DEG)


MatchSet = tuple[str, np.ndarray, np.ndarray]  # (name, source indices, target indices)


def _match_sets(
    source_features: np.ndarray, target_features: np.ndarray, options: AlignOptions, known: Any = None
) -> list[MatchSet]:
    """The descriptor matches RANSAC searches, by ``--matching``.

    ``auto``: the mutual matches, then every source point's nearest match. Mutual matches are fewer and
    cleaner; on sparse or repetitive geometry (keypoint clouds) the mutual filter drops nearly every
    right match, and the nearest ones still hold them. ``ratio``: Lowe's ratio test.
    """
    if options.features.matching == "ratio":
        return [("ratio", *ratio_matches(source_features, target_features, options.features.match_ratio))]
    forward, mutual = known if known is not None else descriptor_matches(source_features, target_features)
    every = np.arange(forward.size)
    mutual_set = ("mutual", every[mutual], forward[mutual])
    nearest_set = ("nearest", every, forward)
    if options.features.matching == "mutual":
        return [mutual_set]
    if options.features.matching == "nearest":
        return [nearest_set]
    return ([mutual_set] if mutual.sum() >= _MIN_MATCHES else []) + [nearest_set]


def _hypotheses(
    source_down: np.ndarray, target_down: np.ndarray, sets: list[MatchSet], tau: float, options: AlignOptions
) -> tuple[list[tuple[str, int, RansacResult]], list[str]]:
    """RANSAC on each match set from two seeds (a second seed is a second, independent search); each
    consensus passes RANSAC's own significance test. Returns the consensuses and the failures."""
    found: list[tuple[str, int, RansacResult]] = []
    failures: list[str] = []
    for name, i, j in sets:
        for seed in (options.consensus.seed, options.consensus.seed + 1):
            # The first search has the whole budget; the checks after it at most _EXTRA_SAMPLES each, so
            # that data RANSAC cannot settle (a cylinder: every match ambiguous) do not cost four budgets.
            first = not found and not failures
            budget = (
                options.consensus.max_iterations if first else min(options.consensus.max_iterations, _EXTRA_SAMPLES)
            )
            report("RANSAC", f"{i.size} {name} feature matches, seed {seed}")
            try:
                result = ransac_on_matches(source_down[i], target_down[j], tau, options, budget, seed)
            except (NoConsensusError, DegenerateError) as exc:  # degenerate: a consensus on one line or point
                failures.append(f"{i.size} {name} matches, seed {seed}: {exc}")
                continue
            found.append((name, int(i.size), result))
    return found, failures


_GRAPH_K = 3  # candidate matches per source point for the correspondence graph (top-k in descriptor space)
_GRAPH_POSES = 4  # the graph's best hypotheses (by inlier count) that go on to coarse ICP
# The graph's edges compare lengths, which a motion without scale keeps: each clique is fitted with the pair's
# model (PCL's office keypoints under --model yaw: RANSAC's consensuses are all 54-80 degrees off, the graph's
# yaw fit lands within 1 degree).
_GRAPH_MODELS = ("rigid", "yaw")


def _graph_hypotheses(
    source_down: np.ndarray,
    target_down: np.ndarray,
    source_features: np.ndarray,
    target_features: np.ndarray,
    tau: float,
    options: AlignOptions,
) -> list[tuple[str, int, RansacResult]]:
    """Hypotheses of the correspondence graph (core/robust/correspondence_graph.py) on the top-k descriptor
    matches, in RANSAC's result type, so that the same coarse ICP and verification judge them all."""
    if options.estimation.model not in _GRAPH_MODELS:
        return []
    from ...core.robust.correspondence_graph import graph_hypotheses, top_k_candidates  # the fallback's: rarely needed

    i, j, distance = top_k_candidates(source_features, target_features, _GRAPH_K)
    order = np.lexsort((np.arange(distance.size), distance))  # the closest descriptors first
    found, seeds = graph_hypotheses(
        source_down[i], target_down[j], tau, model=options.estimation.model, order=order, up=options.estimation.up
    )
    results = []
    for hypothesis in found[:_GRAPH_POSES]:
        result = RansacResult(
            transform=hypothesis.transform,
            inliers=hypothesis.inliers,
            iterations=seeds,
            hypotheses=seeds,
            threshold=tau,
            confidence=options.consensus.confidence,
            seed=options.consensus.seed,
            stopped="graph",
            conditioning=hypothesis.conditioning,
        )
        results.append(("graph", int(i.size), result))
    return results


def _choose(
    hypotheses: list[tuple[str, int, RansacResult]], grids: Grids, plan: IcpPlan, options: AlignOptions
) -> tuple[
    tuple[str, int, RansacResult], IcpResult, tuple[IcpResult, ...], tuple[float | None, float | None], tuple[Any, ...]
]:
    """Coarse ICP from each distinct pose; the best fitness wins. Also returns the best distinct rival:
    (its fitness over the best one's, degrees apart), for the verification's unique-optimum rule (a
    different pose that fits nearly as well means the geometry does not fix the pose: a symmetric room,
    a cylinder)."""
    tried: list[tuple[tuple[str, int, RansacResult], IcpResult]] = []
    for hypothesis in hypotheses:
        if not any(same_pose(hypothesis[2].transform, h[2].transform, plan.voxel) for h, _ in tried):
            tried.append((hypothesis, coarse_icp(grids, hypothesis[2].transform, plan, options)))
    tried.sort(key=lambda t: -t[1].fitness)  # stable: equal fitness keeps the order of the search
    (best, best_icp), rivals = tried[0], tried[1:]
    rival: tuple[float | None, float | None] = (None, None)
    for _, other in rivals:
        if not same_pose(other.transform, best_icp.transform, plan.voxel):
            ratio = other.fitness / best_icp.fitness if best_icp.fitness > 0 else 1.0
            if rival[0] is None or ratio > rival[0]:
                rival = (ratio, rotation_difference_deg(other.transform, best_icp.transform))
    if rival[0] is None:
        rival = (0.0, None)
    return best, best_icp, tuple(t[1] for t in tried), rival, _alternatives(tried, plan.voxel)


_ALTERNATIVES = 3  # distinct poses after the best that the verification may fall back on


def _alternatives(
    tried: list[tuple[tuple[str, int, RansacResult], IcpResult]], voxel: float
) -> tuple[tuple[RansacResult, IcpResult, float, float | None], ...]:
    """The next distinct poses by coarse fitness, each with its best distinct rival among those below it
    (the ones above it are only considered when the verification refuted them)."""
    found = []
    for k in range(1, min(len(tried), 1 + _ALTERNATIVES)):
        (_, _, result), icp_result = tried[k]
        if any(same_pose(icp_result.transform, t[1].transform, voxel) for t in tried[:k]):
            continue  # coarse ICP took it to a pose already tried
        ratio, apart = 0.0, None
        for _, other in tried[k + 1 :]:
            if not same_pose(other.transform, icp_result.transform, voxel) and icp_result.fitness > 0:
                if other.fitness / icp_result.fitness > ratio:
                    ratio = other.fitness / icp_result.fitness
                    apart = rotation_difference_deg(other.transform, icp_result.transform)
        found.append((result, icp_result, ratio, apart))
    return tuple(found)


def _side_by_side(first: Callable[[], Any], second: Callable[[], Any]) -> tuple[Any, Any]:
    """(first(), second()): ``first`` on a thread of its own while ``second`` runs on this one; an exception
    of either is raised here (``second``'s first). A bare thread: concurrent.futures costs its import (and
    logging's) for one job."""
    box: dict[str, Any] = {}

    def run() -> None:
        try:
            box["value"] = first()
        except BaseException as exc:  # handed to the caller's thread below
            box["error"] = exc

    thread = threading.Thread(target=run, name="pointalign-features", daemon=True)
    thread.start()
    try:
        theirs = second()
    finally:
        thread.join()
    if "error" in box:
        raise box["error"]
    return box["value"], theirs


def global_registration(
    source: np.ndarray,
    grids: Grids,
    voxel: float,
    options: AlignOptions,
    plan: IcpPlan,
    threshold: float | None,
    target_auto_voxel: float,
) -> GlobalResult:
    """The start for ICP: RANSAC on FPFH matches between the voxel grids, verified by coarse ICP.

    ``target_auto_voxel`` is the target's automatic voxel: a similarity scales the source's own by
    ``voxel / target_auto_voxel``, so a ``--voxel`` given in target units applies to both."""
    spacing = grids.spacing
    if voxel < spacing:  # every point its own cell, and neighbourhoods of 2 and 5 voxels nearly empty
        raise InputError(
            f"--voxel {voxel:.6g} is below the target's point spacing ({spacing:.6g}): the features would see no "
            "neighbours; use a larger --voxel, or leave it out for the automatic one"
        )
    source_voxel = voxel
    # the same number of cells in both clouds: features at one relative scale
    if options.estimation.model in ("similarity", "yaw-similarity"):
        source_voxel = automatic_voxel(source)[0] * voxel / target_auto_voxel
    # The two clouds' features are independent and numpy releases the GIL in most of the work: two
    # threads take 0.15 s where one takes 0.27 s on a bunny pair, with the same bytes.
    report("features", f"FPFH on voxel grids of {voxel:.4g}")
    (source_down, source_features), (target_down, target_features) = _side_by_side(
        lambda: _features(grids, "source", source_voxel, options.features.fpfh),
        lambda: _features(grids, "target", voxel, options.features.fpfh),
    )
    cells = min(source_down.shape[0], target_down.shape[0])
    if cells < MIN_FEATURE_POINTS:
        raise DegenerateError(
            f"the voxel {voxel:.6g} leaves {cells} cells in a cloud, too few for features (at least "
            f"{MIN_FEATURE_POINTS}): use a smaller --voxel, or leave it out for the automatic one"
        )
    tau = threshold if threshold is not None else 1.5 * voxel
    known = grids.known_matches(source_features, target_features) if hasattr(grids, "known_matches") else None
    sets = _match_sets(source_features, target_features, options, known)  # known: register's, of its pair order
    hypotheses, failures = _hypotheses(source_down, target_down, sets, tau, options)
    if not hypotheses:
        raise NoConsensusError(f"global registration on feature matches failed: {failures[-1]}")
    report("ICP level 1/2", f"coarse, verifying {len(hypotheses)} RANSAC poses")
    (matching, matches, result), coarse, distinct, rival, alternatives = _choose(hypotheses, grids, plan, options)
    rival_hypothesis = challenger(
        sets, (matching, matches, result), coarse, source_down, target_down, tau, options, _EXTRA_SAMPLES
    )
    if (
        rival_hypothesis is not None
        and not same_pose(rival_hypothesis[2].transform, coarse.transform, plan.voxel)
        and fits_more_at_start(source_down, target_down, rival_hypothesis[2].transform, result.transform, tau)
    ):
        # A second consensus in the matches the chosen pose leaves unexplained (pipeline/clouds/challenger.py): it
        # joins the others only when its coarse ICP fits more of the source, so the rest is unchanged otherwise.
        if coarse_icp(grids, rival_hypothesis[2].transform, plan, options).fitness > coarse.fitness:
            hypotheses.append(rival_hypothesis)
            (matching, matches, result), coarse, distinct, rival, alternatives = _choose(
                hypotheses, grids, plan, options
            )
    poses = len(distinct)
    detail = {
        "voxel": voxel,
        "source_downsampled": int(source_down.shape[0]),
        "target_downsampled": int(target_down.shape[0]),
        "match_threshold": tau,
        "fpfh": options.features.fpfh,
        "matches": matches,
        "matching": matching,
        "match_inliers": int(result.inliers.sum()),
        "global_hypotheses": len(hypotheses),
        "distinct_poses": poses,
        "rival_ratio": rival[0],
        "rival_degrees": rival[1],
    }
    features = (source_down, target_down, source_features, target_features, tau)
    consensus = ransac_consensus(result, target_down, options.estimation.model)
    return GlobalResult(result, coarse, detail, consensus, alternatives, distinct, features)


def graph_fallback(
    found: GlobalResult, grids: Grids, plan: IcpPlan, options: AlignOptions, refuted: list[Transform]
) -> list[tuple[RansacResult, IcpResult, float, float | None]]:
    """When every RANSAC pose the verification tried is refuted: the correspondence graph's hypotheses
    (core/robust/correspondence_graph.py), each after coarse ICP, with its best distinct rival among the poses
    not refuted (the other graph poses and the RANSAC poses not yet verified), best fitness first."""
    if found.features is None:
        return []
    source_down, target_down, source_features, target_features, tau = found.features
    candidates: list[tuple[RansacResult, IcpResult]] = []
    known = [p.transform for p in found.poses]
    for _, _, result in _graph_hypotheses(source_down, target_down, source_features, target_features, tau, options):
        refined = coarse_icp(grids, result.transform, plan, options)
        if any(same_pose(refined.transform, k, plan.voxel) for k in known):
            continue
        known.append(refined.transform)
        candidates.append((result, refined))
    candidates.sort(key=lambda c: -c[1].fitness)
    standing = [p for p in found.poses if not any(same_pose(p.transform, r, plan.voxel) for r in refuted)]
    standing += [c[1] for c in candidates]
    out = []
    for result, refined in candidates:
        ratio, apart = 0.0, None
        for other in standing:
            if other is refined or refined.fitness <= 0 or same_pose(other.transform, refined.transform, plan.voxel):
                continue
            if other.fitness / refined.fitness > ratio:
                ratio = other.fitness / refined.fitness
                apart = rotation_difference_deg(other.transform, refined.transform)
        out.append((result, refined, ratio, apart))
    return out
