"""The screen of ``register`` (pipeline/many_scans/edges/screen.py) against the full search, on every pair of the
bunny's ten scans and the dragon's five (../shared/realdata): each pair's screen verdict (refused or not,
in the pair's order and the other), its best look and its time, and what the full two-cloud pipeline (no
screen) makes of it, edge or not, and its time, in the same run.

A false rejection is a pair the full search makes an edge of and the screen refuses, in either order (the
full search runs in one: the later scan onto the earlier). ``--full ROWS.json`` reuses an earlier run's
full searches of the pairs with no edge (10-160 s each; they do not depend on the screen); the edges'
full searches are run again, so that a refused pair's time and a good edge's are of the same run.

    python benchmarks/bench_register_screen.py [--sets bunny,dragon] [--json OUT] [--full ROWS.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from itertools import combinations

import numpy as np
from common import REPO

sys.path.insert(0, str(REPO / "src"))
from pointalign.io.clouds.formats import read_cloud
from pointalign.pipeline.many_scans.edges.edge import DEFAULT_MIN_OVERLAP, EdgeJob, register_edge
from pointalign.pipeline.many_scans.edges.pair import pair_options, prepare_scans, shared_features
from pointalign.pipeline.many_scans.edges.screen import SCREEN_SHARE, screen_pair
from pointalign.pipeline.many_scans.register import serial_runner
from pointalign.pipeline.options import AlignOptions

REALDATA = REPO.parent / "shared" / "realdata"
SETS = {
    "bunny": sorted((REALDATA / "stanford_bunny_scans").glob("*.ply")),
    "dragon": sorted((REALDATA / "dragon_stand").glob("dragonStandRight_*.ply"), key=lambda p: int(p.stem[17:])),
}


def _screen(source, target, matches, options) -> tuple[dict, float]:
    started = time.perf_counter()
    found = screen_pair(source, target, matches, options, SCREEN_SHARE * DEFAULT_MIN_OVERLAP)
    seconds = time.perf_counter() - started
    if found is None:
        return {"refused": False, "overlap": None, "spread": None, "looks": 0}, seconds
    return {"refused": found.refused, "overlap": found.best.overlap, "spread": found.best.spread,
            "looks": found.looks}, seconds  # fmt: skip


def run_set(name: str, known: dict[tuple[str, str], dict]) -> list[dict]:
    paths = SETS[name]
    clouds = [read_cloud(str(p)).points for p in paths]
    options = AlignOptions(pairing="features")
    prepared, voxel = prepare_scans(clouds, 0, options, serial_runner)
    rows = []
    for i, j in combinations(range(len(paths)), 2):
        s, t = j, i  # the later scan onto the earlier, as register's pairs
        found = shared_features(prepared[s], prepared[t])
        matches = found[1] if found is not None else None
        pair = pair_options(options, voxel, prepared[t])
        job = EdgeJob(s, t, clouds[s], clouds[t], (paths[s].stem, paths[t].stem), pair, DEFAULT_MIN_OVERLAP,
                      prepared[s], prepared[t], None, matches, screen=False)  # fmt: skip
        screen, screen_s = _screen(prepared[s], prepared[t], matches, pair)  # what register decides on
        back = shared_features(prepared[t], prepared[s])  # the pair given the other way round
        reversed_screen, _ = _screen(prepared[t], prepared[s], back[1] if back else None, pair)
        row = {"set": name, "source": paths[s].stem, "target": paths[t].stem, "screen": screen,
               "screen_s": screen_s, "screen_reversed": reversed_screen}  # fmt: skip
        before = known.get((paths[s].stem, paths[t].stem))
        if before is not None and not before["full_edge"]:  # no edge: an earlier run's full search
            row.update({k: before[k] for k in ("full_edge", "full_kind", "full_fitness", "full_s")})
            row["full_reused"] = True
        else:
            full = register_edge(job)
            row.update({"full_edge": full.edge is not None, "full_kind": full.kind, "full_s": full.seconds,
                        "full_fitness": full.edge.fitness if full.edge is not None else None})  # fmt: skip
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def _median(values: list[float]) -> float | None:
    return float(np.median(values)) if values else None


def summary(rows: list[dict]) -> None:
    edges = [r for r in rows if r["full_edge"]]
    others = [r for r in rows if not r["full_edge"]]
    refused = [r for r in rows if r["screen"]["refused"]]
    false = [r for r in refused if r["full_edge"]]
    false_either = [r for r in edges if r["screen"]["refused"] or r["screen_reversed"]["refused"]]
    print(f"pairs {len(rows)}; full-search edges {len(edges)}; no edge {len(others)}")
    print(f"refused by the screen: {len(refused)} ({len(refused) - len(false)} of the {len(others)} with no edge); "
          f"false rejections {len(false)} (given in either order: {len(false_either)})")  # fmt: skip
    good = _median([r["screen_s"] + r["full_s"] for r in edges])  # an edge pays its screen, then its search
    cost = _median([r["screen_s"] for r in refused if not r["full_edge"]])
    print(f"good edge (screen + full search) median {good:.2f} s; refused pair (its screen) median "
          f"{cost if cost is not None else float('nan'):.2f} s, max "
          f"{max((r['screen_s'] for r in refused), default=float('nan')):.2f} s; ratio to a good edge "
          f"{(cost or float('nan')) / good:.2f}")  # fmt: skip
    kept = [r for r in others if not r["screen"]["refused"]]
    print(f"pairs with no edge that still pay the full search: {len(kept)}, median "
          f"{_median([r['full_s'] for r in kept]) or float('nan'):.1f} s")  # fmt: skip
    supported = [r["screen"]["spread"] for r in edges if r["screen"]["spread"] is not None]
    print(f"spread of the supporting look of the edges: max {max(supported, default=float('nan')):.3f}")
    for r in false:
        print("FALSE REJECTION", r)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", default="bunny,dragon")
    parser.add_argument("--json", help="write the rows here")
    parser.add_argument("--full", help="the rows of an earlier run: reuse the full searches of its non-edges")
    args = parser.parse_args()
    known = {}
    if args.full:
        with open(args.full, encoding="utf-8") as handle:
            known = {(r["source"], r["target"]): r for r in json.load(handle)}
    rows = [row for name in args.sets.split(",") for row in run_set(name, known)]
    if args.json:
        with open(args.json, "w", encoding="utf-8") as handle:
            json.dump(rows, handle, indent=1)
    summary(rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
