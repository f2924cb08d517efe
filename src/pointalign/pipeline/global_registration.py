"""Global registration without correspondences: FPFH matches between the voxel grids (Rusu et al. 2009),
RANSAC on them from several starts, and the pose that ICP fits best."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.features import descriptor_matches, estimate_normals, fpfh, ratio_matches
from ..core.icp import IcpResult
from ..core.ransac import RansacResult, ransac
from ..core.transform import Transform, rotation_difference_deg
from ..errors import DegenerateError, InputError, NoConsensusError
from ..progress import report
from .options import AlignOptions
from .refine import IcpPlan, coarse_icp
from .voxels import Grids, automatic_voxel

MIN_FEATURE_POINTS = 100  # fewer points than this carry no usable local geometry
_MIN_MATCHES = 30
_SAME_POSE_DEG = 5.0  # two poses closer than this (and _SAME_POSE_VOXELS) are one
_SAME_POSE_VOXELS = 2.0
_EXTRA_SAMPLES = 1_000_000  # RANSAC samples of each search after the first
_AMBIGUOUS = 0.95  # a different pose fitting this well relative to the best one: the data do not decide


@dataclass(frozen=True)
class GlobalResult:
    ransac: RansacResult  # the chosen start, between the centred frames
    coarse: IcpResult  # coarse ICP from it: the pose the verification judged
    detail: dict[str, Any]


def _features(grids: Grids, cloud: str, voxel: float, engine: str) -> tuple[np.ndarray, np.ndarray]:
    down = grids.get(cloud, voxel)[0]
    normals = estimate_normals(down, 2.0 * voxel, 30)
    if engine == "open3d":
        from .open3d_fpfh import open3d_fpfh

        return down, open3d_fpfh(down, normals, 5.0 * voxel, 100)
    return down, fpfh(down, normals, 5.0 * voxel, 100)


def _same_pose(a: Transform, b: Transform, voxel: float) -> bool:
    """In the centred frames a translation difference is how far the cloud's middle moves."""
    close = np.linalg.norm(a.translation - b.translation) < _SAME_POSE_VOXELS * voxel
    return bool(close and rotation_difference_deg(a, b) < _SAME_POSE_DEG)


MatchSet = tuple[str, np.ndarray, np.ndarray]  # (name, source indices, target indices)


def _match_sets(source_features: np.ndarray, target_features: np.ndarray, options: AlignOptions) -> list[MatchSet]:
    """The descriptor matches RANSAC searches, by ``--matching``.

    ``auto``: the mutual matches, then every source point's nearest match. Mutual matches are fewer and
    cleaner; on sparse or repetitive geometry (keypoint clouds) the mutual filter drops nearly every
    right match, and the nearest ones still hold them. ``ratio``: Lowe's ratio test.
    """
    if options.matching == "ratio":
        return [("ratio", *ratio_matches(source_features, target_features, options.match_ratio))]
    forward, mutual = descriptor_matches(source_features, target_features)
    every = np.arange(forward.size)
    mutual_set = ("mutual", every[mutual], forward[mutual])
    nearest_set = ("nearest", every, forward)
    if options.matching == "mutual":
        return [mutual_set]
    if options.matching == "nearest":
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
        for seed in (options.seed, options.seed + 1):
            # The first search has the whole budget; the checks after it at most _EXTRA_SAMPLES each, so
            # that data RANSAC cannot settle (a cylinder: every match ambiguous) do not cost four budgets.
            first = not found and not failures
            budget = options.max_iterations if first else min(options.max_iterations, _EXTRA_SAMPLES)
            report("RANSAC", f"{i.size} {name} feature matches, seed {seed}")
            try:
                result = ransac(
                    source_down[i],
                    target_down[j],
                    tau,
                    model=options.model,
                    up=options.up,
                    confidence=options.confidence,
                    max_iterations=budget,
                    seed=seed,
                )
            except (NoConsensusError, DegenerateError) as exc:  # degenerate: a consensus on one line or point
                failures.append(f"{i.size} {name} matches, seed {seed}: {exc}")
                continue
            found.append((name, int(i.size), result))
    return found, failures


def _choose(
    hypotheses: list[tuple[str, int, RansacResult]], grids: Grids, plan: IcpPlan, options: AlignOptions
) -> tuple[tuple[str, int, RansacResult], IcpResult, int]:
    """Coarse ICP from each distinct pose; the best fitness wins. A different pose that fits nearly as
    well means the geometry does not fix the pose (a symmetric room, a cylinder): that is a failure,
    not a guess."""
    tried: list[tuple[tuple[str, int, RansacResult], IcpResult]] = []
    for hypothesis in hypotheses:
        if not any(_same_pose(hypothesis[2].transform, h[2].transform, plan.voxel) for h, _ in tried):
            tried.append((hypothesis, coarse_icp(grids, hypothesis[2].transform, plan, options)))
    tried.sort(key=lambda t: -t[1].fitness)  # stable: equal fitness keeps the order of the search
    (best, best_icp), rivals = tried[0], tried[1:]
    for _, rival in rivals:
        if rival.fitness >= _AMBIGUOUS * best_icp.fitness and not _same_pose(
            rival.transform, best_icp.transform, plan.voxel
        ):
            apart = rotation_difference_deg(rival.transform, best_icp.transform)
            raise DegenerateError(
                f"ambiguous registration: two poses {apart:.0f} degrees apart fit about equally well (fitness "
                f"{best_icp.fitness:.3f} and {rival.fitness:.3f}); the clouds' shape does not fix the pose: "
                "give matched points or --pairing nearest --init"
            )
    return best, best_icp, len(tried)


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
    if options.model in ("similarity", "yaw-similarity"):
        source_voxel = automatic_voxel(source)[0] * voxel / target_auto_voxel
    # The two clouds' features are independent and numpy releases the GIL in most of the work: two
    # threads take 0.15 s where one takes 0.27 s on a bunny pair, with the same bytes.
    report("features", f"FPFH on voxel grids of {voxel:.4g}")
    with ThreadPoolExecutor(max_workers=2) as pool:
        source_job = pool.submit(_features, grids, "source", source_voxel, options.fpfh)
        target_down, target_features = _features(grids, "target", voxel, options.fpfh)
        source_down, source_features = source_job.result()
    cells = min(source_down.shape[0], target_down.shape[0])
    if cells < MIN_FEATURE_POINTS:
        raise DegenerateError(
            f"the voxel {voxel:.6g} leaves {cells} cells in a cloud, too few for features (at least "
            f"{MIN_FEATURE_POINTS}): use a smaller --voxel, or leave it out for the automatic one"
        )
    tau = threshold if threshold is not None else 1.5 * voxel
    sets = _match_sets(source_features, target_features, options)
    hypotheses, failures = _hypotheses(source_down, target_down, sets, tau, options)
    if not hypotheses:
        raise NoConsensusError(f"global registration on feature matches failed: {failures[-1]}")
    report("ICP level 1/2", f"coarse, verifying {len(hypotheses)} RANSAC poses")
    (matching, matches, result), coarse, poses = _choose(hypotheses, grids, plan, options)
    detail = {
        "voxel": voxel,
        "source_downsampled": int(source_down.shape[0]),
        "target_downsampled": int(target_down.shape[0]),
        "match_threshold": tau,
        "fpfh": options.fpfh,
        "matches": matches,
        "matching": matching,
        "match_inliers": int(result.inliers.sum()),
        "global_hypotheses": len(hypotheses),
        "distinct_poses": poses,
    }
    return GlobalResult(result, coarse, detail)
