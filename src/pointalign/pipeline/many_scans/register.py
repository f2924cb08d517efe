"""The ``register`` use case: many scans into one frame. Candidate pairs, each registered by the two-cloud
pipeline (``align`` with feature pairing) into an edge, a pose graph over the edges, optional refinement.

``register_edge`` is a plain function of plain values, so an edge gives the same bytes whether it runs in
this process, in a pool of processes or on a Dask worker; the edges are used in the order of the pairs.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ...errors import InputError, NoConsensusError, PointAlignError
from ..options import AlignOptions
from .edge_icp import polish_edge
from .information import information_matrix
from .pose_graph import Edge, Graph, solve
from .refine import refine_poses
from .scan_set import Scan

SCHEMA = "pointalign.register/1"
ROUND = 6  # adaptive pair selection: edges registered between two looks at the poses found so far
# Predicted overlap: the source points within 1.5 ICP distances of the target under the poses found so
# far. It over-estimates the ICP fitness a registration would reach (the bunny's right pairs: by 0.01-0.05),
# so a pair predicted below PREDICTED_SHARE of --min-overlap would fail it; the margin is for the poses'
# own error.
PREDICTION_DISTANCES = 1.5
PREDICTED_SHARE = 0.8
_PREDICTION_POINTS = 4000
DEFAULT_MIN_OVERLAP = 0.25
# Residuals of surfaces that coincide sit near the scanner's noise; of surfaces that only touch, they spread
# over the whole correspondence distance d (uniformly: rmse d/sqrt(3) = 0.58 d). An edge's rmse above this
# fraction of its final ICP distance is no edge (on the bunny: right pairs 0.22-0.42, wrong ones 0.53-0.57).
SPREAD = 0.5  # an edge's ICP fitness (source points within the ICP distance) below this: no edge
Runner = Callable[[Callable[[Any], Any], list[Any]], Iterator[tuple[int, Any]]]


class DisconnectedError(NoConsensusError):
    """Some scans are reached by no verified edge (exit 1 unless --allow-disconnected)."""

    kind = "disconnected"


@dataclass(frozen=True)
class EdgeJob:
    source: int
    target: int
    source_points: np.ndarray
    target_points: np.ndarray
    names: tuple[str, str]
    options: AlignOptions
    min_overlap: float
    source_scan: Any = None  # pipeline/many_scans/scan_features.py's ScanFeatures: computed once per scan
    target_scan: Any = None
    init: np.ndarray | None = None  # the source's pose in the target's frame from the initial poses
    matches: Any = None  # the scans' FPFH descriptor matches, when the pair order computed them
    screen: bool = True  # a cheap look for any overlapping pose first (pipeline/many_scans/screen.py)


@dataclass(frozen=True)
class EdgeOutcome:
    source: int
    target: int
    edge: Edge | None
    skipped: str | None  # why the pair is no edge
    kind: str | None  # the error kind, or "low_overlap" / "unverified"
    seconds: float
    start: str = "features"  # how the edge was found: "features", or "init" (ICP from the initial poses)
    stage: str = "candidate"  # why the pair was registered: "candidate", "bridge" (joins two groups), "loop"


def register_edge(job: EdgeJob) -> EdgeOutcome:
    """Register one pair; an exit-1 failure of the two-cloud pipeline (degenerate, no consensus, ambiguous,
    unverified) or too little overlap is a skipped pair with its reason, never an exception. With initial
    poses, ICP from them first (``--pairing nearest --init``, verified the same way); a pair they do not
    register goes through the features, so a wrong initial pose does not make a wrong edge."""
    started = time.perf_counter()
    if job.init is not None:
        outcome = _register_edge(job, job.init, started)
        if outcome.edge is not None:
            return replace(outcome, start="init")
        found = _register_edge(job, None, started)
        if found.edge is None:
            found = replace(found, skipped=f"{found.skipped} (and from the initial poses: {outcome.skipped})")
        return found
    return _register_edge(job, None, started)


def _register_edge(job: EdgeJob, init: np.ndarray | None, started: float) -> EdgeOutcome:
    from .pair import pair_registration

    def skipped(reason: str, kind: str) -> EdgeOutcome:
        return EdgeOutcome(job.source, job.target, None, reason, kind, time.perf_counter() - started)

    if init is None and job.screen:
        from .screen import SCREEN_SAMPLES, SCREEN_SHARE, screen_pair

        limit = SCREEN_SHARE * job.min_overlap
        overlap = screen_pair(job.source_scan, job.target_scan, job.matches, job.options, limit)
        if overlap is not None and overlap < limit:
            return skipped(
                f"screened out: the best of {SCREEN_SAMPLES} RANSAC samples on the feature matches, either way "
                f"round, puts {overlap:.1%} of a grid near the other (below {SCREEN_SHARE:g} of --min-overlap "
                f"{job.min_overlap:g}): no pose makes the scans overlap",
                "screened",
            )
    try:
        result = pair_registration(
            job.source_scan, job.target_scan, job.source_points, job.target_points, job.options, init, job.matches
        )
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
    matrix = result.transform.matrix
    source = job.source_points
    edge = Edge(
        source=job.source,
        target=job.target,
        transform=matrix,
        information=information_matrix(source, job.target_points, matrix, icp.max_distance),
        fitness=icp.fitness,
        rmse=icp.rmse,
        max_distance=icp.max_distance,
        source_mean=source.mean(axis=0),
        source_covariance=np.cov(source.T, bias=True),
    )
    edge = polish_edge(edge, source, job.target_points)  # mutually nearest pairs: no pull from the edges
    return EdgeOutcome(job.source, job.target, edge, None, None, time.perf_counter() - started)


def _predicted_overlap(count: int, job: EdgeJob, edges: list[Edge]) -> float | None:
    """The share of the pair's source points within ``PREDICTION_DISTANCES`` ICP distances of its target
    under the poses the edges found so far give (along their most reliable spanning tree); None when
    those edges do not connect the two scans."""
    from scipy.spatial import cKDTree

    from .pose_graph import spanning_tree, tree_poses

    if not edges:
        return None
    distance = PREDICTION_DISTANCES * float(np.median([e.max_distance for e in edges]))
    tree = spanning_tree(count, edges, job.target, set(range(len(edges))))
    poses = tree_poses(edges, tree, job.target)  # T_target_scan
    if job.source not in poses:
        return None
    source = job.source_points[:: max(1, job.source_points.shape[0] // _PREDICTION_POINTS)]
    pose = poses[job.source]
    near, _ = cKDTree(job.target_points).query(
        source @ pose[:3, :3].T + pose[:3, 3], k=1, distance_upper_bound=distance
    )
    return float(np.isfinite(near).mean())


def _drop_predicted(
    scans: list[Scan], jobs: list[EdgeJob], batch: list[int], outcomes: list[EdgeOutcome | None]
) -> list[int]:
    """The batch without the pairs whose scans the edges found so far connect and whose predicted overlap
    under those poses is below ``PREDICTED_SHARE`` of --min-overlap; those get a skipped outcome saying so."""
    edges = [o.edge for o in outcomes if o is not None and o.edge is not None]
    kept = []
    for i in batch:
        job = jobs[i]
        overlap = _predicted_overlap(len(scans), job, edges)
        if overlap is None or overlap >= PREDICTED_SHARE * job.min_overlap:
            kept.append(i)
            continue
        outcomes[i] = EdgeOutcome(
            job.source,
            job.target,
            None,
            f"not registered: the poses found so far put {overlap:.1%} of it near the target "
            f"(below {PREDICTED_SHARE:g} of --min-overlap {job.min_overlap:g})",
            "no_predicted_overlap",
            0.0,
        )
    return kept


def serial_runner(function: Callable[[Any], Any], items: list[Any]) -> Iterator[tuple[int, Any]]:
    for i, item in enumerate(items):
        yield i, function(item)


@dataclass(frozen=True)
class ManyResult:
    scans: list[Scan]
    reference: int
    pair_rule: str
    outcomes: list[EdgeOutcome]  # in the order of the candidate pairs
    edges: list[Edge]  # the outcomes' edges, in that order (plus priors of fixed scans at the end)
    graph: Graph
    refined: dict[int, dict[str, Any]] = field(default_factory=dict)
    timing: dict[str, float] = field(default_factory=dict)
    planned: int = 0  # outcomes of the candidate pairs; those after them are pairs the poses suggested
    voxel: float | None = None  # the pairs' registration voxel (pipeline/many_scans/scan_features.py)
    bridging: int = 0  # outcomes after the candidates': pairs tried to join groups of scans not connected

    @property
    def poses(self) -> dict[int, np.ndarray]:
        return self.graph.poses

    @property
    def disconnected(self) -> list[Scan]:
        return [s for s in self.scans if s.index not in self.graph.poses]


def _prior_edges(scans: list[Scan], reference: int, edges: list[Edge]) -> list[Edge]:
    """A fixed scan is tied to the reference by its given relative pose, with an information a million
    times the largest edge's: the optimisation holds it (its deviation is reported as a residual)."""
    fixed = [s for s in scans if s.fixed and s.index != reference]
    if not fixed:
        return []
    scale = max([float(np.trace(e.information)) for e in edges] + [1.0]) * 1e6
    base = scans[reference].init
    assert base is not None
    out = []
    for scan in fixed:
        assert scan.init is not None
        relative = np.linalg.inv(base.matrix) @ scan.init.matrix
        points = scan.cloud.points
        out.append(
            Edge(
                scan.index,
                reference,
                relative,
                np.eye(6) * scale / 6.0,
                1.0,
                0.0,
                max([e.max_distance for e in edges] + [1e-9]),
                points.mean(axis=0),
                np.cov(points.T, bias=True),
            )
        )
    return out


def register_many(
    scans: list[Scan],
    pairs: list[tuple[int, int]],
    pair_rule: str,
    options: AlignOptions,
    *,
    reference: int = 0,
    min_overlap: float = DEFAULT_MIN_OVERLAP,
    refine: bool = False,
    runner: Runner = serial_runner,
    progress: Callable[[EdgeOutcome, Scan, Scan], None] | None = None,
    adaptive: bool = False,
    more: list[tuple[int, int]] | None = None,
) -> ManyResult:
    """Register every candidate pair (``adaptive``: but those the poses found so far show apart); then
    (``adaptive``), while their edges leave the scans in groups, the pairs of ``more`` that would join two,
    most shared features first; then those of ``more`` that the poses show overlapping by at least
    ``min_overlap``; solve the pose graph, optionally refine each scan on the others."""
    from .pair import order_by_shared_features, pair_options, prepare_scans

    started = time.perf_counter()
    # Each scan's frame, grid, normals and features once, at one voxel for every pair.
    prepared, voxel = prepare_scans([s.cloud.points for s in scans], reference, options, runner)
    features_done = time.perf_counter()
    matches: dict[tuple[int, int], Any] = {}
    if adaptive:  # the pairs most likely to overlap first: their edges' poses rule out the others
        pairs, matches = order_by_shared_features(pairs, prepared)
        pair_rule += "; registered in the order of their shared FPFH features (mutual matches), most first"
    if adaptive and more:
        pair_rule += "; while they leave groups of scans apart, the other pairs that would join two, most shared first"

    def job(s: int, t: int) -> EdgeJob:
        init = None
        if scans[s].init is not None and scans[t].init is not None:  # the source in the target's frame
            init = np.linalg.inv(scans[t].init.matrix) @ scans[s].init.matrix  # type: ignore[union-attr]
        points = scans[s].cloud.points, scans[t].cloud.points
        names = scans[s].name, scans[t].name
        pair = pair_options(options, voxel, prepared[t])
        return EdgeJob(s, t, *points, names, pair, min_overlap, prepared[s], prepared[t], init, matches.get((s, t)))

    jobs = [job(s, t) for s, t in pairs]
    outcomes: list[EdgeOutcome | None] = [None] * len(jobs)
    # Adaptive (auto): rounds of a fixed size (not the worker count: the same rounds whatever the
    # parallelism), chosen from the edges of the rounds before (pipeline/many_scans/schedule.py); a pair
    # whose scans the edges so far already connect is dropped when their poses show it does not overlap.
    from .schedule import adaptive_rounds

    def judge(i: int) -> bool:
        kept = bool(_drop_predicted(scans, jobs, [i], outcomes))
        if not kept and progress is not None:
            progress(outcomes[i], scans[jobs[i].source], scans[jobs[i].target])  # type: ignore[arg-type]
        return kept

    rounds = adaptive_rounds(len(scans), jobs, outcomes, ROUND, judge) if adaptive else iter([list(range(len(jobs)))])
    for batch in rounds:
        for k, outcome in runner(register_edge, [jobs[i] for i in batch]):
            outcomes[batch[k]] = outcome
            if progress is not None:
                progress(outcome, scans[outcome.source], scans[outcome.target])

    def register_batch(batch: list[EdgeJob], stage: str) -> None:
        results: list[EdgeOutcome | None] = [None] * len(batch)
        for k, outcome in runner(register_edge, batch):
            results[k] = outcome = replace(outcome, stage=stage)
            if progress is not None:
                progress(outcome, scans[outcome.source], scans[outcome.target])
        outcomes.extend(results)  # in the batch's order, whatever order they finished in

    bridging = 0
    if adaptive and more:  # the candidates left groups apart: the untried pairs that would join them
        from .pair import shared_features
        from .schedule import bridging_round

        untried = list(more)
        scores: dict[tuple[int, int], float] = {}

        def score(pair: tuple[int, int]) -> float:
            if pair not in scores:
                found = shared_features(prepared[pair[0]], prepared[pair[1]])
                scores[pair] = found[0] if found is not None else 0.0
                if found is not None:
                    matches[pair] = found[1]
            return scores[pair]

        while chosen_bridges := bridging_round(len(scans), outcomes, untried, score, ROUND):
            register_batch([job(s, t) for s, t in chosen_bridges], "bridge")
            bridging += len(chosen_bridges)
            untried = [p for p in untried if p not in chosen_bridges]
        more = untried
    if more:  # past the budget: the pairs the poses found so far show overlapping (loop closures)
        extra = [job(s, t) for s, t in more]
        found = [o.edge for o in outcomes if o is not None and o.edge is not None]
        predicted = [_predicted_overlap(len(scans), job, found) for job in extra]
        chosen = sorted(
            (i for i, v in enumerate(predicted) if v is not None and v >= min_overlap), key=lambda i: (-predicted[i], i)
        )
        for start in range(0, len(chosen), ROUND):
            register_batch([extra[i] for i in chosen[start : start + ROUND]], "loop")
    done = [o for o in outcomes if o is not None]
    edges_done = time.perf_counter()
    edges = [o.edge for o in done if o.edge is not None]
    edges += _prior_edges(scans, reference, edges)
    graph = solve(len(scans), edges, reference)
    refined: dict[int, dict[str, Any]] = {}
    if refine:
        graph, refined = refine_poses(scans, graph, edges, reference)
    finished = time.perf_counter()
    timing = {"edges": edges_done - started, "graph": finished - edges_done, "total": finished - started}
    timing["features"] = features_done - started  # part of "edges": every scan's grid, normals and FPFH
    return ManyResult(scans, reference, pair_rule, done, edges, graph, refined, timing, len(jobs), voxel, bridging)


def require_connected(result: ManyResult, allow: bool) -> None:
    missing = result.disconnected
    if missing and not allow:
        names = ", ".join(s.name for s in missing)
        raise DisconnectedError(
            f"{len(missing)} of {len(result.scans)} scans are reached by no verified edge from "
            f"{result.scans[result.reference].name}: {names} (see the skipped pairs; --allow-disconnected "
            "lists them without a pose)"
        )
