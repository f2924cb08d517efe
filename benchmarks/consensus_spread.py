"""How spread out is a feature consensus? Distinct coarse cells holding its inliers, right poses beside wrong ones.

The question (issue #26 item 3): a refused negative's RANSAC consensus passes the a-contrario test (tens of inliers
where a few are needed) yet its inliers sit in a few feature neighbourhoods; could a consensus that occupies few
cells stop the search (skip the correspondence graph, the fallbacks' fine ICP) without losing a solved pair? For
every consensus the registration forms (RANSAC's searches, the challenger's, the correspondence graph's poses) this
counts the distinct cells of a grid of 5 voxels (the FPFH radius: matches inside one share their descriptors'
support) holding the source ends of its inliers, and labels each pose the verification judged by its rotation
error against the truth. The pipeline is not changed: the CLI's ``main`` runs in-process with defaults
(``align S T --json -q``) and its functions are wrapped from outside.

    python benchmarks/consensus_spread.py real|controls|crops [--part K/N] [--out FILE.jsonl]

``crops``: ``benchmarks/overlap_crops.py --directions 1`` (80 crops, 10-30 %). One JSON line per case (appended;
cases already in ``--out`` are skipped, so parts can run side by side and resume), then the summary of the file.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from common import REPO

sys.path.insert(0, str(REPO))
CELL_VOXELS = 5.0  # the FPFH radius, in voxels (pipeline/clouds/global_registration.py)
RIGHT_DEG = 5.0  # a pose within this of the truth is right (benchmarks/registration_cases.WRONG_DEG)

_spread: dict[int, dict] = {}  # id(inliers) -> the consensus's counts
_log: list[dict] = []
_truth: list[np.ndarray | None] = [None]


def cells(points: np.ndarray, size: float) -> int:
    return int(_per_cell(points, size).size)


def effective_cells(points: np.ndarray, size: float) -> float:
    """exp of the entropy of the inliers' share per cell: the cells' count when they hold equal shares, fewer
    when most inliers sit in a few."""
    counts = _per_cell(points, size)
    if counts.size == 0:
        return 0.0
    share = counts / counts.sum()
    return float(np.exp(-(share * np.log(share)).sum()))


def _per_cell(points: np.ndarray, size: float) -> np.ndarray:
    if points.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    return np.unique(np.floor(points / size).astype(np.int64), axis=0, return_counts=True)[1]


def cells_needed(source: np.ndarray, target: np.ndarray, tau: float, size: float, hypotheses: int) -> int | None:
    """The fewest cells RANSAC's a-contrario test (core/robust/ransac.py) would accept with the cells as its
    independent units: the cells holding matches as the trials, a cell's chance the chance that one of its matches
    is an inlier (the matches' own chance from the target's box), the search's scored hypotheses."""
    from pointalign.core.estimators.conditioning import minimal_pairs
    from pointalign.core.robust.ransac import chance_inlier_probability, smallest_significant

    p = chance_inlier_probability(target, tau)
    per = _per_cell(source, size)
    cell_chance = float(np.mean(1.0 - (1.0 - p) ** per))
    return smallest_significant(per.size, minimal_pairs("rigid", source.shape[1]), hypotheses, cell_chance)


def _record(
    kind: str, source: np.ndarray, target: np.ndarray, inliers: np.ndarray, tau: float, hypotheses: int | None = None
) -> None:
    size = CELL_VOXELS * tau / 1.5  # tau: 1.5 voxels by default
    needed = None if hypotheses is None else cells_needed(source, target, tau, size, hypotheses)
    _spread[id(inliers)] = {
        "cells_needed": needed,
        "kind": kind,
        "inliers": int(inliers.sum()),
        "matches": int(inliers.size),
        "cells": cells(source[inliers], size),
        "effective_cells": effective_cells(source[inliers], size),
        "cells_10_voxels": cells(source[inliers], 2.0 * size),
        "target_cells": cells(target[inliers], size),
        "cells_with_matches": cells(source, size),
    }


def _degrees(transform) -> float | None:  # type: ignore[no-untyped-def]
    from pointalign.core.geometry.transform import Transform, rotation_difference_deg

    if _truth[0] is None or transform is None:
        return None
    return rotation_difference_deg(transform, Transform.from_matrix(_truth[0]))  # rotations: frame-independent


def _wrap() -> None:
    import pointalign.core.robust.correspondence_graph as graph
    import pointalign.pipeline.clouds.challenger as challenger
    import pointalign.pipeline.clouds.global_registration as search
    import pointalign.pipeline.clouds.registration as registration

    ransac, hypotheses = search.ransac_on_matches, graph.graph_hypotheses
    found_by, verified = registration.global_registration, registration._Tries.verified

    def ransac_on_matches(source, target, tau, options, budget, seed):  # type: ignore[no-untyped-def]
        result = ransac(source, target, tau, options, budget, seed)
        _record("ransac", source, target, result.inliers, tau, result.hypotheses)
        return result

    def graph_hypotheses(source, target, threshold, **kw):  # type: ignore[no-untyped-def]
        found, seeds = hypotheses(source, target, threshold, **kw)
        for h in found:
            _record("graph", source, target, h.inliers, threshold)
        return found, seeds

    def global_registration(*args, **kw):  # type: ignore[no-untyped-def]
        found = found_by(*args, **kw)
        _log.append(
            {
                "event": "best",
                "spread": _spread.get(id(found.ransac.inliers)),
                "coarse": found.coarse.fitness,
                "deg": _degrees(found.coarse.transform),
            }
        )
        return found

    def tries_verified(self, alternative, coarse, rival, apart, consensus=None):  # type: ignore[no-untyped-def]
        made = verified(self, alternative, coarse, rival, apart, consensus)
        _log.append(
            {
                "event": "verified",
                "spread": None if alternative is None else _spread.get(id(alternative.inliers)),
                "coarse": coarse.fitness,
                "deg": _degrees(made.transform),
                "confident": made.verification.confident,
            }
        )
        return made

    search.ransac_on_matches = challenger.ransac_on_matches = ransac_on_matches
    graph.graph_hypotheses = graph_hypotheses
    registration.global_registration = global_registration
    registration._Tries.verified = tries_verified


def _run(source: Path, target: Path, truth: np.ndarray | None) -> tuple[int, dict | None, float, list[dict]]:
    from pointalign.cli.main import main

    _spread.clear()
    _log.clear()
    _truth[0] = truth
    out, code, begin = io.StringIO(), 0, time.process_time()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        try:
            main(["align", str(source), str(target), "--json", "-q"])
        except SystemExit as exc:
            code = int(exc.code or 0)
    try:
        document = json.loads(out.getvalue())
    except json.JSONDecodeError:
        document = None
    return code, document, time.process_time() - begin, list(_log)


def _jobs(what: str, folder: Path) -> list[tuple[str, object]]:
    import overlap_crops
    import registration_cases

    if what == "real":
        return [(c.name, c) for c in registration_cases.real_cases()]
    if what == "controls":
        return [(c.name, c) for c in registration_cases.control_cases(folder)]
    return [(c.name, c) for pair in overlap_crops.pairs() for c in overlap_crops.crops(pair, overlap_crops.OVERLAPS, 1)]


def summary(path: Path) -> None:
    """Cells of every pose's consensus: right poses (within RIGHT_DEG of the truth) against wrong ones (beyond it,
    or any pose of a control without a right pose): the best pose by the run's exit code, a verified fallback or
    candidate by its verification."""
    rows: dict[str, list[int]] = {}
    for line in path.read_text().splitlines():
        case = json.loads(line)
        for event in case["log"]:
            spread = event["spread"]
            if spread is None:
                continue
            right = event["deg"] is not None and event["deg"] <= RIGHT_DEG  # no truth (a negative): wrong
            if event["event"] == "best":  # a fallback or candidate may have answered in its place
                verdict = f"exit {case['code']}"
            else:
                verdict = "confident" if event["confident"] else "refuted"
            key = f"{'right' if right else 'wrong'} {event['event']} pose, {verdict}"
            rows.setdefault(key, []).append(spread["cells"])
    print("| poses | count | cells holding the consensus's inliers (min / median / max) |")
    print("|---|---|---|")
    for key, values in sorted(rows.items()):
        print(f"| {key} | {len(values)} | {min(values)} / {np.median(values):.0f} / {max(values)} |")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=("real", "controls", "crops"))
    parser.add_argument("--part", default="1/1", help="K/N: every N-th case from the K-th")
    parser.add_argument("--out", type=Path, default=Path("consensus_spread.jsonl"))
    args = parser.parse_args()
    k, n = (int(x) for x in args.part.split("/"))
    _wrap()
    done = {json.loads(x)["case"] for x in args.out.read_text().splitlines()} if args.out.exists() else set()
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        for name, case in _jobs(args.what, folder)[k - 1 :: n]:
            if name in done:
                continue
            if args.what == "crops":
                source, target = case.write(folder)  # type: ignore[attr-defined]
            else:
                source, target = case.source, case.target  # type: ignore[attr-defined]
            code, document, cpu, log = _run(source, target, case.truth)  # type: ignore[attr-defined]
            line = {"case": name, "what": args.what, "code": code, "cpu": cpu, "log": log}
            if args.what == "crops":
                import overlap_crops

                line["outcome"] = overlap_crops.judge(code, document, case)[0]  # type: ignore[arg-type]
            with args.out.open("a") as out:
                out.write(json.dumps(line) + "\n")
            print(name, code, line.get("outcome", ""), f"{cpu:.1f} s", flush=True)
    summary(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
