"""The screen of ``register`` (pipeline/many_scans/screen.py) against the full search, on every pair of the
bunny's ten scans and the dragon's five (../shared/realdata): each pair's screened overlap and time, and
what the full two-cloud pipeline (no screen) makes of it, edge or not, and its time.

A false rejection is a pair the full search makes an edge of and the screen refuses, in either order (the
full search runs in one: the later scan onto the earlier).

    python benchmarks/bench_register_screen.py [--sets bunny,dragon] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from itertools import combinations

from common import REPO

sys.path.insert(0, str(REPO / "src"))
from pointalign.io.clouds.formats import read_cloud
from pointalign.pipeline.many_scans.edge import DEFAULT_MIN_OVERLAP, EdgeJob, register_edge
from pointalign.pipeline.many_scans.pair import pair_options, prepare_scans, shared_features
from pointalign.pipeline.many_scans.register import serial_runner
from pointalign.pipeline.many_scans.screen import SCREEN_SHARE, screen_pair, screened_overlap
from pointalign.pipeline.options import AlignOptions

REALDATA = REPO.parent / "shared" / "realdata"
SETS = {
    "bunny": sorted((REALDATA / "stanford_bunny_scans").glob("*.ply")),
    "dragon": sorted((REALDATA / "dragon_stand").glob("dragonStandRight_*.ply"), key=lambda p: int(p.stem[17:])),
}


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
        started = time.perf_counter()
        limit = SCREEN_SHARE * DEFAULT_MIN_OVERLAP
        decided = screen_pair(prepared[s], prepared[t], matches, pair, limit)  # what register decides on
        screen_s = time.perf_counter() - started
        overlap = screened_overlap(prepared[s], prepared[t], matches, pair, limit)
        back = shared_features(prepared[t], prepared[s])  # the other way round (the pair given in the other order)
        reversed_overlap = screened_overlap(prepared[t], prepared[s], back[1] if back else None, pair, limit)
        row = {"set": name, "source": paths[s].stem, "target": paths[t].stem, "screened_overlap": overlap,
               "screen_s": screen_s, "screened_reversed": reversed_overlap, "screened_pair": decided}  # fmt: skip
        before = known.get((paths[s].stem, paths[t].stem))
        if before is not None:  # the full search of an earlier run (it does not depend on the screen)
            row.update({k: before[k] for k in ("full_edge", "full_kind", "full_fitness", "full_s")})
        else:
            full = register_edge(job)
            row.update({"full_edge": full.edge is not None, "full_kind": full.kind, "full_s": full.seconds,
                        "full_fitness": full.edge.fitness if full.edge is not None else None})  # fmt: skip
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def summary(rows: list[dict]) -> None:
    limit = SCREEN_SHARE * DEFAULT_MIN_OVERLAP
    refuse = [r for r in rows if r["screened_pair"] is not None and r["screened_pair"] < limit]
    one_way = [r for r in rows if min(r["screened_overlap"], r["screened_reversed"]) < limit]
    print(f"one order only (either): screened out {len(one_way)}, false {sum(r['full_edge'] for r in one_way)}")
    edges = [r for r in rows if r["full_edge"]]
    false = [r for r in refuse if r["full_edge"]]
    good = sorted(r["full_s"] for r in edges)
    print(f"pairs {len(rows)}; full-search edges {len(edges)}; screened out {len(refuse)}; false {len(false)}")
    if good:
        print(f"good edge (full search) median {good[len(good) // 2]:.2f} s")
    if refuse:
        print(f"screened out: screen median {sorted(r['screen_s'] for r in refuse)[len(refuse) // 2]:.3f} s, "
              f"their full search median {sorted(r['full_s'] for r in refuse)[len(refuse) // 2]:.2f} s")  # fmt: skip
    for r in false:
        print("FALSE REJECTION", r)
    lowest = min((r["screened_pair"] for r in edges), default=None)
    print(f"lowest screened overlap of a full-search edge: {lowest}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", default="bunny,dragon")
    parser.add_argument("--json", help="write the rows here")
    parser.add_argument("--full", help="the rows of an earlier run: reuse their full searches")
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
