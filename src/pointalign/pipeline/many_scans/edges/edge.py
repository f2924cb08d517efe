"""One pair of a ``register`` run made into an edge, or refused with its reason: the screen, the two-cloud
pipeline on the scans' prepared features, the edge's checks (verdict, overlap, residual spread), its
information matrix and its last ICP.

``register_edge`` is a plain function of plain values, so an edge gives the same bytes whether it runs in
this process, in a pool of processes or on a Dask worker.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ....errors import InputError, PointAlignError
from ...options import AlignOptions
from ..graph.pose_graph import Edge
from .edge_icp import polish_edge
from .information import information_matrix

DEFAULT_MIN_OVERLAP = 0.25
# Residuals of surfaces that coincide sit near the scanner's noise; of surfaces that only touch, they spread
# over the whole correspondence distance d (uniformly: rmse d/sqrt(3) = 0.58 d). An edge's rmse above this
# fraction of its final ICP distance is no edge (on the bunny: right pairs 0.22-0.42, wrong ones 0.53-0.57).
SPREAD = 0.5


@dataclass(frozen=True)
class EdgeJob:
    source: int
    target: int
    source_points: np.ndarray
    target_points: np.ndarray
    names: tuple[str, str]
    options: AlignOptions
    min_overlap: float
    source_scan: Any = None  # pipeline/many_scans/edges/scan_features.py's ScanFeatures: computed once per scan
    target_scan: Any = None
    init: np.ndarray | None = None  # the source's pose in the target's frame from the initial poses
    matches: Any = None  # the scans' FPFH descriptor matches, when the pair order computed them
    screen: bool = True  # a cheap look for any overlapping pose first (pipeline/many_scans/edges/screen.py)
    predicted: bool = False  # ``init`` is the pose the edges found so far give (prediction.py), not the user's


@dataclass(frozen=True)
class EdgeOutcome:
    source: int
    target: int
    edge: Edge | None
    skipped: str | None  # why the pair is no edge
    kind: str | None  # the error kind, or "low_overlap" / "unverified"
    seconds: float
    start: str = "features"  # how the edge was found: "features", "init" (ICP from the initial poses) or
    # "predicted" (ICP from the pose the edges found before it give: no RANSAC)
    stage: str = "candidate"  # why the pair was registered: "candidate", "bridge" (joins two groups), "loop"


def register_edge(job: EdgeJob) -> EdgeOutcome:
    """Register one pair; an exit-1 failure of the two-cloud pipeline (degenerate, no consensus, ambiguous,
    unverified) or too little overlap is a skipped pair with its reason, never an exception. With initial
    poses, ICP from them first (``--pairing nearest --init``, verified the same way); a pair they do not
    register goes through the features, so a wrong initial pose does not make a wrong edge. The same with
    the pose the edges found so far predict (``job.predicted``)."""
    started = time.perf_counter()
    if job.init is not None:
        outcome = _register_edge(job, job.init, started)
        if outcome.edge is not None:
            return replace(outcome, start="predicted" if job.predicted else "init")
        # Refused from the predicted pose: the features are searched as for any pair. The prediction comes from
        # the edges so far, and one of them may be wrong; only a search of the pair's own can contradict it.
        # The screen is that search's first, cheap part: when the first pose it finds that makes the surfaces
        # coincide is the predicted one, the pair's own search and the edges agree on where it lies, and the
        # refusal there stands (the full search found that same pose again on each such bunny pair, 2-4x the
        # cost); any other pose, or none, goes on as for any pair.
        found = _screen(job) if job.predicted and job.screen and outcome.kind in _HELD else None
        if found is not None and not found.refused and _agrees(job, found):
            reason = (
                f"{outcome.skipped}, at the predicted pose; the pair's own search lands there too (the screen's "
                f"first pose that makes the surfaces coincide is within {found.tau:.4g} of it, RMS)"
            )
            return replace(outcome, skipped=reason, seconds=time.perf_counter() - started)
        found = _register_edge(job, None, started, found)
        if found.edge is None:
            where = "the predicted pose" if job.predicted else "the initial poses"
            found = replace(found, skipped=f"{found.skipped} (and from {where}: {outcome.skipped})")
        return found
    return _register_edge(job, None, started)


# A pair refused at the pose its ICP from the prediction held (not one it left, nor an error of the pipeline).
_HELD = ("low_overlap", "unverified", "residual_spread")


def _screen(job: EdgeJob) -> Any:
    from .screen import SCREEN_SHARE, screen_pair

    limit = SCREEN_SHARE * job.min_overlap
    return screen_pair(job.source_scan, job.target_scan, job.matches, job.options, limit, settle=job.predicted)


def _agrees(job: EdgeJob, found: Any) -> bool:
    """Whether the screen's supporting pose (settled on the grids) moves the source's points from where the
    predicted pose puts them by at most the screen's own correspondence distance (RMS): the same pose at the
    screen's scale (on the bunny's pairs refused at their prediction: 0.7-3.2 mm, tau 5.4 mm; a pose of
    another basin is a turn of tens of degrees)."""
    return found.pose is not None and _stays(job.source_points, job.init, found.pose, found.tau)  # type: ignore[arg-type]


def _register_edge(job: EdgeJob, init: np.ndarray | None, started: float, screened: Any = None) -> EdgeOutcome:
    from .pair import pair_registration

    def skipped(reason: str, kind: str) -> EdgeOutcome:
        return EdgeOutcome(job.source, job.target, None, reason, kind, time.perf_counter() - started)

    if init is None and job.screen:
        from .screen import SCREEN_SAMPLES, SCREEN_SHARE, SCREEN_SPREAD

        found = screened if screened is not None else _screen(job)  # screened: register_edge ran it already
        if found is not None and found.refused:
            return skipped(
                f"screened out: none of {found.looks} poses from {SCREEN_SAMPLES} RANSAC samples each on the feature "
                f"matches, either way round, makes the surfaces coincide (at most {SCREEN_SPREAD:g} of the distance "
                f"apart, over at least {SCREEN_SHARE:g} of --min-overlap {job.min_overlap:g}); the most overlapping "
                f"puts {found.best.overlap:.1%} of a grid near the other, {found.best.spread:.2f} apart",
                "screened",
            )
    try:
        # From the predicted pose, no turned rivals: the edges around the pair chose among them, and the pair
        # is kept only where its ICP stays at that pose (below).
        turned = init is None or not job.predicted
        result = pair_registration(
            job.source_scan, job.target_scan, job.source_points, job.target_points, job.options, init, job.matches,
            turned,
        )  # fmt: skip
    except InputError:
        raise
    except PointAlignError as exc:  # an alignment that failed (exit 1 of align): no edge
        return skipped(" ".join(str(exc).split()), exc.kind)
    verdict = result.verification.verdict if result.verification is not None else None
    if verdict not in (None, "confident"):
        reasons = "; ".join(result.verification.reasons)  # type: ignore[union-attr]
        return skipped(f"unverified registration ({verdict}): {reasons}", "unverified")
    icp = result.icp
    if icp is None:
        return skipped("no ICP result", "no_icp")
    if not icp.fitness >= job.min_overlap:
        return skipped(
            f"overlap {icp.fitness:.3f} (ICP fitness) below --min-overlap {job.min_overlap:g}", "low_overlap"
        )
    if icp.rmse > SPREAD * icp.max_distance:
        return skipped(
            f"residuals spread over the whole ICP distance (rmse {icp.rmse:.4g} is {icp.rmse / icp.max_distance:.2f} "
            f"of {icp.max_distance:.4g}, above {SPREAD:g}): the surfaces do not coincide",
            "residual_spread",
        )
    left = job.predicted and init is not None
    if left and not _stays(job.source_points, init, result.transform.matrix, icp.max_distance):  # type: ignore[arg-type]
        return skipped(
            f"its ICP left the predicted pose (by more than its distance {icp.max_distance:.4g}, RMS)",
            "left_prediction",
        )
    matrix = result.transform.matrix
    source = job.source_points
    edge = Edge(
        source=job.source,
        target=job.target,
        transform=matrix,
        information=np.zeros((6, 6)),  # at the pose the edge keeps, below: the last ICP's, or this one
        fitness=icp.fitness,
        rmse=icp.rmse,
        max_distance=icp.max_distance,
        source_mean=source.mean(axis=0),
        source_covariance=np.cov(source.T, bias=True),
    )
    shared = getattr(job.target_scan, "shared", None)  # the target's normals, computed once for its edges
    edge = polish_edge(edge, source, job.target_points, shared)  # mutually nearest pairs: no pull from the edges
    if not (edge.last_icp or {}).get("kept"):  # it kept the pipeline's pose (the last ICP computed its own)
        edge = replace(edge, information=information_matrix(source, job.target_points, matrix, icp.max_distance))
    return EdgeOutcome(job.source, job.target, edge, None, None, time.perf_counter() - started)


def _stays(points: np.ndarray, start: np.ndarray, end: np.ndarray, distance: float) -> bool:
    """Whether ``end`` moves the points (a strided sample) from where ``start`` puts them by at most
    ``distance`` RMS: the ICP settled at the pose it started from."""
    sample = points[:: max(1, points.shape[0] // 4000)]
    difference = end @ np.linalg.inv(start)
    moved = (sample @ start[:3, :3].T + start[:3, 3]) @ (difference[:3, :3] - np.eye(3)).T + difference[:3, 3]
    return bool(np.sqrt(np.mean(np.sum(moved**2, axis=1))) <= distance)
