"""``pointalign register`` on N scans cut out of one real cloud (benchmarks/scan_generator.py: the small_gicp
LiDAR pair merged, each scan seen from its own viewpoint by hidden-point removal, 1 cm of noise, a frame of
its own, known poses), given shuffled; for each N asked for. ``--scene loop`` (the default): N viewpoints
round one loop (the overlapping pairs grow as N^2); ``--scene walk``: viewpoints 2 m apart on a straight
walk through a row of tiles of the scene (each scan overlaps a bounded number of others; at N = 24 some
tiles were confused by half-turned edges: docs/register.md, "Many scans"); ``--scene tour``: a straight walk
through two different real scenes in a row (the small_gicp neighbourhood, then the libpointmatcher car park;
nothing appears twice, so nothing can be confused), the step shrinking from 2 m to fit N.

Reports per N: connected?, the worst pose error against the truth (degrees, and % of the scan's extent), the
time of the whole ``register`` process, the pairs tried (registered, edge or not), the edges kept, the
pairs ruled out by the poses and by the screen, and the seconds per pair tried: a time that grows with the
pairs tried, not with N^2, keeps that last figure flat. ``register``'s progress lines go to
``progress.log`` beside the scans (how far a run that is stopped got).

    python benchmarks/bench_register_many.py [-n 25 50 100] [--scene walk|loop|tour] [--radius 10] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import tempfile
import time
from pathlib import Path

from common import pointalign_command
from scan_generator import cut_scans, cut_tour, cut_walk, pose_errors, scene, shuffled, tour_scene, write_scans


def run(n: int, args: argparse.Namespace, points) -> dict:
    folder = Path(args.keep or tempfile.mkdtemp(prefix="register_many_")) / f"n{n}"
    cut = {"walk": cut_walk, "loop": cut_scans, "tour": cut_tour}[args.scene]
    named = write_scans(shuffled(cut(points, n, args.radius, args.seed), args.seed), folder)
    sizes = [s.points.shape[0] for s in named.values()]
    what = f"{n} scans ({args.scene}) of {min(sizes)}-{max(sizes)} points, radius {args.radius} m"
    eyes = sorted((s.loop_index, s.eye[0]) for s in named.values())
    if args.scene == "tour" and n > 1:
        what += f", {eyes[1][1] - eyes[0][1]:.3f} m apart"
    print(f"{what}, in {folder}", flush=True)
    paths = [str(folder / f"{stem}.ply") for stem in sorted(named)]
    command = [*pointalign_command(), "register", *paths, "--allow-disconnected", "--json"]
    command += ["--jobs", str(args.jobs), "--min-overlap", str(args.min_overlap)]
    started, cpu = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
    with open(folder / "progress.log", "w") as log:
        done = subprocess.run(command, stdout=subprocess.PIPE, stderr=log, text=True)
    seconds = time.perf_counter() - started
    used = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu_seconds = used.ru_utime + used.ru_stime - cpu.ru_utime - cpu.ru_stime
    if done.returncode != 0:
        return {"scans": n, "exit": done.returncode, "stderr": (folder / "progress.log").read_text()[-400:]}
    doc = json.loads(done.stdout)
    (folder / "result.json").write_text(done.stdout)
    errors = pose_errors(doc, named)
    kinds = [s["kind"] for s in doc["skipped"]]
    tried = len(doc["edges"]) + sum(k != "no_predicted_overlap" for k in kinds)
    return {
        "scans": n,
        "connected": not doc["disconnected"],
        "disconnected": len(doc["disconnected"]),
        "worst_deg": round(max(e[0] for e in errors.values()), 4),
        "worst_pct_extent": round(max(e[1] for e in errors.values()), 4),
        "seconds": round(seconds, 1),
        "cpu_s": round(cpu_seconds, 1),
        "features_s": round(doc["timing_s"]["features"], 1),
        "pairs_tried": tried,
        "edges_kept": doc["graph"]["edges_kept"],
        "ruled_out_by_poses": kinds.count("no_predicted_overlap"),
        "screened": kinds.count("screened"),
        "bridging": doc["pairs"].get("bridging"),
        "s_per_pair_tried": round((seconds - doc["timing_s"]["features"]) / max(tried, 1), 2),
        "all_pairs": n * (n - 1) // 2,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-n", type=int, nargs="+", default=[25, 50, 100])
    parser.add_argument("--scene", choices=["walk", "loop", "tour"], default="loop",
                        help="viewpoints on a walk, a loop, or a tour of two real scenes")
    parser.add_argument("--radius", type=float, default=10.0, help="metres of scene each scan sees")
    parser.add_argument("--min-overlap", type=float, default=0.25, help="register's --min-overlap")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--keep", help="write the scans and the results here (else a temporary folder)")
    args = parser.parse_args()
    points = tour_scene()[0] if args.scene == "tour" else scene()
    for n in args.n:
        print(json.dumps(run(n, args, points)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
