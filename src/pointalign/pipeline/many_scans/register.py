"""The ``register`` use case: many scans into one frame. Candidate pairs, each registered by the two-cloud
pipeline (``align`` with feature pairing) into an edge (edge.py), in rounds that the poses found so far
steer (schedule.py, prediction.py), bridging pairs while the scans are in groups, loop closures, a pose
graph over the edges, optional refinement; the result (result.py).

The edges are used in the order of the pairs, whatever ``runner`` runs them on.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from typing import Any

import numpy as np

from ..options import AlignOptions
from .edges.edge import DEFAULT_MIN_OVERLAP, EdgeJob, EdgeOutcome, register_edge
from .graph.fixed_scans import prior_edges
from .graph.pose_graph import solve
from .graph.refine import refine_poses
from .prediction import LOOP_CLOSURES, drop_predicted, loop_closures, predicted_pose
from .result import ManyResult, require_connected
from .scan_set import Scan

__all__ = ["ROUND", "ManyResult", "register_many", "require_connected", "serial_runner"]

ROUND = 6  # adaptive pair selection: edges registered between two looks at the poses found so far
Runner = Callable[[Callable[[Any], Any], list[Any]], Iterator[tuple[int, Any]]]


def serial_runner(function: Callable[[Any], Any], items: list[Any]) -> Iterator[tuple[int, Any]]:
    for i, item in enumerate(items):
        yield i, function(item)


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
    per_scan: int = LOOP_CLOSURES,
    predicted_starts: bool = True,
) -> ManyResult:
    """Register every candidate pair (``adaptive``: but those the poses found so far show apart); then
    (``adaptive``), while their edges leave the scans in groups, the pairs of ``more`` that would join two,
    most shared features first; then those of ``more`` that the poses show overlapping by at least
    ``min_overlap`` (at most ``per_scan`` loop closures a scan, the largest predicted overlaps first:
prediction.py's ``loop_closures``); solve the pose graph, optionally refine each scan on the others.

    ``predicted_starts``: a pair whose scans the edges so far connect (without initial poses) starts with
    ICP from the pose those edges give, verified as any pair, and goes through its features only when that
    is refused: its pose is known to within the edges' error, so the RANSAC search and the screen would only
    find it again."""
    from .edges.pair import order_by_shared_features, pair_options, prepare_scans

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

    def from_prediction(one: EdgeJob) -> EdgeJob:
        if not predicted_starts or one.init is not None:
            return one
        found = [o.edge for o in outcomes if o is not None and o.edge is not None]
        pose = predicted_pose(len(scans), one, found)
        return one if pose is None else replace(one, init=pose, predicted=True)

    def judge(i: int) -> bool:
        kept = bool(drop_predicted(scans, jobs, [i], outcomes))
        if not kept and progress is not None:
            progress(outcomes[i], scans[jobs[i].source], scans[jobs[i].target])  # type: ignore[arg-type]
        if kept:
            jobs[i] = from_prediction(jobs[i])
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
        from .edges.pair import shared_features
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
        pair_rule += f"; loop closures: at most {per_scan} a scan, the largest predicted overlap first"
        extra = [job(s, t) for s, t in more]
        found = [o.edge for o in outcomes if o is not None and o.edge is not None]
        chosen = loop_closures(len(scans), extra, found, min_overlap, per_scan)
        for start in range(0, len(chosen), ROUND):  # each round predicted by the edges of the rounds before
            register_batch([from_prediction(extra[i]) for i in chosen[start : start + ROUND]], "loop")
    done = [o for o in outcomes if o is not None]
    edges_done = time.perf_counter()
    edges = [o.edge for o in done if o.edge is not None]
    edges += prior_edges(scans, reference, edges)
    graph = solve(len(scans), edges, reference)
    refined: dict[int, dict[str, Any]] = {}
    if refine:
        graph, refined = refine_poses(scans, graph, edges, reference)
    finished = time.perf_counter()
    timing = {"edges": edges_done - started, "graph": finished - edges_done, "total": finished - started}
    timing["features"] = features_done - started  # part of "edges": every scan's grid, normals and FPFH
    return ManyResult(scans, reference, pair_rule, done, edges, graph, refined, timing, len(jobs), voxel, bridging)
